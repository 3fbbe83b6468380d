"""Robot descriptions: URDF loading, robot configs, offset virtual joints, calibrated URDF export."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from robot_description.config import RobotConfig, detect_config, load_config, resolve_config
    from robot_description.exceptions import (
        IpmcalError,
        JointVectorError,
        OffsetError,
        RobotConfigError,
        RobotDescriptionError,
        UnknownNameError,
        UrdfParseError,
    )
    from robot_description.export import calibrated_urdf_text, export_calibrated_urdf
    from robot_description.model import CameraPoses, OffsetPoseFunction, RobotModel
    from robot_description.offsets import NAMED_OFFSETS, read_offsets, write_offsets
    from robot_description.urdf import BUNDLED_ROBOTS, bundled_path

__all__ = [
    "BUNDLED_ROBOTS",
    "NAMED_OFFSETS",
    "CameraPoses",
    "IpmcalError",
    "JointVectorError",
    "OffsetError",
    "OffsetPoseFunction",
    "RobotConfig",
    "RobotConfigError",
    "RobotDescriptionError",
    "RobotModel",
    "UnknownNameError",
    "UrdfParseError",
    "bundled_path",
    "calibrated_urdf_text",
    "detect_config",
    "export_calibrated_urdf",
    "load_config",
    "read_offsets",
    "resolve_config",
    "write_offsets",
]


#: Each re-export's module: imported on first use, so that importing the package (or the
#: ``ipmcal`` command line) does not pull in Pinocchio, OpenCV, SciPy and matplotlib.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "robot_description.config": ("RobotConfig", "detect_config", "load_config", "resolve_config"),
    "robot_description.exceptions": (
        "IpmcalError",
        "JointVectorError",
        "OffsetError",
        "RobotConfigError",
        "RobotDescriptionError",
        "UnknownNameError",
        "UrdfParseError",
    ),
    "robot_description.export": ("calibrated_urdf_text", "export_calibrated_urdf"),
    "robot_description.model": ("CameraPoses", "OffsetPoseFunction", "RobotModel"),
    "robot_description.offsets": ("NAMED_OFFSETS", "read_offsets", "write_offsets"),
    "robot_description.urdf": ("BUNDLED_ROBOTS", "bundled_path"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})
