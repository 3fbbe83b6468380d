"""Offset names and the offsets file (``offsets.yaml``).

Offsets are small angles [rad] that the calibration finds: the paper's five
(``torso_roll``, ``torso_pitch``, ``neck_roll``, ``neck_pitch``,
``neck_yaw``), the camera-mount rotations ``camera_roll``, ``camera_pitch``,
``camera_yaw`` (``neck_roll`` is ``camera_roll`` under the paper's name) and
``joint:<name>``, the zero offset of any revolute joint.
Files store them in degrees::

    format: ipm-calibration-offsets
    version: 1
    offsets_deg: {torso_roll: 7.0, neck_yaw: 1.4}
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from robot_description.exceptions import OffsetError
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.safe_yaml import read_yaml
from robot_description.plumbing.values import finite_number, shown_value

FORMAT = "ipm-calibration-offsets"
NAMED_OFFSETS = (
    "torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw",
    "camera_roll", "camera_pitch", "camera_yaw",
)  # fmt: skip
#: Rotations of the camera on its mount (about its forward, left and up axes).
CAMERA_MOUNT_OFFSETS = ("camera_roll", "camera_pitch", "camera_yaw")
#: Names that mean the same offset: the paper's neck roll is the camera-mount roll.
ALIASES = {"neck_roll": "camera_roll"}
JOINT_PREFIX = "joint:"
#: Offset names a camera prefix may carry (``top/camera_roll``: that camera's mount).
MOUNT_NAMES = (*CAMERA_MOUNT_OFFSETS, "neck_roll")
CAMERA_SEPARATOR = "/"
#: Largest |offset| an offsets file may hold [deg] (calibration reports within 180).
MAX_OFFSET_DEG = 360.0


def split_camera(name: str) -> tuple[str | None, str]:
    """``"top/camera_roll"`` -> ``("top", "camera_roll")``; ``"torso_roll"`` -> ``(None, ...)``."""
    if name.startswith(JOINT_PREFIX) or CAMERA_SEPARATOR not in name:
        return None, name
    camera, _, base = name.partition(CAMERA_SEPARATOR)
    return camera, base


def canonical(name: str) -> str:
    """The offset's canonical name: ``neck_roll`` -> ``camera_roll``, per camera too."""
    camera, base = split_camera(name)
    base = ALIASES.get(base, base)
    return base if camera is None else f"{camera}{CAMERA_SEPARATOR}{base}"


def is_mount(name: str) -> bool:
    """Whether ``name`` is a camera-mount offset (``camera_*``, ``neck_roll``, per camera)."""
    return split_camera(name)[1] in MOUNT_NAMES


def check_offset_names(names: Iterable[str], where: str = "offsets") -> tuple[str, ...]:
    """Validate offset names (known, no duplicates); returns them as a tuple.

    A camera-mount offset may name its camera (``top/camera_roll``); whether
    that camera exists is the robot config's to say.
    """
    result = tuple(names)
    for name in result:
        camera, base = split_camera(name)
        if camera is not None:
            if not camera or base not in MOUNT_NAMES:
                raise OffsetError(
                    f"{where}: unknown offset '{name}'; a camera prefix goes with a mount "
                    f"offset: <camera>/{' | <camera>/'.join(MOUNT_NAMES)}"
                )
            continue
        if name not in NAMED_OFFSETS and not (name.startswith(JOINT_PREFIX) and len(name) > 6):
            raise OffsetError(
                f"{where}: unknown offset '{name}'; valid: {', '.join(NAMED_OFFSETS)}, "
                "<camera>/camera_roll|camera_pitch|camera_yaw, or joint:<revolute joint name>"
            )
    duplicates = sorted({n for n in result if result.count(n) > 1})
    if duplicates:
        raise OffsetError(f"{where}: offset(s) {duplicates} given more than once")
    canonical_names = [canonical(n) for n in result]
    for name, canon in zip(result, canonical_names, strict=True):
        if canon != name and canon in result:
            raise OffsetError(
                f"{where}: '{name}' and '{canon}' are the same offset (the paper's name and "
                "ours); give one of them"
            )
    return result


def parse_offset_list(text: str) -> tuple[str, ...]:
    """``"torso_roll,neck_yaw"`` -> ``("torso_roll", "neck_yaw")`` (validated)."""
    names = check_offset_names((p.strip() for p in text.split(",") if p.strip()), "--offsets")
    if not names:  # an empty set has nothing to calibrate (it failed deep in numpy)
        raise OffsetError(
            f"--offsets: {text!r} names no offset; give comma-separated names such as "
            "torso_roll,neck_yaw"
        )
    return names


def offsets_mapping(values_rad: Mapping[str, float], **extra: Any) -> dict[str, Any]:
    """The offsets-file mapping for ``values_rad`` [rad], plus extra keys."""
    return {
        "format": FORMAT,
        "version": 1,
        "offsets_deg": {name: float(math.degrees(v)) for name, v in values_rad.items()},
        **extra,
    }


def write_offsets(path: str | Path, values_rad: Mapping[str, float], **extra: Any) -> None:
    """Write an offsets file (degrees) atomically; ``extra`` keys are added after."""
    text = yaml.safe_dump(offsets_mapping(values_rad, **extra), sort_keys=False)
    atomic_write_text(path, text)


def read_offsets(path: str | Path) -> dict[str, float]:
    """Read an offsets file (or a calibration.yaml, which extends it) -> {name: [rad]}."""
    return offsets_from_mapping(read_yaml(path, OffsetError), Path(path))


def offsets_from_mapping(mapping: Any, path: str | Path) -> dict[str, float]:
    """The offsets [rad] of a parsed offsets file (``path`` names it in errors)."""
    if not isinstance(mapping, dict) or mapping.get("format") != FORMAT:
        raise OffsetError(f"{path}: key 'format' must be '{FORMAT}'")
    if mapping.get("version") != 1 or isinstance(mapping.get("version"), bool):
        raise OffsetError(f"{path}: key 'version' must be 1, got {mapping.get('version')!r}")
    degrees = mapping.get("offsets_deg")
    if not isinstance(degrees, dict):
        raise OffsetError(f"{path}: key 'offsets_deg' must map offset names to degrees")
    for name in degrees:
        if not isinstance(name, str):
            raise OffsetError(
                f"{path}: key 'offsets_deg': {name!r} is not an offset name; valid: "
                f"{', '.join(NAMED_OFFSETS)}, or joint:<revolute joint name>"
            )
    check_offset_names(degrees, f"{path}: key 'offsets_deg'")
    values: dict[str, float] = {}
    for name, value in degrees.items():
        number = finite_number(value, MAX_OFFSET_DEG)
        if number is None:
            raise OffsetError(
                f"{path}: key 'offsets_deg.{name}' must be a finite number of degrees "
                f"(|value| <= {MAX_OFFSET_DEG:g}), got {shown_value(value)}"
            )
        values[name] = math.radians(number)
    return values
