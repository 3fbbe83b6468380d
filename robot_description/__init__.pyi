"""Robot descriptions: URDF loading, robot configs, offset virtual joints, calibrated URDF export."""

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
from robot_description.offsets import (
    CAMERA_POSITION_OFFSETS,
    NAMED_OFFSETS,
    is_length,
    read_offsets,
    write_offsets,
)
from robot_description.urdf import BUNDLED_ROBOTS, bundled_path

__all__ = [
    "BUNDLED_ROBOTS",
    "CAMERA_POSITION_OFFSETS",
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
    "is_length",
    "load_config",
    "read_offsets",
    "resolve_config",
    "write_offsets",
]
