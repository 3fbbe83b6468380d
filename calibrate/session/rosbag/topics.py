"""The topics of a bag: the message type of each role, the topics given (``--image-topic``,
``--camera NAME:IMAGE_TOPIC:INFO_TOPIC``, ...) or chosen (the one topic of its type)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from calibrate.exceptions import BagError, BagMessageTypeError, BagTopicError
from ipm.camera import CameraModel
from robot_description.config import CAMERA_NAME
from robot_description.plumbing.errors import IpmcalError

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
IMU_TYPE = "sensor_msgs/msg/Imu"
STRING_TYPE = "std_msgs/msg/String"
#: Where robot_state_publisher publishes the URDF (read when no robot is given).
ROBOT_DESCRIPTION_TOPIC = "/robot_description"


@dataclass(frozen=True)
class BagTopics:
    """Topic of each role; None: the one topic of the role's message type in the bag."""

    image: str | None = None
    camera_info: str | None = None
    joints: str | None = None
    imu: str | None = None


#: Role -> (its command-line option, the message types it takes).
ROLES = {
    "image": ("--image-topic", (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE)),
    "camera_info": ("--camera-info-topic", (CAMERA_INFO_TYPE,)),
    "joints": ("--joint-topic", (JOINT_STATE_TYPE,)),
    "imu": ("--imu-topic", (IMU_TYPE,)),
}


@dataclass(frozen=True)
class BagCamera:
    """One camera of a several-camera bag: its name (the robot config's), its image topic,
    and its CameraInfo topic or intrinsics file (``--camera NAME:IMAGE_TOPIC:INFO_TOPIC``)."""

    name: str
    image: str
    camera_info: str | None = None
    file: CameraModel | None = None


def parse_bag_camera(text: str) -> BagCamera:
    """``top:/top/image_raw:/top/camera_info`` -> BagCamera (the last part may be an
    intrinsics file: camera_info YAML / OpenCV)."""
    parts = text.split(":")
    if len(parts) != 3 or not CAMERA_NAME.match(parts[0]) or not parts[1] or not parts[2]:
        raise BagError(
            f"--camera {text!r}: expected NAME:IMAGE_TOPIC:INFO_TOPIC (e.g. "
            "top:/top/image_raw:/top/camera_info), or one camera_info file"
        )
    name, image, info = parts
    if Path(info).is_file():
        try:
            return BagCamera(name, image, None, CameraModel.from_file(info))
        except IpmcalError as error:
            raise BagError(f"--camera {name}: {error}") from None
    return BagCamera(name, image, info)


def topic_list(present: dict[str, str | None]) -> str:
    """The topics of a bag with their types, for messages."""
    if not present:
        return "the bag has no topics"
    return "topics in the bag: " + ", ".join(
        f"{topic} ({kind or 'several types'})" for topic, kind in sorted(present.items())
    )


def select_topic(
    present: dict[str, str | None], requested: str | None, role: str, source: str
) -> str:
    """The topic of ``role``: ``requested`` (checked), or the bag's one topic of its type."""
    option, types = ROLES[role]
    expected = " or ".join(types)
    if requested is None:
        candidates = sorted(t for t, kind in present.items() if kind in types)
        if len(candidates) == 1:
            return candidates[0]
        if not candidates:
            raise BagTopicError(
                f"{source}: no {expected} topic for {option}; {topic_list(present)}"
            )
        raise BagTopicError(
            f"{source}: several {expected} topics ({', '.join(candidates)}); choose one with "
            f"{option}"
        )
    name = requested if requested in present else "/" + requested.lstrip("/")
    if name not in present:
        raise BagTopicError(f"{source}: no topic '{requested}' ({option}); {topic_list(present)}")
    kind = present[name]
    if kind not in types:
        raise BagMessageTypeError(
            f"{source}: topic '{name}' ({option}) has message type {kind or 'several types'}; "
            f"expected {expected}"
        )
    return name
