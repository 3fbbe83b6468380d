"""Offset names and the offsets file (``offsets.yaml``).

Offsets are the small errors the calibration finds. Most are angles [rad]:
the paper's five (``torso_roll``, ``torso_pitch``, ``neck_roll``,
``neck_pitch``, ``neck_yaw``), the camera-mount rotations ``camera_roll``,
``camera_pitch``, ``camera_yaw`` (``neck_roll`` is ``camera_roll`` under the
paper's name) and ``joint:<name>``, the zero offset of any revolute joint.
The camera position offsets ``camera_x``, ``camera_y``, ``camera_z`` are
lengths [m]: the camera moved on its mount along its own forward, left and up
axes. Files store angles in degrees and lengths in metres::

    format: ipm-calibration-offsets
    version: 1
    offsets_deg: {torso_roll: 7.0, neck_yaw: 1.4}
    offsets_m: {camera_x: 0.01}

``offsets_m`` is written only when there are lengths; a file with only
``offsets_deg`` (or only ``offsets_m``) reads as well. Read back, the angles
come first, then the lengths, each in its key's order.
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
    "camera_roll", "camera_pitch", "camera_yaw", "camera_x", "camera_y", "camera_z",
)  # fmt: skip
#: Rotations of the camera on its mount (about its forward, left and up axes).
CAMERA_MOUNT_OFFSETS = ("camera_roll", "camera_pitch", "camera_yaw")
#: Shifts of the camera on its mount (along its forward, left and up axes) [m].
CAMERA_POSITION_OFFSETS = ("camera_x", "camera_y", "camera_z")
#: Names that mean the same offset: the paper's neck roll is the camera-mount roll.
ALIASES = {"neck_roll": "camera_roll"}
JOINT_PREFIX = "joint:"
#: Offset names a camera prefix may carry (``top/camera_roll``: that camera's mount).
MOUNT_NAMES = (*CAMERA_MOUNT_OFFSETS, "neck_roll", *CAMERA_POSITION_OFFSETS)
CAMERA_SEPARATOR = "/"
#: Largest |offset| an offsets file may hold [deg] (calibration reports within 180).
MAX_OFFSET_DEG = 360.0
#: Largest |length offset| an offsets file may hold [m].
MAX_OFFSET_M = 10.0
#: The files' key of the angles [deg] and of the lengths [m].
ANGLES_KEY = "offsets_deg"
LENGTHS_KEY = "offsets_m"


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
    """Whether ``name`` is a camera-mount offset (``camera_*``, ``neck_roll``, per camera):
    a rotation or a shift of one camera on its mount."""
    return split_camera(name)[1] in MOUNT_NAMES


def is_length(name: str) -> bool:
    """Whether offset ``name`` is a length [m] (``camera_x``, ``top/camera_z``), not an
    angle [rad] like every other offset."""
    return split_camera(name)[1] in CAMERA_POSITION_OFFSETS


def file_unit(name: str) -> str:
    """The unit of offset ``name`` in files and JSON: ``"m"`` for a length, else ``"deg"``."""
    return "m" if is_length(name) else "deg"


def to_file_unit(name: str, value: float) -> float:
    """An offset's value in code units ([rad] or [m]) -> file units ([deg] or [m])."""
    return float(value) if is_length(name) else float(math.degrees(value))


def from_file_unit(name: str, value: float) -> float:
    """An offset's value in file units ([deg] or [m]) -> code units ([rad] or [m])."""
    return float(value) if is_length(name) else math.radians(value)


def split_by_unit(values: Mapping[str, float]) -> tuple[dict[str, float], dict[str, float]]:
    """Offsets in code units -> (angles {name: [deg]}, lengths {name: [m]}), each in the
    order of ``values``."""
    angles = {n: float(math.degrees(v)) for n, v in values.items() if not is_length(n)}
    lengths = {n: float(v) for n, v in values.items() if is_length(n)}
    return angles, lengths


def shown_offset(name: str, value: float, digits: int = 4) -> str:
    """One offset in code units for a message: ``"+1.4000 deg"``, a length ``"+10.00 mm"``
    (``digits`` decimals for degrees, two fewer for millimetres)."""
    if is_length(name):
        return f"{1000.0 * value:+.{max(digits - 2, 0)}f} mm"
    return f"{math.degrees(value):+.{digits}f} deg"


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
                "<camera>/camera_roll|camera_pitch|camera_yaw|camera_x|camera_y|camera_z, or "
                "joint:<revolute joint name>"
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


def offsets_mapping(values: Mapping[str, float], **extra: Any) -> dict[str, Any]:
    """The offsets-file mapping for ``values`` (code units: [rad], lengths [m]): the
    angles in degrees under ``offsets_deg``, the lengths (if any) under ``offsets_m``,
    plus extra keys."""
    angles, lengths = split_by_unit(values)
    return {
        "format": FORMAT,
        "version": 1,
        ANGLES_KEY: angles,
        **({LENGTHS_KEY: lengths} if lengths else {}),
        **extra,
    }


def write_offsets(path: str | Path, values: Mapping[str, float], **extra: Any) -> None:
    """Write an offsets file (degrees, metres) atomically; ``extra`` keys are added after."""
    text = yaml.safe_dump(offsets_mapping(values, **extra), sort_keys=False)
    atomic_write_text(path, text)


def read_offsets(path: str | Path) -> dict[str, float]:
    """Read an offsets file (or a calibration.yaml, which extends it) -> {name: [rad] or [m]}."""
    return offsets_from_mapping(read_yaml(path, OffsetError), Path(path))


def offsets_from_mapping(mapping: Any, path: str | Path) -> dict[str, float]:
    """The offsets (code units: [rad], lengths [m]) of a parsed offsets file (``path``
    names it in errors): the angles of ``offsets_deg``, then the lengths of ``offsets_m``."""
    if not isinstance(mapping, dict) or mapping.get("format") != FORMAT:
        raise OffsetError(f"{path}: key 'format' must be '{FORMAT}'")
    if mapping.get("version") != 1 or isinstance(mapping.get("version"), bool):
        raise OffsetError(f"{path}: key 'version' must be 1, got {mapping.get('version')!r}")
    if ANGLES_KEY not in mapping and LENGTHS_KEY in mapping:
        degrees: Any = {}
    else:
        degrees = mapping.get(ANGLES_KEY)
    if not isinstance(degrees, dict):
        raise OffsetError(f"{path}: key '{ANGLES_KEY}' must map offset names to degrees")
    metres = mapping.get(LENGTHS_KEY, {})
    if not isinstance(metres, dict):
        raise OffsetError(f"{path}: key '{LENGTHS_KEY}' must map offset names to metres")
    for key, entries in ((ANGLES_KEY, degrees), (LENGTHS_KEY, metres)):
        for name in entries:
            if not isinstance(name, str):
                raise OffsetError(
                    f"{path}: key '{key}': {name!r} is not an offset name; valid: "
                    f"{', '.join(NAMED_OFFSETS)}, or joint:<revolute joint name>"
                )
    keys = f"keys '{ANGLES_KEY}', '{LENGTHS_KEY}'" if metres else f"key '{ANGLES_KEY}'"
    check_offset_names([*degrees, *metres], f"{path}: {keys}")
    values: dict[str, float] = {}
    for name, value in degrees.items():
        if is_length(name):
            raise OffsetError(
                f"{path}: key '{ANGLES_KEY}.{name}': {name} is a length; give it in metres "
                f"under '{LENGTHS_KEY}'"
            )
        number = finite_number(value, MAX_OFFSET_DEG)
        if number is None:
            raise OffsetError(
                f"{path}: key '{ANGLES_KEY}.{name}' must be a finite number of degrees "
                f"(|value| <= {MAX_OFFSET_DEG:g}), got {shown_value(value)}"
            )
        values[name] = math.radians(number)
    for name, value in metres.items():
        if not is_length(name):
            raise OffsetError(
                f"{path}: key '{LENGTHS_KEY}.{name}': {name} is an angle; give it in degrees "
                f"under '{ANGLES_KEY}'"
            )
        number = finite_number(value, MAX_OFFSET_M)
        if number is None:
            raise OffsetError(
                f"{path}: key '{LENGTHS_KEY}.{name}' must be a finite number of metres "
                f"(|value| <= {MAX_OFFSET_M:g}), got {shown_value(value)}"
            )
        values[name] = number
    return values
