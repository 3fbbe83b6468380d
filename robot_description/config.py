"""Robot config v1: which frames and joints of a URDF play which role.

A config is loaded from YAML (``format: ipm-calibration-robot``), or guessed
from the URDF when none is given. Guessing says what it chose and refuses
where two answers fit (see :func:`detect_config`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from robot_description.exceptions import RobotConfigError, UnknownNameError, UrdfParseError
from robot_description.fileio import read_yaml
from robot_description.urdf import BUNDLED_ROBOTS, UrdfTree, bundled_path, read_urdf

log = logging.getLogger(__name__)

FORMAT = "ipm-calibration-robot"
CONVENTIONS = ("optical", "body")
#: The paper's five offsets, the default offset set.
DEFAULT_OFFSETS = ("torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw")


@dataclass(frozen=True)
class RobotConfig:
    """Roles of a robot's frames and joints (robot-config v1).

    ``sole_offset`` is the sole point in each sole frame [m]; ``fixed_joints``
    holds joints that datasets do not record [rad]. ``notes`` lists what was
    guessed when the config was detected rather than read.
    """

    urdf: Path
    torso_frame: str
    camera_frame: str
    sole_frames: tuple[str, str]
    neck_yaw_joint: str
    neck_pitch_joint: str
    imu_frame: str | None = None
    camera_convention: str = "optical"
    sole_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offsets: tuple[str, ...] = DEFAULT_OFFSETS
    fixed_joints: Mapping[str, float] = field(default_factory=dict)
    source: str = "<detected>"
    notes: tuple[str, ...] = ()

    @property
    def imu(self) -> str:
        """The IMU frame (the torso when the robot has no IMU link)."""
        return self.imu_frame or self.torso_frame

    def to_mapping(self) -> dict[str, Any]:
        """The config as robot-config v1 keys, with ``urdf`` as an absolute path."""
        return {
            "format": FORMAT,
            "version": 1,
            "urdf": str(Path(self.urdf).resolve()),
            "torso_frame": self.torso_frame,
            "imu_frame": self.imu,
            "camera_frame": self.camera_frame,
            "camera_convention": self.camera_convention,
            "sole_frames": list(self.sole_frames),
            "sole_offset": [float(v) for v in self.sole_offset],
            "neck_yaw_joint": self.neck_yaw_joint,
            "neck_pitch_joint": self.neck_pitch_joint,
            "offsets": list(self.offsets),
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
    if mapping.get("format") != FORMAT:
        raise RobotConfigError(
            f"{source}: key 'format' must be '{FORMAT}', got {mapping.get('format')!r}"
        )
    if mapping.get("version") != 1:
        raise RobotConfigError(f"{source}: key 'version' must be 1, got {mapping.get('version')!r}")
    known = {
        "format", "version", "urdf", "torso_frame", "imu_frame", "camera_frame",
        "camera_convention", "sole_frames", "sole_offset", "neck_yaw_joint",
        "neck_pitch_joint", "offsets", "fixed_joints",
    }  # fmt: skip
    unknown = sorted(set(mapping) - known)
    if unknown:
        raise RobotConfigError(f"{source}: unknown key(s) {unknown}; valid keys: {sorted(known)}")
    urdf_value = str(_require(mapping, "urdf", source))
    urdf = bundled_path(urdf_value) if urdf_value in BUNDLED_ROBOTS else base_dir / urdf_value
    convention = mapping.get("camera_convention", "optical")
    if convention not in CONVENTIONS:
        raise RobotConfigError(
            f"{source}: key 'camera_convention' must be one of {CONVENTIONS}, got {convention!r}"
        )
    soles = _require(mapping, "sole_frames", source)
    if not (
        isinstance(soles, Sequence) and len(soles) == 2 and all(isinstance(s, str) for s in soles)
    ):
        raise RobotConfigError(f"{source}: key 'sole_frames' must be [left, right], got {soles!r}")
    offset = mapping.get("sole_offset", [0.0, 0.0, 0.0])
    try:
        offset_values = tuple(float(v) for v in offset)
    except (TypeError, ValueError):
        offset_values = ()
    if len(offset_values) != 3 or not np.all(np.isfinite(offset_values)):
        raise RobotConfigError(f"{source}: key 'sole_offset' must be 3 finite numbers [m]")
    offsets = mapping.get("offsets", list(DEFAULT_OFFSETS))
    if not (isinstance(offsets, Sequence) and all(isinstance(o, str) for o in offsets)):
        raise RobotConfigError(f"{source}: key 'offsets' must be a list of offset names")
    fixed = mapping.get("fixed_joints") or {}
    if not isinstance(fixed, Mapping):
        raise RobotConfigError(f"{source}: key 'fixed_joints' must map joint names to [rad]")
    try:
        fixed_values = {str(k): float(v) for k, v in fixed.items()}
    except (TypeError, ValueError):
        raise RobotConfigError(
            f"{source}: key 'fixed_joints' values must be numbers [rad]"
        ) from None
    return RobotConfig(
        urdf=urdf,
        torso_frame=_name(mapping, "torso_frame", source),  # type: ignore[arg-type]
        imu_frame=_name(mapping, "imu_frame", source, required=False),
        camera_frame=_name(mapping, "camera_frame", source),  # type: ignore[arg-type]
        camera_convention=convention,
        sole_frames=(soles[0], soles[1]),
        sole_offset=offset_values,  # type: ignore[arg-type]
        neck_yaw_joint=_name(mapping, "neck_yaw_joint", source),  # type: ignore[arg-type]
        neck_pitch_joint=_name(mapping, "neck_pitch_joint", source),  # type: ignore[arg-type]
        offsets=tuple(offsets),
        fixed_joints=fixed_values,
        source=source,
    )


def load_config(path: str | Path, urdf: str | Path | None = None) -> RobotConfig:
    """Read a robot config YAML file; ``urdf`` (if given) overrides its ``urdf`` key."""
    path = Path(path)
    mapping = read_yaml(path, RobotConfigError)
    if isinstance(mapping, dict) and urdf is not None:
        mapping = {**mapping, "urdf": str(Path(urdf).resolve())}
    config = config_from_mapping(mapping, str(path), path.parent)
    validate_config(config, UrdfTree.from_element(read_urdf(config.urdf)[1], str(config.urdf)))
    return config


def validate_config(config: RobotConfig, tree: UrdfTree) -> None:
    """Check every name of ``config`` against the URDF tree; raise with close names."""
    where = config.source
    for key, frame in (
        ("torso_frame", config.torso_frame),
        ("imu_frame", config.imu),
        ("camera_frame", config.camera_frame),
        ("sole_frames", config.sole_frames[0]),
        ("sole_frames", config.sole_frames[1]),
    ):
        if frame not in tree.links:
            raise UnknownNameError("frame", frame, tree.links, where=f"{where}: key '{key}'")
    for key in ("neck_yaw_joint", "neck_pitch_joint"):
        name = getattr(config, key)
        if name not in tree.joints:
            raise UnknownNameError("joint", name, tree.joints, where=f"{where}: key '{key}'")
        if tree.joints[name].type not in ("revolute", "continuous"):
            raise RobotConfigError(
                f"{where}: key '{key}': joint '{name}' is {tree.joints[name].type}, not revolute"
            )
    for name in config.fixed_joints:
        if name not in tree.joints:
            raise UnknownNameError("joint", name, tree.joints, where=f"{where}: key 'fixed_joints'")
    for frame in (config.camera_frame, config.imu, *config.sole_frames):
        tree.path(config.torso_frame, frame)  # raises when torso is not an ancestor
    path_names = [j.name for j in tree.path(config.torso_frame, config.camera_frame)]
    for key in ("neck_yaw_joint", "neck_pitch_joint"):
        if getattr(config, key) not in path_names:
            raise RobotConfigError(
                f"{where}: key '{key}': joint '{getattr(config, key)}' is not on the path "
                f"{config.torso_frame} -> {config.camera_frame} ({path_names})"
            )


def _side(name: str) -> str | None:
    lowered = name.lower()
    if lowered.startswith(("l_", "left")) or "_l_" in lowered or lowered.endswith("_l"):
        return "left"
    if lowered.startswith(("r_", "right")) or "_r_" in lowered or lowered.endswith("_r"):
        return "right"
    return None


def detect_config(urdf: str | Path) -> RobotConfig:
    """Guess a robot config from a URDF alone; notes say what was guessed.

    Rules: torso = the root link; camera = the one link named like a camera
    (``camera``/``cam``), preferring names with ``optical`` (optical
    convention); neck = the revolute joints on the path torso -> camera, the
    one whose axis is closest to the torso's z is the yaw; IMU = the one link
    named ``imu`` fixed to the torso (else the torso); soles = links named
    ``sole`` with a left/right prefix. Where no or several answers fit, a
    :class:`RobotConfigError` asks for a config and names the candidates.
    """
    urdf = Path(urdf)
    tree = UrdfTree.from_element(read_urdf(urdf)[1], str(urdf))
    notes: list[str] = []
    problems: list[str] = []  # every role that cannot be detected, reported together
    torso = tree.root
    notes.append(f"torso_frame: root link '{torso}'")

    cameras = [link for link in tree.links if "cam" in link.lower()]
    optical = [link for link in cameras if "optical" in link.lower()]
    candidates = optical or cameras
    camera, convention, yaw, pitch = "", "optical", "", ""
    if len(candidates) != 1:
        problems.append(f"camera_frame (candidates: {candidates or 'none'})")
    else:
        camera = candidates[0]
        convention = "optical" if optical else "body"
        notes.append(f"camera_frame: '{camera}' ({convention} convention, from its name)")
        neck = [j for j in tree.path(torso, camera) if j.type in ("revolute", "continuous")]
        if len(neck) != 2:
            problems.append(
                "neck_yaw_joint/neck_pitch_joint (revolute joints torso -> camera: "
                f"{[j.name for j in neck]})"
            )
        else:
            z_alignment = []
            for joint in neck:
                rotation, _ = tree.fixed_placement(torso, joint.child)
                z_alignment.append(abs((rotation @ joint.axis)[2]))
            yaw_index = int(np.argmax(z_alignment))
            yaw, pitch = neck[yaw_index].name, neck[1 - yaw_index].name
            notes.append(f"neck joints: yaw '{yaw}', pitch '{pitch}' (axes in the torso frame)")

    imu_links = [
        link
        for link in tree.links
        if "imu" in link.lower() and all(j.type == "fixed" for j in _safe_path(tree, torso, link))
    ]
    imu = imu_links[0] if len(imu_links) == 1 else None
    if len(imu_links) > 1:
        problems.append(f"imu_frame (candidates: {imu_links})")
    else:
        notes.append(
            f"imu_frame: '{imu}'" if imu else f"imu_frame: none, the IMU is the torso '{torso}'"
        )

    soles: dict[str, list[str]] = {"left": [], "right": []}
    for link in tree.links:
        side = _side(link)
        if "sole" in link.lower() and side:
            soles[side].append(link)
    if len(soles["left"]) != 1 or len(soles["right"]) != 1:
        problems.append(
            f"sole_frames (found left {soles['left']}, right {soles['right']}; a robot with only "
            "ankle links needs sole_frames and sole_offset)"
        )
    if problems:
        raise RobotConfigError(
            f"{urdf}: cannot auto-detect {'; '.join(problems)}; write a robot config (--config) "
            f"with these keys (detected: {'; '.join(notes)})"
        )
    notes.append(f"sole_frames: '{soles['left'][0]}', '{soles['right'][0]}'")
    config = RobotConfig(
        urdf=urdf,
        torso_frame=torso,
        imu_frame=imu,
        camera_frame=camera,
        camera_convention=convention,
        sole_frames=(soles["left"][0], soles["right"][0]),
        neck_yaw_joint=yaw,
        neck_pitch_joint=pitch,
        source=f"<detected from {urdf}>",
        notes=tuple(notes),
    )
    validate_config(config, tree)
    return config


def _safe_path(tree: UrdfTree, ancestor: str, link: str) -> list:
    try:
        return tree.path(ancestor, link)
    except UrdfParseError:  # not below the torso: not a candidate
        return [None]  # type: ignore[list-item]


def resolve_config(robot: str | Path, config: str | Path | None = None) -> RobotConfig:
    """The config for ``robot`` (URDF path or bundled name) and an optional config file.

    Order: an explicit config file; the bundled robot's own config; a
    ``<urdf stem>.yaml`` / ``robot.yaml`` config beside the URDF (it must name
    this URDF); else detection from the URDF.
    """
    if config is not None:
        urdf = None if robot is None else _urdf_path(robot)
        return load_config(config, urdf=urdf)
    urdf = _urdf_path(robot)
    if isinstance(robot, str) and robot in BUNDLED_ROBOTS:
        return load_config(urdf.with_suffix(".yaml"))
    return detect_config(urdf)


def _urdf_path(robot: str | Path) -> Path:
    from robot_description.urdf import resolve_robot

    return resolve_robot(robot)


def with_offsets(config: RobotConfig, offsets: Sequence[str]) -> RobotConfig:
    """A copy of ``config`` with another default offset set."""
    return replace(config, offsets=tuple(offsets))
