"""Everything of a bag but the images, read in one pass: the JointState and Imu samples,
the CameraInfo messages and the URDF of /robot_description."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader

from calibrate.exceptions import BagMessageError
from calibrate.session.rosbag.bag_file import read_messages
from calibrate.session.rosbag.stamps import stamp_ns
from calibrate.session.rosbag.topics import ROBOT_DESCRIPTION_TOPIC


@dataclass
class Recording:
    """Everything but the images, in bag order (stamps in ns of ROS time)."""

    camera_infos: list[Any] = field(default_factory=list)
    joint_stamps: dict[str, list[int]] = field(default_factory=dict)
    joint_values: dict[str, list[float]] = field(default_factory=dict)
    joint_messages: int = 0
    imu_stamps: list[int] = field(default_factory=list)
    imu_rows: list[list[float]] = field(default_factory=list)  # q(4), cov0, w(3), cov0, a(3), cov0
    imu_frame: str = ""
    urdf_text: str | None = None
    #: several cameras: CameraInfo topic -> its messages
    camera_infos_by_topic: dict[str, list[Any]] = field(default_factory=dict)


def add_joint_state(recording: Recording, message: Any, where: str) -> None:
    """A ``sensor_msgs/JointState`` added: one sample per named joint."""
    names = [str(n) for n in message.name]
    positions = np.asarray(message.position, dtype=float)
    if positions.shape != (len(names),):
        raise BagMessageError(
            f"{where}: {len(names)} joint names but {positions.size} positions; a JointState "
            f"needs one position per name"
        )
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise BagMessageError(f"{where}: joint name(s) {', '.join(duplicates)} appear twice")
    stamp = stamp_ns(message.header)
    for name, value in zip(names, positions.tolist(), strict=True):
        recording.joint_stamps.setdefault(name, []).append(stamp)
        recording.joint_values.setdefault(name, []).append(value)
    recording.joint_messages += 1


def add_imu(recording: Recording, message: Any) -> None:
    """A ``sensor_msgs/Imu`` added as one row of ``imu_rows``."""
    q, w, a = message.orientation, message.angular_velocity, message.linear_acceleration
    recording.imu_stamps.append(stamp_ns(message.header))
    recording.imu_rows.append(
        [
            q.x, q.y, q.z, q.w, float(message.orientation_covariance[0]),
            w.x, w.y, w.z, float(message.angular_velocity_covariance[0]),
            a.x, a.y, a.z, float(message.linear_acceleration_covariance[0]),
        ]
    )  # fmt: skip
    recording.imu_frame = recording.imu_frame or str(message.header.frame_id)


def read_recording(
    reader: Reader,
    selected: dict[str, str | None],
    want_urdf: bool,
    source: str,
    info_topics: Sequence[str] = (),
) -> Recording:
    """The samples of the ``selected`` role topics (not the images), the CameraInfo messages
    of ``info_topics`` (several cameras) and, with ``want_urdf``, /robot_description."""
    recording = Recording(camera_infos_by_topic={t: [] for t in info_topics})
    topics = [t for role, t in selected.items() if role != "image" and t is not None]
    topics += [t for t in info_topics if t not in topics]
    if want_urdf:
        topics.append(ROBOT_DESCRIPTION_TOPIC)
    counts: Counter[str] = Counter()
    for topic, message in read_messages(reader, topics, source):
        where = f"{source}: {topic} message {counts[topic]}"
        counts[topic] += 1
        if topic == selected["joints"]:
            add_joint_state(recording, message, where)
        elif topic == selected["imu"]:
            add_imu(recording, message)
        elif topic == selected.get("camera_info"):
            recording.camera_infos.append(message)
        elif topic in recording.camera_infos_by_topic:
            recording.camera_infos_by_topic[topic].append(message)
        elif topic == ROBOT_DESCRIPTION_TOPIC and recording.urdf_text is None:
            recording.urdf_text = str(message.data)
    return recording
