"""ROS 2 bags for the tests, written with rosbags' Writer as a robot records them:
the messages, a recording, and small synthetic recordings with known signals."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from ipm.camera import CameraModel
from robot_description.model import RobotModel

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
NS = 1_000_000_000
EPOCH_NS = 1_700_000_000 * NS  # wall-clock ROS time, as on a robot
STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}


def header(t_ns: int, frame_id: str = "") -> object:
    sec, nanosec = divmod(int(t_ns), NS)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def image_msg(image: np.ndarray, t_ns: int, encoding: str = "mono8", step: int | None = None):
    height, width = image.shape[:2]
    channels = 1 if image.ndim == 2 else image.shape[2]
    step = step or width * channels
    rows = np.zeros((height, step), np.uint8)
    rows[:, : width * channels] = image.reshape(height, -1)
    return T["sensor_msgs/msg/Image"](
        header=header(t_ns, "camera_optical"),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=step,
        data=rows.reshape(-1),
    )


def compressed_msg(image: np.ndarray, t_ns: int, suffix: str = ".png"):
    ok, buffer = cv2.imencode(suffix, image)
    assert ok
    return T["sensor_msgs/msg/CompressedImage"](
        header=header(t_ns, "camera_optical"),
        format="mono8; png compressed" if suffix == ".png" else "jpeg",
        data=buffer.reshape(-1),
    )


def info_msg(camera: CameraModel, t_ns: int, k: np.ndarray | None = None):
    roi = T["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(t_ns, "camera_optical"),
        height=camera.height,
        width=camera.width,
        distortion_model="plumb_bob",
        d=np.asarray(camera.distortion, float),
        k=camera.camera_matrix.reshape(-1) if k is None else k,
        r=np.eye(3).reshape(-1),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def joint_msg(names: list[str], positions: np.ndarray, t_ns: int):
    return T["sensor_msgs/msg/JointState"](
        header=header(t_ns),
        name=list(names),
        position=np.asarray(positions, float),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )


def imu_msg(t_ns: int, quaternion, gyro, accel, orientation_cov0: float):
    vector = T["geometry_msgs/msg/Vector3"]
    x, y, z, w = (float(v) for v in quaternion)
    cov = np.zeros(9)
    cov[0] = orientation_cov0
    return T["sensor_msgs/msg/Imu"](
        header=header(t_ns, "imu_link"),
        orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        orientation_covariance=cov,
        angular_velocity=vector(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2])),
        angular_velocity_covariance=np.full(9, 1e-6),
        linear_acceleration=vector(x=float(accel[0]), y=float(accel[1]), z=float(accel[2])),
        linear_acceleration_covariance=np.full(9, 1e-3),
    )


@dataclass
class Recording:
    """What a robot publishes; stamps [ns of ROS time]."""

    camera: CameraModel
    image_stamps: np.ndarray
    images: list[np.ndarray]
    joint_names: list[str]
    joint_stamps: np.ndarray
    joint_values: np.ndarray  # (M, J)
    imu_stamps: np.ndarray
    imu_gyro: np.ndarray
    imu_accel: np.ndarray
    imu_quaternions: np.ndarray | None = None  # None: orientation_covariance[0] = -1
    imu_without_orientation: int = 0  # first messages with orientation_covariance[0] = -1
    compressed: bool = False
    encoding: str = "mono8"
    topics: dict[str, str | None] = field(
        default_factory=lambda: {
            "image": "/camera/image_raw",
            "info": "/camera/camera_info",
            "joints": "/joint_states",
            "imu": "/imu/data",
        }
    )
    extra: list[tuple[str, str, int, object]] = field(default_factory=list)


def write_bag(path: Path, rec: Recording, storage: str = "sqlite3") -> Path:
    """The recording as a rosbag2 (receive time = header stamp + 1 ms)."""
    messages = []
    image_type = "sensor_msgs/msg/CompressedImage" if rec.compressed else "sensor_msgs/msg/Image"
    for t, image in zip(rec.image_stamps, rec.images, strict=True):
        msg = compressed_msg(image, t) if rec.compressed else image_msg(image, t, rec.encoding)
        messages.append((rec.topics["image"], image_type, int(t), msg))
        if rec.topics["info"]:
            info = info_msg(rec.camera, t)
            messages.append((rec.topics["info"], "sensor_msgs/msg/CameraInfo", int(t), info))
    for t, values in zip(rec.joint_stamps, rec.joint_values, strict=True):
        messages.append(
            (
                rec.topics["joints"],
                "sensor_msgs/msg/JointState",
                int(t),
                joint_msg(rec.joint_names, values, t),
            )
        )
    for i, t in enumerate(rec.imu_stamps):
        if rec.imu_quaternions is None or i < rec.imu_without_orientation:
            q, cov0 = (0.0, 0.0, 0.0, 0.0), -1.0
        else:
            q, cov0 = rec.imu_quaternions[i], 1e-4
        msg = imu_msg(t, q, rec.imu_gyro[i], rec.imu_accel[i], cov0)
        messages.append((rec.topics["imu"], "sensor_msgs/msg/Imu", int(t), msg))
    messages += rec.extra
    messages.sort(key=lambda m: m[2])
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        connections = {}
        for topic, kind, _, _ in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, kind, typestore=TS)
        for topic, kind, t, msg in messages:
            writer.write(connections[topic], t + 1_000_000, TS.serialize_cdr(msg, kind))
    return path


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


def small_camera() -> CameraModel:
    return CameraModel(
        64, 48, np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]]), "plumb_bob", np.zeros(5)
    )


def joint_signal(t: np.ndarray, names: list[str]) -> np.ndarray:
    """(N, J) positions linear in time [rad], a different line per joint."""
    j = np.arange(len(names))
    return 0.01 * (j + 1) + np.outer(t, 0.1 + 0.01 * j)


def imu_rotation(t: np.ndarray) -> Rotation:
    """Constant-rate rotation about a fixed tilted axis (SLERP is exact on it)."""
    axis = np.array([1.0, 0.5, 0.2]) / np.linalg.norm([1.0, 0.5, 0.2])
    return Rotation.from_rotvec(np.outer(0.2 * t, axis))


def small_recording(
    n_images: int = 6, joint_offset_s: float = 0.0, orientation: bool = True, **overrides
) -> Recording:
    """Images at 10 Hz from t = 1 s, joints at 100 Hz (+4 ms), IMU at 200 Hz (+1 ms)."""
    names = list(kidsize().joint_names)
    image_t = 1.0 + 0.1 * np.arange(n_images)
    joint_t = np.arange(0.5, 1.0 + 0.1 * n_images + 0.5, 0.01) + 0.004
    imu_t = np.arange(0.5, 1.0 + 0.1 * n_images + 0.5, 0.005) + 0.001
    rng = np.random.default_rng(0)
    fields = dict(
        camera=small_camera(),
        image_stamps=EPOCH_NS + np.round(image_t * NS).astype(np.int64),
        images=[rng.integers(0, 255, (48, 64), dtype=np.uint8) for _ in image_t],
        joint_names=names,
        joint_stamps=EPOCH_NS + np.round((joint_t + joint_offset_s) * NS).astype(np.int64),
        joint_values=joint_signal(joint_t + joint_offset_s, names),
        imu_stamps=EPOCH_NS + np.round(imu_t * NS).astype(np.int64),
        imu_gyro=np.tile([0.0, 0.0, 0.0], (imu_t.size, 1)),
        imu_accel=np.tile([0.0, 0.0, 9.81], (imu_t.size, 1)),
        imu_quaternions=imu_rotation(imu_t).as_quat() if orientation else None,
    )
    fields.update(overrides)
    return Recording(**fields)
