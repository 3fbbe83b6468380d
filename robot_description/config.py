"""Robot config (v1, v2): which frames and joints of a URDF play which role.

A config is loaded from YAML (``format: ipm-calibration-robot``), or guessed
from the URDF when none is given. Guessing says what it chose and refuses
where two answers fit (see :func:`detect_config`). Version 2 adds
``cameras:``, a map from camera name to ``{frame, convention}`` for a robot
with several cameras; a version-1 file is one camera named ``camera``.
"""

from __future__ import annotations

import logging
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from robot_description.exceptions import OffsetError, RobotConfigError, UnknownNameError
from robot_description.offsets import (
    ALIASES,
    CAMERA_MOUNT_OFFSETS,
    MOUNT_NAMES,
    check_offset_names,
    split_camera,
)
from robot_description.plumbing.safe_yaml import read_yaml
from robot_description.plumbing.values import finite_number, shown_value
from robot_description.urdf import (
    BUNDLED_ROBOTS,
    UrdfJoint,
    UrdfTree,
    bundled_path,
    read_urdf,
    resolve_robot,
    rpy_to_matrix,
)

log = logging.getLogger(__name__)

FORMAT = "ipm-calibration-robot"
CONVENTIONS = ("optical", "body")
#: The paper's five offsets, the default offset set of a robot with a neck.
DEFAULT_OFFSETS = ("torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw")
#: Candidates of the default set of a robot without a neck (camera fixed to the
#: torso): the observability check keeps those the data can tell apart.
NO_NECK_CANDIDATES = ("torso_roll", "torso_pitch", "camera_roll", "camera_pitch", "camera_yaw")
#: The ``offsets`` value that asks for that choice.
AUTO = "auto"
#: Largest accepted |value| of a fixed joint [rad or m]: beyond it a number is a typo.
MAX_JOINT_VALUE = 1e3
#: The name of the one camera of a version-1 config (and of a version-1 dataset).
SINGLE_CAMERA = "camera"
#: What a camera name may look like (it prefixes offset names: ``top/camera_roll``).
CAMERA_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class CameraSpec:
    """One camera of a robot: its name (as datasets use it), URDF frame and convention."""

    name: str
    frame: str
    convention: str = "optical"


@dataclass(frozen=True)
class RobotConfig:
    """Roles of a robot's frames and joints (robot-config v1 / v2).

    ``sole_offset`` is the sole point in each sole frame [m]; ``fixed_joints``
    holds joints that datasets do not record [rad]. ``notes`` lists what was
    guessed when the config was detected rather than read. ``cameras`` (v2)
    lists every camera; empty means the one camera ``camera_frame`` named
    :data:`SINGLE_CAMERA`. With several cameras ``camera_frame`` and
    ``camera_convention`` are the first camera's.
    """

    urdf: Path
    torso_frame: str
    camera_frame: str
    sole_frames: tuple[str, str]
    neck_yaw_joint: str | None = None
    neck_pitch_joint: str | None = None
    imu_frame: str | None = None
    camera_convention: str = "optical"
    sole_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offsets: tuple[str, ...] = DEFAULT_OFFSETS
    #: ``offsets`` are candidates: calibration keeps the ones the data can tell
    #: apart (the default of a robot without a neck, or ``offsets: auto``).
    offsets_auto: bool = False
    #: the config lists its offsets (``offsets: [...]``): the set is the user's, and the
    #: calibration adds no candidate the data shows (calibrate.assess.model_choice)
    offsets_listed: bool = False
    fixed_joints: Mapping[str, float] = field(default_factory=dict)
    source: str = "<detected>"
    notes: tuple[str, ...] = ()
    cameras: tuple[CameraSpec, ...] = ()

    @property
    def camera_specs(self) -> tuple[CameraSpec, ...]:
        """Every camera, in config order (one named ``camera`` for a version-1 config)."""
        if self.cameras:
            return self.cameras
        return (CameraSpec(SINGLE_CAMERA, self.camera_frame, self.camera_convention),)

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.camera_specs)

    @property
    def multi_camera(self) -> bool:
        """Whether the robot has several cameras (mount offsets are then ``<camera>/...``)."""
        return len(self.camera_specs) > 1

    def camera_spec(self, name: str) -> CameraSpec:
        """The camera called ``name`` (raises with the valid names)."""
        for spec in self.camera_specs:
            if spec.name == name:
                return spec
        raise UnknownNameError("camera", name, self.camera_names, where=self.source)

    @property
    def imu(self) -> str:
        """The IMU frame (the torso when the robot has no IMU link)."""
        return self.imu_frame or self.torso_frame

    @property
    def has_neck(self) -> bool:
        """Whether the config names a neck joint (else the camera is fixed to the torso)."""
        return self.neck_yaw_joint is not None or self.neck_pitch_joint is not None

    def to_mapping(self) -> dict[str, Any]:
        """The config as robot-config keys, with ``urdf`` as an absolute path (version 1
        for one camera, version 2 with ``cameras:`` for several)."""
        cameras: dict[str, Any] = {
            "camera_frame": self.camera_frame,
            "camera_convention": self.camera_convention,
        }
        if self.cameras:
            cameras = {
                "cameras": {c.name: {"frame": c.frame, "convention": c.convention}
                            for c in self.cameras}
            }  # fmt: skip
        return {
            "format": FORMAT,
            "version": 2 if self.cameras else 1,
            "urdf": str(Path(self.urdf).resolve()),
            "torso_frame": self.torso_frame,
            "imu_frame": self.imu,
            **cameras,
            "sole_frames": list(self.sole_frames),
            "sole_offset": [float(v) for v in self.sole_offset],
            "neck_yaw_joint": self.neck_yaw_joint,
            "neck_pitch_joint": self.neck_pitch_joint,
            "offsets": AUTO if self.offsets_auto else list(self.offsets),
            "fixed_joints": {k: float(v) for k, v in self.fixed_joints.items()},
        }


def _require(mapping: Mapping[str, Any], key: str, source: str) -> Any:
    if key not in mapping:
        raise RobotConfigError(f"{source}: missing key '{key}'")
    return mapping[key]


def _name(mapping: Mapping[str, Any], key: str, source: str, required: bool = True) -> str | None:
    value = _require(mapping, key, source) if required else mapping.get(key)
    if value is None and not required:
        return None
    if not isinstance(value, str) or not value:
        raise RobotConfigError(f"{source}: key '{key}' must be a name, got {value!r}")
    return value


def config_from_mapping(mapping: Mapping[str, Any], source: str, base_dir: Path) -> RobotConfig:
    """Build a config from parsed YAML; ``urdf`` is resolved against ``base_dir``."""
    if not isinstance(mapping, Mapping):
        raise RobotConfigError(f"{source}: expected a mapping of config keys")
    _check_format_and_keys(mapping, source)
    urdf = _urdf(mapping, source, base_dir)
    convention = _camera_convention(mapping, source)
    soles = _sole_frames(mapping, source)
    sole_offset = _sole_offset(mapping, source)
    neck_yaw = _name(mapping, "neck_yaw_joint", source, required=False)
    neck_pitch = _name(mapping, "neck_pitch_joint", source, required=False)
    offsets_setting = _offsets_setting(mapping, source)
    fixed_joints = _fixed_joints(mapping, source)
    torso_frame = _name(mapping, "torso_frame", source)
    imu_frame = _name(mapping, "imu_frame", source, required=False)
    cameras = _cameras(mapping, source)
    if cameras:
        camera_frame, convention = cameras[0].frame, cameras[0].convention
    else:
        camera_frame = _name(mapping, "camera_frame", source)
    offsets, auto = _chosen_offsets(neck_yaw, neck_pitch, offsets_setting, cameras, source)
    return RobotConfig(
        urdf=urdf,
        torso_frame=torso_frame,  # type: ignore[arg-type]
        imu_frame=imu_frame,
        camera_frame=camera_frame,  # type: ignore[arg-type]
        camera_convention=convention,
        cameras=cameras,
        sole_frames=soles,
        sole_offset=sole_offset,
        neck_yaw_joint=neck_yaw,
        neck_pitch_joint=neck_pitch,
        offsets=offsets,
        offsets_auto=auto,
        offsets_listed=offsets_setting != AUTO,
        fixed_joints=fixed_joints,
        source=source,
    )


def _check_format_and_keys(mapping: Mapping[str, Any], source: str) -> None:
    """``format``, ``version`` (1 or 2) and no key the version does not know."""
    if mapping.get("format") != FORMAT:
        raise RobotConfigError(
            f"{source}: key 'format' must be '{FORMAT}', got {mapping.get('format')!r}"
        )
    version = mapping.get("version")
    if version not in (1, 2) or isinstance(version, bool):
        raise RobotConfigError(f"{source}: key 'version' must be 1 or 2, got {version!r}")
    known = {
        "format", "version", "urdf", "torso_frame", "imu_frame", "camera_frame",
        "camera_convention", "sole_frames", "sole_offset", "neck_yaw_joint",
        "neck_pitch_joint", "offsets", "fixed_joints",
    }  # fmt: skip
    if version == 2:
        known.add("cameras")
    # keys may be any YAML scalar (1, true, null): compare and list them as text
    unknown = sorted(str(k) for k in mapping if k not in known)
    if unknown:
        raise RobotConfigError(f"{source}: unknown key(s) {unknown}; valid keys: {sorted(known)}")


def _urdf(mapping: Mapping[str, Any], source: str, base_dir: Path) -> Path:
    """The URDF: a bundled robot's by name, else a path relative to ``base_dir``."""
    urdf_value = _require(mapping, "urdf", source)
    if not isinstance(urdf_value, str) or not urdf_value.strip():
        raise RobotConfigError(
            f"{source}: key 'urdf' must be a URDF path or a bundled robot name "
            f"({', '.join(BUNDLED_ROBOTS)}), got {urdf_value!r}"
        )
    return bundled_path(urdf_value) if urdf_value in BUNDLED_ROBOTS else base_dir / urdf_value


def _camera_convention(mapping: Mapping[str, Any], source: str) -> str:
    """``camera_convention`` of the one camera (default optical)."""
    convention = mapping.get("camera_convention", "optical")
    if convention not in CONVENTIONS:
        raise RobotConfigError(
            f"{source}: key 'camera_convention' must be one of {CONVENTIONS}, got {convention!r}"
        )
    return convention


def _sole_frames(mapping: Mapping[str, Any], source: str) -> tuple[str, str]:
    """``sole_frames``: [left, right] frame names."""
    soles = _require(mapping, "sole_frames", source)
    if not (
        isinstance(soles, list | tuple)
        and len(soles) == 2
        and all(isinstance(s, str) and s for s in soles)
    ):
        raise RobotConfigError(f"{source}: key 'sole_frames' must be [left, right], got {soles!r}")
    return soles[0], soles[1]


def _sole_offset(mapping: Mapping[str, Any], source: str) -> tuple[float, float, float]:
    """``sole_offset``: the sole point in each sole frame [m] (default the frame origin)."""
    offset = mapping.get("sole_offset", [0.0, 0.0, 0.0])
    numbers = [finite_number(v) for v in offset] if isinstance(offset, list | tuple) else []
    offset_values = tuple(v for v in numbers if v is not None)
    if len(numbers) != 3 or len(offset_values) != 3:
        raise RobotConfigError(f"{source}: key 'sole_offset' must be 3 finite numbers [m]")
    return offset_values  # type: ignore[return-value]


def _offsets_setting(mapping: Mapping[str, Any], source: str) -> Sequence[str] | str:
    """``offsets`` as written: a non-empty list of valid offset names, or ``auto``."""
    offsets = mapping.get("offsets", AUTO)
    if offsets != AUTO and not (
        isinstance(offsets, list | tuple) and all(isinstance(o, str) for o in offsets)
    ):
        raise RobotConfigError(
            f"{source}: key 'offsets' must be a list of offset names or '{AUTO}'"
        )
    if offsets != AUTO:
        if not offsets:
            # an empty set has nothing to calibrate: refused here, where the key is known
            raise RobotConfigError(
                f"{source}: key 'offsets' is empty; give at least one offset name or '{AUTO}'"
            )
        try:
            check_offset_names(offsets, f"{source}: key 'offsets'")
        except OffsetError as error:
            raise RobotConfigError(str(error)) from None
    return offsets


def _fixed_joints(mapping: Mapping[str, Any], source: str) -> dict[str, float]:
    """``fixed_joints``: joint name -> value [rad or m] of joints datasets do not record."""
    fixed = mapping.get("fixed_joints") or {}
    if not isinstance(fixed, Mapping):
        raise RobotConfigError(f"{source}: key 'fixed_joints' must map joint names to [rad]")
    fixed_values: dict[str, float] = {}
    for joint, value in fixed.items():
        if not isinstance(joint, str) or not joint:
            raise RobotConfigError(
                f"{source}: key 'fixed_joints': {joint!r} is not a joint name"
            )
        number = finite_number(value, MAX_JOINT_VALUE)
        if number is None:
            raise RobotConfigError(
                f"{source}: key 'fixed_joints.{joint}' must be a finite number "
                f"[rad or m, |value| <= {MAX_JOINT_VALUE:g}], got {shown_value(value)}"
            )
        fixed_values[joint] = number
    return fixed_values


def _chosen_offsets(
    neck_yaw: str | None,
    neck_pitch: str | None,
    setting: Sequence[str] | str,
    cameras: tuple[CameraSpec, ...],
    source: str,
) -> tuple[tuple[str, ...], bool]:
    """The offsets to calibrate and whether they are candidates (``default_offsets``),
    with the camera mount offsets checked against the cameras."""
    offsets, auto = default_offsets(
        neck_yaw, neck_pitch, setting, tuple(c.name for c in cameras) if cameras else None
    )
    try:
        check_camera_offsets(offsets, tuple(c.name for c in cameras), f"{source}: key 'offsets'")
    except OffsetError as error:
        raise RobotConfigError(str(error)) from None
    return offsets, auto


def _cameras(mapping: Mapping[str, Any], source: str) -> tuple[CameraSpec, ...]:
    """The ``cameras:`` map of a version-2 config (empty when the key is absent)."""
    value = mapping.get("cameras")
    if value is None:
        if mapping.get("version") == 2 and "camera_frame" not in mapping:
            raise RobotConfigError(
                f"{source}: missing key 'cameras' (version 2: a map camera name -> "
                "{frame, convention}) or 'camera_frame' (one camera)"
            )
        return ()
    for key in ("camera_frame", "camera_convention"):
        if key in mapping:
            raise RobotConfigError(
                f"{source}: key '{key}' and key 'cameras' both given; 'cameras' replaces "
                "camera_frame and camera_convention"
            )
    if not isinstance(value, Mapping) or not value:
        raise RobotConfigError(
            f"{source}: key 'cameras' must map camera names to {{frame, convention}}, "
            f"got {value!r}"
        )
    specs = []
    for name, entry in value.items():
        where = f"{source}: key 'cameras.{name}'"
        if not isinstance(name, str) or not CAMERA_NAME.match(name):
            raise RobotConfigError(
                f"{source}: key 'cameras': {name!r} is not a camera name (letters, digits, "
                "'_', '-', '.')"
            )
        if not isinstance(entry, Mapping) or set(entry) - {"frame", "convention"}:
            raise RobotConfigError(
                f"{where} must be {{frame: LINK, convention: optical|body}}, got {entry!r}"
            )
        frame = entry.get("frame")
        if not isinstance(frame, str) or not frame:
            raise RobotConfigError(f"{where}.frame must be a frame name, got {frame!r}")
        convention = entry.get("convention", "optical")
        if convention not in CONVENTIONS:
            raise RobotConfigError(
                f"{where}.convention must be one of {CONVENTIONS}, got {convention!r}"
            )
        specs.append(CameraSpec(name, frame, convention))
    frames = [s.frame for s in specs]
    twice = sorted({f for f in frames if frames.count(f) > 1})
    if twice:
        raise RobotConfigError(f"{source}: key 'cameras': frame(s) {twice} named by two cameras")
    return tuple(specs)


def check_camera_offsets(
    offsets: Sequence[str], cameras: Sequence[str], where: str
) -> None:
    """Camera-mount offsets must name their camera when there are several
    (``top/camera_roll``), and must not when there is one (``camera_roll``)."""
    several = len(cameras) > 1
    for name in offsets:
        camera, base = split_camera(name)
        if camera is None and several and base in MOUNT_NAMES:
            valid = ", ".join(f"{c}/{ALIASES.get(base, base)}" for c in cameras)
            raise OffsetError(
                f"{where}: offset '{name}': this robot has several cameras; name the "
                f"camera ({valid})"
            )
        if camera is not None and not several:
            raise OffsetError(
                f"{where}: offset '{name}': a robot with one camera names its mount offsets "
                f"without a camera ('{base}')"
            )
        if camera is not None and camera not in cameras:
            raise UnknownNameError("camera", camera, cameras, where=f"{where}: offset '{name}'")


def default_offsets(
    neck_yaw: str | None,
    neck_pitch: str | None,
    offsets: Sequence[str] | str = AUTO,
    cameras: Sequence[str] | None = None,
) -> tuple[tuple[str, ...], bool]:
    """The offset set of a config, and whether it is a candidate set (``auto``).

    An explicit list is used as given. ``auto`` (the default) is the paper's
    five for a robot with neck yaw and pitch joints; without them, the torso
    offsets, the mount roll and the offsets of the neck joints it has, plus
    the camera-mount pitch and yaw as candidates the data must tell apart.

    With several ``cameras`` the mount offsets are per camera: with a neck,
    the first camera keeps the paper's ``<first>/camera_roll`` (its pitch and
    yaw are the neck offsets) and every other camera gets its mount roll,
    pitch and yaw (its rotation relative to the first); without a neck every
    camera's mount roll, pitch and yaw are candidates.
    """
    if offsets != AUTO:
        return tuple(offsets), False
    if cameras is None or len(cameras) < 2:
        if neck_yaw is not None and neck_pitch is not None:
            return DEFAULT_OFFSETS, False
        chosen = list(NO_NECK_CANDIDATES)
        if neck_yaw is not None:
            chosen[chosen.index("camera_yaw")] = "neck_yaw"
        if neck_pitch is not None:
            chosen[chosen.index("camera_pitch")] = "neck_pitch"
        return tuple(chosen), True
    first, *others = cameras
    mounts = [f"{c}/{m}" for c in others for m in CAMERA_MOUNT_OFFSETS]
    if neck_yaw is not None and neck_pitch is not None:
        shared = ["torso_roll", "torso_pitch", f"{first}/camera_roll", "neck_pitch", "neck_yaw"]
        return (*shared, *mounts), False
    chosen = ["torso_roll", "torso_pitch"]
    first_mounts = {m: f"{first}/{m}" for m in CAMERA_MOUNT_OFFSETS}
    if neck_yaw is not None:
        first_mounts["camera_yaw"] = "neck_yaw"
    if neck_pitch is not None:
        first_mounts["camera_pitch"] = "neck_pitch"
    chosen += first_mounts.values()
    return (*chosen, *mounts), True


def load_config(path: str | Path, urdf: str | Path | None = None) -> RobotConfig:
    """Read a robot config YAML file; ``urdf`` (if given) overrides its ``urdf`` key."""
    path = Path(path)
    mapping = read_yaml(path, RobotConfigError, fast=True)
    if isinstance(mapping, dict) and urdf is not None:
        mapping = {**mapping, "urdf": str(Path(urdf).resolve())}
    config = config_from_mapping(mapping, str(path), path.parent)
    if not Path(config.urdf).is_file():
        raise RobotConfigError(
            f"{path}: key 'urdf': file '{mapping.get('urdf')}' not found (looked at "
            f"{config.urdf}; bundled robots: {', '.join(BUNDLED_ROBOTS)})"
        )
    validate_config(config, UrdfTree.from_element(read_urdf(config.urdf)[1], str(config.urdf)))
    return config


def validate_config(config: RobotConfig, tree: UrdfTree) -> None:
    """Check every name of ``config`` against the URDF tree; raise with close names.

    Torso, IMU, camera and soles may sit anywhere in the tree (relative poses
    go through their common ancestor); neck joints must be on the tree path
    between the torso and the camera.
    """
    where = config.source
    camera_keys = (
        [(f"cameras.{c.name}.frame", c.frame) for c in config.cameras]
        if config.cameras
        else [("camera_frame", config.camera_frame)]
    )
    for key, frame in (
        ("torso_frame", config.torso_frame),
        ("imu_frame", config.imu),
        *camera_keys,
        ("sole_frames", config.sole_frames[0]),
        ("sole_frames", config.sole_frames[1]),
    ):
        if frame not in tree.links:
            raise UnknownNameError("frame", frame, tree.links, where=f"{where}: key '{key}'")
    # a neck joint must turn at least one camera (with several, not necessarily all)
    path_names = []
    for spec in config.camera_specs:
        up, down = tree.joints_between(config.torso_frame, spec.frame)
        path_names += [j.name for j in up + down if j.name not in path_names]
    for key in ("neck_yaw_joint", "neck_pitch_joint"):
        name = getattr(config, key)
        if name is None:
            continue
        if name not in tree.joints:
            raise UnknownNameError("joint", name, tree.joints, where=f"{where}: key '{key}'")
        if tree.joints[name].type not in ("revolute", "continuous"):
            raise RobotConfigError(
                f"{where}: key '{key}': joint '{name}' is {tree.joints[name].type}, not revolute"
            )
        if name not in path_names:
            raise RobotConfigError(
                f"{where}: key '{key}': joint '{name}' is not on the path "
                f"{config.torso_frame} -> {config.camera_frame} ({path_names})"
            )
    if config.neck_yaw_joint is not None and config.neck_yaw_joint == config.neck_pitch_joint:
        raise RobotConfigError(
            f"{where}: keys 'neck_yaw_joint' and 'neck_pitch_joint' name the same joint "
            f"'{config.neck_yaw_joint}'"
        )
    _check_neck_axes(config, tree)
    for name in config.fixed_joints:
        if name not in tree.joints:
            raise UnknownNameError("joint", name, tree.joints, where=f"{where}: key 'fixed_joints'")
    _check_path_joint_types(config, tree)
    _check_soles(config, tree)


#: Joint types that one frames.csv column cannot drive (several coordinates).
_MULTI_DOF = ("floating", "planar")
#: At the standing posture (joint positions zero) a sole may sit this far above another
#: link of its leg (cleats, toes: Wolfgang-OP's cleats are 2.1 cm below its sole) [m] ...
_SOLE_BELOW_TOLERANCE_M = 0.03
#: ... and the two soles this far apart in height [m], or this share of their depth below
#: the torso if more: a calibrated URDF with a leg joint's zero offset (``joint:left_knee``)
#: folded in bends that leg a little at joint positions zero (G1, 0.1 rad: 2.9 cm)
_SOLE_TOLERANCE_M = 0.03
_SOLE_TOLERANCE_SHARE = 0.15


def _check_path_joint_types(config: RobotConfig, tree: UrdfTree) -> None:
    """Refuse floating / planar joints between the torso and the IMU, camera or soles
    unless fixed_joints holds them at 0 (their neutral pose): one column per joint
    would drive only their first coordinate, silently."""
    camera_keys = (
        [(f"cameras.{c.name}.frame", c.frame) for c in config.cameras]
        if config.cameras
        else [("camera_frame", config.camera_frame)]
    )
    for key, frame in (
        ("imu_frame", config.imu),
        *camera_keys,
        ("sole_frames", config.sole_frames[0]),
        ("sole_frames", config.sole_frames[1]),
    ):
        up, down = tree.joints_between(config.torso_frame, frame)
        for joint in up + down:
            if joint.type in _MULTI_DOF and config.fixed_joints.get(joint.name) != 0.0:
                raise RobotConfigError(
                    f"{config.source}: key '{key}': joint '{joint.name}' between "
                    f"'{config.torso_frame}' and '{frame}' is {joint.type}: one frames.csv "
                    f"column cannot drive it; make it fixed in the URDF, or hold it with "
                    f"fixed_joints: {{{joint.name}: 0}}"
                )


def _check_soles(config: RobotConfig, tree: UrdfTree) -> None:
    """At the standing posture (joint positions zero) each sole must be the lowest point
    of its leg and the two soles level (within _SOLE_TOLERANCE_M, along the torso's z):
    a sole frame on another body part (``sole_frames: [head, r_sole]``) would calibrate
    the torso against a wrong ground, silently."""
    torso, soles = config.torso_frame, config.sole_frames

    def height(link: str, offset: tuple[float, ...] = (0.0, 0.0, 0.0)) -> float:
        rotation, position = tree.placement_between(torso, link)
        return float((position + rotation @ np.asarray(offset, dtype=float))[2])

    where = f"{config.source}: key 'sole_frames'"
    if soles[0] == soles[1]:
        raise RobotConfigError(f"{where}: left and right are the same frame '{soles[0]}'")
    z = [height(sole, config.sole_offset) for sole in soles]
    branch = tree.common_ancestor(*soles)
    for sole, z_sole in zip(soles, z, strict=True):
        path = tree.path(branch, sole)
        if not path:  # one sole is an ancestor of the other: caught as not level below
            continue
        leg = _descendants(tree, path[0].child)
        lowest = min(leg, key=height)
        if height(lowest) < z_sole - _SOLE_BELOW_TOLERANCE_M:
            raise RobotConfigError(
                f"{where}: '{sole}' is not the lowest point of its leg at the standing posture "
                f"(joint positions zero): link '{lowest}' is {z_sole - height(lowest):.3f} m "
                f"below it; a sole frame sits under the foot"
            )
    level = max(_SOLE_TOLERANCE_M, _SOLE_TOLERANCE_SHARE * abs(z[0] + z[1]) / 2)
    if abs(z[0] - z[1]) > level:
        high = 0 if z[0] > z[1] else 1
        raise RobotConfigError(
            f"{where}: '{soles[high]}' is {abs(z[0] - z[1]):.3f} m above '{soles[1 - high]}' "
            f"at the standing posture (joint positions zero); the soles stand level "
            f"(within {level:.3f} m): is '{soles[high]}' a sole frame?"
        )


def _descendants(tree: UrdfTree, link: str) -> list[str]:
    """``link`` and every link below it."""
    children: dict[str, list[str]] = {}
    for joint in tree.joints.values():
        children.setdefault(joint.parent, []).append(joint.child)
    out, todo = [], [link]
    while todo:
        current = todo.pop()
        out.append(current)
        todo.extend(children.get(current, ()))
    return out


def _check_neck_axes(config: RobotConfig, tree: UrdfTree) -> None:
    """The neck yaw joint must turn about the torso's z, the pitch joint about a
    horizontal axis (at joint positions zero, within 45 deg): swapped names would
    calibrate each offset on the other joint and give wrong numbers silently."""
    swapped = " (are neck_yaw_joint and neck_pitch_joint swapped?)"
    for key, want_vertical in (("neck_yaw_joint", True), ("neck_pitch_joint", False)):
        name = getattr(config, key)
        if name is None:
            continue
        axis = _axis_in(tree, config.torso_frame, tree.joints[name])
        tilt = math.degrees(math.acos(min(1.0, abs(float(axis[2])))))  # from the torso's z
        shown = "[" + ", ".join(f"{v:.3g}" for v in axis) + "]"
        if want_vertical and tilt > _NECK_AXIS_TOLERANCE_DEG:
            raise RobotConfigError(
                f"{config.source}: key '{key}': joint '{name}' turns about {shown} in the torso "
                f"frame '{config.torso_frame}', {tilt:.0f} deg from its z axis (horizontal); a "
                f"neck yaw joint turns about the torso's z" + swapped
            )
        if not want_vertical and tilt < 90.0 - _NECK_AXIS_TOLERANCE_DEG:
            raise RobotConfigError(
                f"{config.source}: key '{key}': joint '{name}' turns about {shown} in the torso "
                f"frame '{config.torso_frame}', {tilt:.0f} deg from its z axis (vertical); a "
                f"neck pitch joint turns about a horizontal axis" + swapped
            )


def _side(name: str) -> str | None:
    lowered = name.lower()
    if lowered.startswith(("l_", "left")) or "_l_" in lowered or lowered.endswith("_l"):
        return "left"
    if lowered.startswith(("r_", "right")) or "_r_" in lowered or lowered.endswith("_r"):
        return "right"
    return None


_NECK_AXIS_TOLERANCE_DEG = 45.0  # how far a configured neck axis may lean

_CAMERA_NAME = re.compile(r"cam|d4\d\d|realsense|zed|oak", re.IGNORECASE)
_AXIS_ALIGNED = 0.9  # |cos| above which a joint axis counts as the torso's z (or y)


def _rigid_root(tree: UrdfTree, link: str) -> str:
    """The top link of the rigid body ``link`` belongs to (up through fixed joints)."""
    joint = tree.parent_joint(link)
    while joint is not None and joint.type == "fixed":
        link = joint.parent
        joint = tree.parent_joint(link)
    return link


def _detect_imu(tree: UrdfTree, notes: list[str], problems: list[str]) -> str | None:
    """The IMU link: among links named ``imu``, the torso's (see :func:`detect_config`)."""
    imu_links = [link for link in tree.links if "imu" in link.lower()]
    if len(imu_links) <= 1:
        return imu_links[0] if imu_links else None
    bodies: dict[str, list[str]] = {}
    for link in imu_links:
        bodies.setdefault(_rigid_root(tree, link), []).append(link)
    if len(bodies) > 1:
        # several bodies carry an IMU: the torso's is the one named so, else none in a head
        named = {b: v for b, v in bodies.items() if any("torso" in n.lower() for n in v)}
        if len(named) != 1:
            named = {
                b: v
                for b, v in bodies.items()
                if "head" not in b.lower() and not any("head" in n.lower() for n in v)
            }
        if len(named) != 1:
            problems.append(
                "imu_frame (IMU links on several bodies: "
                + "; ".join(f"{b}: {v}" for b, v in bodies.items())
                + ")"
            )
            return None
        bodies = named
    ((body, links),) = bodies.items()
    # one body, several IMU frames (gyrometer, accelerometer): tilt comes from gravity
    accel = [n for n in links if "acc" in n.lower()]
    choice = sorted(accel or links)[0]
    others = sorted(set(imu_links) - {choice})
    notes.append(
        f"imu_frame: '{choice}' of {len(imu_links)} IMU links (the torso's"
        + (", its accelerometer" if accel else "")
        + f"; not {others})"
    )
    return choice


def _axis_in(tree: UrdfTree, frame: str, joint: UrdfJoint) -> np.ndarray:
    """A joint's axis in ``frame`` at joint positions zero."""
    rotation, _ = tree.placement_between(frame, joint.child)
    return rotation @ joint.axis


def _detect_neck(
    tree: UrdfTree, torso: str, camera: str, notes: list[str]
) -> tuple[str | None, str | None]:
    """Neck yaw and pitch: on the path torso -> camera, the z-aligned joint nearest the
    camera, and the first joint after it about the torso's y (axes at zero)."""
    up, down = tree.joints_between(torso, camera)
    moving = [j for j in up + down if j.type in ("revolute", "continuous")]
    if not moving:
        notes.append(f"no neck: no revolute joint between '{torso}' and '{camera}'")
        return None, None
    axes = [np.abs(_axis_in(tree, torso, j)) for j in moving]
    yaw_index = max((i for i, a in enumerate(axes) if a[2] > _AXIS_ALIGNED), default=None)
    after = range(0 if yaw_index is None else yaw_index + 1, len(moving))
    pitch_index = next((i for i in after if axes[i][1] > _AXIS_ALIGNED), None)
    yaw = None if yaw_index is None else moving[yaw_index].name
    pitch = None if pitch_index is None else moving[pitch_index].name
    notes.append(f"neck joints: yaw {yaw!r}, pitch {pitch!r} (axes in the torso frame)")
    others = [j.name for j in moving if j.name not in (yaw, pitch)]
    if others:
        notes.append(
            f"other joints on the camera path: {others} (their readings enter the "
            "kinematics; add joint:<name> to offsets to calibrate their zeros)"
        )
    return yaw, pitch


def _lowest_collision_point(robot: ET.Element, link: str) -> tuple[float, float, float] | None:
    """The sole point of a foot link from its collision shapes: the centre (x, y) of the
    shapes at the lowest level and that level's z [m], in the link frame; None without
    box, sphere or cylinder shapes (meshes are not read)."""
    element = next((e for e in robot.findall("link") if e.get("name") == link), None)
    if element is None:
        return None
    points = []  # (x, y, lowest z) per shape
    for collision in element.findall("collision"):
        origin = collision.find("origin")
        xyz = [
            float(v)
            for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
        ]
        rpy = [
            float(v)
            for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()
        ]
        rotation = rpy_to_matrix(np.array(rpy))
        geometry = collision.find("geometry")
        if geometry is None:
            continue
        if (box := geometry.find("box")) is not None:
            half = np.array([float(v) for v in box.get("size", "0 0 0").split()]) / 2
            depth = float(np.abs(rotation[2]) @ half)
        elif (sphere := geometry.find("sphere")) is not None:
            depth = float(sphere.get("radius", "0"))
        elif (cylinder := geometry.find("cylinder")) is not None:
            radius, length = float(cylinder.get("radius", "0")), float(cylinder.get("length", "0"))
            c = abs(rotation[2, 2])
            depth = c * length / 2 + np.sqrt(max(0.0, 1 - c * c)) * radius
        else:
            continue
        points.append((xyz[0], xyz[1], xyz[2] - depth))
    if not points:
        return None
    lowest = min(p[2] for p in points)
    level = [p for p in points if p[2] <= lowest + 0.005]
    xs, ys = [p[0] for p in level], [p[1] for p in level]
    return (0.5 * (min(xs) + max(xs)), 0.5 * (min(ys) + max(ys)), lowest)


def _detect_soles(
    tree: UrdfTree, robot: ET.Element, notes: list[str], problems: list[str]
) -> tuple[tuple[str, str] | None, tuple[float, float, float]]:
    """Sole links (``sole`` with a side), else the deepest ankle/foot links with a sole
    offset from their collision shapes."""
    soles: dict[str, list[str]] = {"left": [], "right": []}
    for link in tree.links:
        side = _side(link)
        if "sole" in link.lower() and side:
            soles[side].append(link)
    if len(soles["left"]) == 1 and len(soles["right"]) == 1:
        notes.append(f"sole_frames: '{soles['left'][0]}', '{soles['right'][0]}'")
        return (soles["left"][0], soles["right"][0]), (0.0, 0.0, 0.0)
    if soles["left"] or soles["right"]:
        problems.append(f"sole_frames (found left {soles['left']}, right {soles['right']})")
        return None, (0.0, 0.0, 0.0)
    feet: dict[str, str] = {}
    for side in ("left", "right"):
        links = [
            link
            for link in tree.links
            if _side(link) == side and any(w in link.lower() for w in ("ank", "foot"))
        ]
        if links:  # the deepest one: the last link of the leg
            feet[side] = max(links, key=lambda link: len(tree.path_from_root(link)))
    if len(feet) != 2:
        problems.append(
            "sole_frames (no sole links, and no left/right ankle or foot links; a robot "
            "with only ankle links needs sole_frames and sole_offset)"
        )
        return None, (0.0, 0.0, 0.0)
    left, right = feet["left"], feet["right"]
    points = [_lowest_collision_point(robot, link) for link in (left, right)]
    if points[0] is None or points[1] is None or abs(points[0][2] - points[1][2]) > 1e-3:
        problems.append(
            f"sole_offset (sole_frames would be the ankle links '{left}', '{right}', but their "
            "collision shapes do not give the sole point: give sole_offset [m])"
        )
        return None, (0.0, 0.0, 0.0)
    offset = (0.5 * (points[0][0] + points[1][0]), 0.0, points[0][2])
    notes.append(
        f"sole_frames: ankle links '{left}', '{right}' with sole_offset "
        f"[{offset[0]:.4f}, 0, {offset[2]:.4f}] m (from their collision shapes)"
    )
    return (left, right), offset


def detect_config(urdf: str | Path) -> RobotConfig:
    """Guess a robot config from a URDF alone; notes say what was guessed.

    Rules:

    - camera: the one link named like a camera (``cam``, ``d435``,
      ``realsense``, ``zed``, ``oak``), preferring names with ``optical``
      (optical convention, else body); several cameras are refused and listed.
    - IMU: the link named ``imu``; of several, the ones on the body whose names
      say ``torso`` (else not ``head``), and of those the accelerometer frame.
    - torso: the body the IMU is fixed to (the top of its fixed-joint chain);
      without an IMU link, the root link.
    - neck: on the path torso -> camera, the joint about the torso's z nearest
      the camera is the yaw and the first joint after it about y the pitch;
      none is fine (a camera fixed to the torso).
    - soles: links named ``sole`` with a left/right prefix; else the deepest
      left/right ankle or foot links with a sole offset from their collision
      shapes.

    Where no or several answers fit, a :class:`RobotConfigError` names every
    role that needs a config key, with the candidates.
    """
    urdf = Path(urdf)
    robot_element = read_urdf(urdf)[1]
    tree = UrdfTree.from_element(robot_element, str(urdf))
    notes: list[str] = []
    problems: list[str] = []  # every role that cannot be detected, reported together

    imu = _detect_imu(tree, notes, problems)
    torso = _rigid_root(tree, imu) if imu else tree.root
    if imu and len([n for n in notes if n.startswith("imu_frame")]) == 0:
        notes.append(f"imu_frame: '{imu}'")
    elif not imu and not problems:
        notes.append(f"imu_frame: none, the IMU is the torso '{torso}'")
    notes.insert(0, f"torso_frame: '{torso}' " + ("(the IMU's body)" if imu else "(the root link)"))

    cameras = [link for link in tree.links if _CAMERA_NAME.search(link)]
    optical = [link for link in cameras if "optical" in link.lower()]
    candidates = optical or cameras
    camera, convention = "", "optical"
    yaw: str | None = None
    pitch: str | None = None
    if len(candidates) != 1:
        problems.append(
            f"camera_frame (candidates: {candidates or 'none'}"
            + (
                "; several cameras: name the one to calibrate, or all of them under "
                "'cameras' (robot config version 2)"
                if len(candidates) > 1
                else ""
            )
            + ")"
        )
    else:
        camera = candidates[0]
        convention = "optical" if optical else "body"
        notes.append(f"camera_frame: '{camera}' ({convention} convention, from its name)")
        yaw, pitch = _detect_neck(tree, torso, camera, notes)

    soles, sole_offset = _detect_soles(tree, robot_element, notes, problems)
    if problems or soles is None:
        raise RobotConfigError(
            f"{urdf}: cannot auto-detect {'; '.join(problems)}; write a robot config (--config) "
            f"with these keys (detected: {'; '.join(notes)})"
        )
    offsets, auto = default_offsets(yaw, pitch)
    config = RobotConfig(
        urdf=urdf,
        torso_frame=torso,
        imu_frame=imu,
        camera_frame=camera,
        camera_convention=convention,
        sole_frames=soles,
        sole_offset=sole_offset,
        neck_yaw_joint=yaw,
        neck_pitch_joint=pitch,
        offsets=offsets,
        offsets_auto=auto,
        source=f"<detected from {urdf}>",
        notes=tuple(notes),
    )
    validate_config(config, tree)
    return config


def resolve_config(robot: str | Path, config: str | Path | None = None) -> RobotConfig:
    """The config for ``robot`` (URDF path or bundled name) and an optional config file.

    Order: an explicit config file; the bundled robot's own config; a
    ``<urdf stem>.yaml`` / ``robot.yaml`` config beside the URDF (it must name
    this URDF); else detection from the URDF.
    """
    if config is not None:
        urdf = None if robot is None else resolve_robot(robot)
        return load_config(config, urdf=urdf)
    urdf = resolve_robot(robot)
    if isinstance(robot, str) and robot in BUNDLED_ROBOTS:
        return load_config(urdf.with_suffix(".yaml"))
    return detect_config(urdf)


def with_offsets(config: RobotConfig, offsets: Sequence[str]) -> RobotConfig:
    """A copy of ``config`` with another default offset set (at least one)."""
    if not tuple(offsets):
        raise OffsetError(f"{config.source}: an empty offset set has nothing to calibrate")
    return replace(config, offsets=tuple(offsets))
