"""Calibration datasets from ROS 2 bags (sqlite3 or MCAP), read with the pure-Python ``rosbags``."""

from calibrate.session.rosbag.importer import (
    DEFAULT_MAX_PAIRING_GAP,
    METADATA_KEY,
    BagImportSettings,
    check_out_dir,
    check_settings,
    import_bag,
)
from calibrate.session.rosbag.messages import (
    GREY_CONVERSIONS,
    camera_from_info,
    decode_compressed,
    image_to_grey,
)
from calibrate.session.rosbag.pairing import Pairing, interpolate, pair_stamps, slerp
from calibrate.session.rosbag.report import BagImport, PairingReport
from calibrate.session.rosbag.series import ORIENTATION_MODES, QUATERNION_NORM_TOLERANCE
from calibrate.session.rosbag.stamps import format_stamp, stamp_ns
from calibrate.session.rosbag.topics import (
    CAMERA_INFO_TYPE,
    COMPRESSED_IMAGE_TYPE,
    IMAGE_TYPE,
    IMU_TYPE,
    JOINT_STATE_TYPE,
    ROBOT_DESCRIPTION_TOPIC,
    STRING_TYPE,
    BagCamera,
    BagTopics,
    parse_bag_camera,
)

__all__ = [
    "CAMERA_INFO_TYPE",
    "COMPRESSED_IMAGE_TYPE",
    "DEFAULT_MAX_PAIRING_GAP",
    "GREY_CONVERSIONS",
    "IMAGE_TYPE",
    "IMU_TYPE",
    "JOINT_STATE_TYPE",
    "METADATA_KEY",
    "ORIENTATION_MODES",
    "QUATERNION_NORM_TOLERANCE",
    "ROBOT_DESCRIPTION_TOPIC",
    "STRING_TYPE",
    "BagCamera",
    "BagImport",
    "BagImportSettings",
    "BagTopics",
    "Pairing",
    "PairingReport",
    "camera_from_info",
    "check_out_dir",
    "check_settings",
    "decode_compressed",
    "format_stamp",
    "image_to_grey",
    "import_bag",
    "interpolate",
    "pair_stamps",
    "parse_bag_camera",
    "slerp",
    "stamp_ns",
]
