"""Calibration datasets from ROS 2 bags (sqlite3 or MCAP), read with the pure-Python ``rosbags``.

``import_bag`` turns one recording of the robot on the carpet into a dataset
(docs/dataset-format.md) with its images, then detects the markers: version 2
with the joint states as joints.csv (default), else version 1. What is read
(docs/ros2-bags.md):

- images: ``sensor_msgs/Image`` (mono8, rgb8, bgr8, rgba8, bgra8, 8-bit Bayer,
  yuv422) stored as grey PNG, or ``sensor_msgs/CompressedImage`` (png, jpeg)
  stored byte for byte;
- intrinsics: ``sensor_msgs/CameraInfo`` (every message must agree), or a file;
- joints: ``sensor_msgs/JointState``; a message may carry any subset of the joints;
- IMU: ``sensor_msgs/Imu``: its orientation field (dataset ``orientation: frames``)
  or its raw gyro / accel samples (``orientation: imu``: the EKF runs at calibration).

Time: header stamps everywhere, never the bag's receive time. An image is
paired with the last sample at or before its stamp and the first one after:
joint positions are interpolated linearly, the orientation by SLERP. Every
joint and the IMU stream need a sample within ``max_pairing_gap`` on both sides
of the image (or one exactly at its stamp), else BagPairingError names the
image (with ``skip_unpaired`` the image is left out and counted). Dataset
stamps are seconds after ``ros2_bag.stamp_origin`` (a whole second of ROS time,
in dataset.yaml), so float64 keeps the nanoseconds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import math
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from calibrate.exceptions import (
    BagError,
    BagJointError,
    BagMessageError,
    BagMessageTypeError,
    BagPairingError,
    BagReadError,
    BagTopicError,
    DatasetError,
)
from calibrate.session.dataset import (
    CAMERA_IMAGE_PATTERN,
    IMAGE_PATTERN,
    Dataset,
    Detections,
    FrameTable,
    Placement,
)
from calibrate.session.joint_stream import JointStream
from calibrate.session.writer import write_dataset
from calibrate.targets.carpet.detect import DetectionReport, Progress, detect_dataset
from calibrate.targets.carpet.layout import Carpet, default_carpet, load_carpet
from estimation.imu_log import ImuSamples
from ipm.camera import CameraModel
from robot_description.model import RobotModel
from robot_description.plumbing.errors import IpmcalError, close_names
from robot_description.plumbing.files import atomic_write_bytes, atomic_write_text
from robot_description.urdf import BUNDLED_ROBOTS

try:  # the sqlite3 storage of rosbags; its errors can surface while reading messages
    import apsw

    _STORAGE_ERRORS: tuple[type[BaseException], ...] = (ReaderError, OSError, apsw.Error)
except ImportError:  # pragma: no cover
    _STORAGE_ERRORS = (ReaderError, OSError)

log = logging.getLogger(__name__)

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
IMU_TYPE = "sensor_msgs/msg/Imu"
STRING_TYPE = "std_msgs/msg/String"
#: Where robot_state_publisher publishes the URDF (read when no robot is given).
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
ORIENTATION_MODES = ("auto", "field", "ekf")
#: Default largest distance [s] from an image to the samples around it.
DEFAULT_MAX_PAIRING_GAP = 0.05
#: Largest accepted | |q| - 1 | of an Imu orientation (it is normalized).
QUATERNION_NORM_TOLERANCE = 1e-2
#: Metadata key in dataset.yaml with the bag, topics and stamp origin.
METADATA_KEY = "ros2_bag"
_NS = 1_000_000_000

#: sensor_msgs/Image encoding -> (channels, cv2 conversion to grey or None).
#: ROS Bayer names are the top-left 2x2 pattern; OpenCV names the second row's
#: pattern (cv_bridge's mapping), hence rggb8 -> BayerBG.
GREY_CONVERSIONS: dict[str, tuple[int, int | None]] = {
    "mono8": (1, None),
    "8UC1": (1, None),
    "bgr8": (3, cv2.COLOR_BGR2GRAY),
    "8UC3": (3, cv2.COLOR_BGR2GRAY),
    "rgb8": (3, cv2.COLOR_RGB2GRAY),
    "bgra8": (4, cv2.COLOR_BGRA2GRAY),
    "8UC4": (4, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, cv2.COLOR_RGBA2GRAY),
    "bayer_rggb8": (1, cv2.COLOR_BayerBG2GRAY),
    "bayer_bggr8": (1, cv2.COLOR_BayerRG2GRAY),
    "bayer_gbrg8": (1, cv2.COLOR_BayerGR2GRAY),
    "bayer_grbg8": (1, cv2.COLOR_BayerGB2GRAY),
    "yuv422": (2, cv2.COLOR_YUV2GRAY_UYVY),
    "uyvy": (2, cv2.COLOR_YUV2GRAY_UYVY),
    "yuv422_yuy2": (2, cv2.COLOR_YUV2GRAY_YUY2),
    "yuyv": (2, cv2.COLOR_YUV2GRAY_YUY2),
}


@functools.cache
def _typestore() -> Any:
    # sensor_msgs Image/CameraInfo/JointState/Imu are unchanged from Foxy to Jazzy.
    return get_typestore(Stores.ROS2_HUMBLE)


# ----------------------------------------------------------------------------- stamps


def stamp_ns(header: Any) -> int:
    """Header stamp [ns of ROS time]."""
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


def format_stamp(ns: int) -> str:
    """``sec.nanosec`` text of a ROS time [ns] (as ``ros2 topic echo`` shows it)."""
    sec, nanosec = divmod(int(ns), _NS)
    return f"{sec}.{nanosec:09d}"


# ---------------------------------------------------------------------------- pairing


@dataclass(frozen=True, eq=False)
class Pairing:
    """Where query stamps fall in a series of sample stamps.

    Attributes:
        left: (N,) index of the last sample at or before each query.
        right: (N,) index of the first sample after it (``left`` on an exact hit).
        weight: (N,) interpolation weight of ``right`` in [0, 1].
        before: (N,) [s] query - left sample (inf without one).
        after: (N,) [s] right sample - query (0 on an exact hit, inf without one).
        paired: (N,) True where both samples are within ``max_gap`` (or one hits exactly).
    """

    left: np.ndarray
    right: np.ndarray
    weight: np.ndarray
    before: np.ndarray
    after: np.ndarray
    paired: np.ndarray

    @property
    def nearest(self) -> np.ndarray:
        """(N,) [s] distance from each query to its nearest sample (the pairing error)."""
        return np.minimum(self.before, self.after)


def pair_stamps(samples: np.ndarray, queries: np.ndarray, max_gap: float) -> Pairing:
    """Pair each query stamp with the samples around it.

    Args:
        samples: (M,) [s] strictly increasing sample stamps, M >= 1.
        queries: (N,) [s] query stamps (image stamps).
        max_gap: [s] largest distance to the sample on either side.
    """
    samples = np.asarray(samples, dtype=float)
    queries = np.asarray(queries, dtype=float).reshape(-1)
    count = samples.shape[0]
    index = np.searchsorted(samples, queries, side="right") - 1
    has_left = index >= 0
    left = np.clip(index, 0, count - 1)
    right = np.clip(index + 1, 0, count - 1)
    has_right = index + 1 < count
    exact = has_left & (samples[left] == queries)
    right = np.where(exact, left, right)
    before = np.where(has_left, queries - samples[left], np.inf)
    after = np.where(exact, 0.0, np.where(has_right, samples[right] - queries, np.inf))
    paired = exact | ((before <= max_gap) & (after <= max_gap))
    span = samples[right] - samples[left]
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(paired & ~exact & (span > 0), before / span, 0.0)
    return Pairing(left, right, weight, before, after, paired)


def interpolate(pairing: Pairing, values: np.ndarray) -> np.ndarray:
    """(N, ...) values linearly interpolated at the paired stamps; ``values`` is (M, ...)."""
    values = np.asarray(values, dtype=float)
    w = pairing.weight.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[pairing.left] + w * (values[pairing.right] - values[pairing.left])


def slerp(pairing: Pairing, quaternions: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw orientations by SLERP at the paired stamps; ``quaternions`` is (M, 4)."""
    quaternions = np.asarray(quaternions, dtype=float)
    start = Rotation.from_quat(quaternions[pairing.left])
    end = Rotation.from_quat(quaternions[pairing.right])
    step = (start.inv() * end).as_rotvec()  # shortest arc
    out = (start * Rotation.from_rotvec(pairing.weight[:, None] * step)).as_quat()
    # keep the sign of the samples so that a column does not flip hemispheres
    flip = np.einsum("ij,ij->i", out, quaternions[pairing.left]) < 0
    out[flip] *= -1.0
    return out


def _sorted_unique(stamps: np.ndarray) -> tuple[np.ndarray, int]:
    """Row order sorting ``stamps``, keeping the last of equal stamps; how many were dropped."""
    order = np.argsort(stamps, kind="stable")
    ordered = stamps[order]
    keep = np.append(ordered[1:] != ordered[:-1], True)
    return order[keep], int((~keep).sum())


# ------------------------------------------------------------------ message conversion


def image_to_grey(message: Any, where: str) -> np.ndarray:
    """(H, W) uint8 grey image of a ``sensor_msgs/Image``; BagMessageError names ``where``."""
    encoding = str(message.encoding)
    if encoding not in GREY_CONVERSIONS:
        raise BagMessageError(
            f"{where}: image encoding '{encoding}' is not supported; supported: "
            f"{', '.join(GREY_CONVERSIONS)}"
        )
    channels, code = GREY_CONVERSIONS[encoding]
    height, width, step = int(message.height), int(message.width), int(message.step)
    data = np.asarray(message.data, dtype=np.uint8)
    if height <= 0 or width <= 0:
        raise BagMessageError(f"{where}: empty image ({width} x {height})")
    if step < width * channels or data.size < step * height:
        raise BagMessageError(
            f"{where}: {encoding} image of {width} x {height} px needs step >= "
            f"{width * channels} and {step * height} bytes, got step {step} and {data.size} bytes"
        )
    rows = data[: step * height].reshape(height, step)[:, : width * channels]
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows
    grey = pixels if code is None else cv2.cvtColor(pixels, code)
    return np.ascontiguousarray(grey)


def decode_compressed(message: Any, where: str) -> tuple[np.ndarray, bytes, str]:
    """A ``sensor_msgs/CompressedImage``: (grey (H, W) uint8, the file bytes, '.png' or '.jpg')."""
    data = np.asarray(message.data, dtype=np.uint8)
    raw = data.tobytes()
    if raw.startswith(b"\x89PNG\r\n\x1a\n"):
        suffix = ".png"
    elif raw.startswith(b"\xff\xd8"):
        suffix = ".jpg"
    else:
        raise BagMessageError(
            f"{where}: compressed image (format '{message.format}') is neither PNG nor JPEG; "
            f"supported: png, jpeg (compressedDepth is not an image for marker detection)"
        )
    grey = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise BagMessageError(f"{where}: cannot decode the {suffix[1:]} image (corrupt data)")
    return grey, raw, suffix


def camera_from_info(message: Any, where: str) -> CameraModel:
    """The camera model of a ``sensor_msgs/CameraInfo`` (k, d, distortion_model, size)."""
    if int(message.binning_x) > 1 or int(message.binning_y) > 1:
        raise BagMessageError(
            f"{where}: binning {message.binning_x} x {message.binning_y} is not supported; "
            f"record the full-resolution image"
        )
    roi = message.roi
    full = (int(roi.width), int(roi.height)) in ((0, 0), (int(message.width), int(message.height)))
    if not full or int(roi.x_offset) or int(roi.y_offset):
        raise BagMessageError(f"{where}: a region of interest is not supported (roi {roi})")
    k = np.asarray(message.k, dtype=float)
    if k.shape != (9,) or not np.any(k):
        raise BagMessageError(
            f"{where}: k is {k.tolist()}; the camera is not calibrated (calibrate its "
            f"intrinsics first, e.g. with ROS camera_calibration, or pass a camera file)"
        )
    try:
        return CameraModel(
            width=int(message.width),
            height=int(message.height),
            camera_matrix=k.reshape(3, 3),
            distortion_model=str(message.distortion_model),
            distortion=np.asarray(message.d, dtype=float),
        )
    except IpmcalError as error:
        raise BagMessageError(f"{where}: {error}") from None


def _same_camera(a: Any, b: Any) -> bool:
    return (
        (int(a.width), int(a.height), str(a.distortion_model))
        == (int(b.width), int(b.height), str(b.distortion_model))
        and np.array_equal(np.asarray(a.k), np.asarray(b.k))
        and np.array_equal(np.asarray(a.d), np.asarray(b.d))
    )


# --------------------------------------------------------------------------- topics


@dataclass(frozen=True)
class BagTopics:
    """Topic of each role; None: the one topic of the role's message type in the bag."""

    image: str | None = None
    camera_info: str | None = None
    joints: str | None = None
    imu: str | None = None


_ROLES = {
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
    from robot_description.config import CAMERA_NAME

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


def _topic_list(present: dict[str, str | None]) -> str:
    if not present:
        return "the bag has no topics"
    return "topics in the bag: " + ", ".join(
        f"{topic} ({kind or 'several types'})" for topic, kind in sorted(present.items())
    )


def _select_topic(
    present: dict[str, str | None], requested: str | None, role: str, source: str
) -> str:
    option, types = _ROLES[role]
    expected = " or ".join(types)
    if requested is None:
        candidates = sorted(t for t, kind in present.items() if kind in types)
        if len(candidates) == 1:
            return candidates[0]
        if not candidates:
            raise BagTopicError(
                f"{source}: no {expected} topic for {option}; {_topic_list(present)}"
            )
        raise BagTopicError(
            f"{source}: several {expected} topics ({', '.join(candidates)}); choose one with "
            f"{option}"
        )
    name = requested if requested in present else "/" + requested.lstrip("/")
    if name not in present:
        raise BagTopicError(f"{source}: no topic '{requested}' ({option}); {_topic_list(present)}")
    kind = present[name]
    if kind not in types:
        raise BagMessageTypeError(
            f"{source}: topic '{name}' ({option}) has message type {kind or 'several types'}; "
            f"expected {expected}"
        )
    return name


# ------------------------------------------------------------------------- bag reading


@contextlib.contextmanager
def _open_bag(path: Path) -> Iterator[Reader]:
    if not path.exists():
        raise BagReadError(
            f"{path}: no such bag (a rosbag2 directory with metadata.yaml, or a .db3 / .mcap file)"
        )
    try:
        reader = Reader(path)
        reader.open()
    except _STORAGE_ERRORS as error:
        raise BagReadError(f"{path}: cannot open the bag: {error}") from None
    try:
        yield reader
    finally:
        reader.close()


def _messages(reader: Reader, topics: Sequence[str], source: str) -> Iterator[tuple[str, Any]]:
    """(topic, deserialized message) of ``topics`` in bag order."""
    connections = [c for c in reader.connections if c.topic in topics]
    store = _typestore()
    counts: Counter[str] = Counter()
    iterator = reader.messages(connections=connections)
    while True:
        try:
            connection, _, raw = next(iterator)
        except StopIteration:
            return
        except _STORAGE_ERRORS as error:
            raise BagReadError(f"{source}: cannot read the messages: {error}") from None
        topic = connection.topic
        try:
            message = store.deserialize_cdr(raw, connection.msgtype)
        except SerdeError as error:
            raise BagReadError(
                f"{source}: {topic} message {counts[topic]}: cannot decode the "
                f"{connection.msgtype}: {error}"
            ) from None
        counts[topic] += 1
        yield topic, message


@dataclass
class _Recording:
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


def _add_joint_state(recording: _Recording, message: Any, where: str) -> None:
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


def _add_imu(recording: _Recording, message: Any) -> None:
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


def _read_small_topics(
    reader: Reader,
    selected: dict[str, str | None],
    want_urdf: bool,
    source: str,
    info_topics: Sequence[str] = (),
) -> _Recording:
    recording = _Recording(camera_infos_by_topic={t: [] for t in info_topics})
    topics = [t for role, t in selected.items() if role != "image" and t is not None]
    topics += [t for t in info_topics if t not in topics]
    if want_urdf:
        topics.append(ROBOT_DESCRIPTION_TOPIC)
    counts: Counter[str] = Counter()
    for topic, message in _messages(reader, topics, source):
        where = f"{source}: {topic} message {counts[topic]}"
        counts[topic] += 1
        if topic == selected["joints"]:
            _add_joint_state(recording, message, where)
        elif topic == selected["imu"]:
            _add_imu(recording, message)
        elif topic == selected.get("camera_info"):
            recording.camera_infos.append(message)
        elif topic in recording.camera_infos_by_topic:
            recording.camera_infos_by_topic[topic].append(message)
        elif topic == ROBOT_DESCRIPTION_TOPIC and recording.urdf_text is None:
            recording.urdf_text = str(message.data)
    return recording


# ------------------------------------------------------------------------- the streams


@dataclass(frozen=True, eq=False)
class _Stream:
    """One series of sample stamps [s after the origin], strictly increasing."""

    label: str
    stamps: np.ndarray


@dataclass(frozen=True, eq=False)
class _JointSeries:
    """Joints that share one stamp series: names and (M, J) positions [rad or m]."""

    stream: _Stream
    names: tuple[str, ...]
    values: np.ndarray


def _joint_series(
    recording: _Recording, names: Sequence[str], origin: int, topic: str
) -> tuple[list[_JointSeries], int, dict[str, int]]:
    """Group the joints by stamp series; samples dropped for repeated stamps / non-finite values."""
    groups: dict[bytes, tuple[np.ndarray, list[str], list[np.ndarray]]] = {}
    repeated = 0
    non_finite: dict[str, int] = {}
    for name in names:
        stamps = np.asarray(recording.joint_stamps[name], dtype=np.int64)
        values = np.asarray(recording.joint_values[name], dtype=float)
        finite = np.isfinite(values)
        if not finite.all():
            non_finite[name] = int((~finite).sum())
            stamps, values = stamps[finite], values[finite]
        if stamps.size == 0:
            raise BagMessageError(f"{topic}: joint '{name}' has no finite position")
        order, dropped = _sorted_unique(stamps)
        repeated += dropped
        key = stamps[order].tobytes()
        group = groups.setdefault(key, (stamps[order], [], []))
        group[1].append(name)
        group[2].append(values[order])
    series = []
    for stamps, group_names, columns in groups.values():
        joined = ", ".join(f"'{n}'" for n in group_names[:3])
        more = f" (+{len(group_names) - 3} more)" if len(group_names) > 3 else ""
        label = f"joint state of {joined}{more} on {topic}"
        seconds = (stamps - origin) / _NS
        series.append(
            _JointSeries(_Stream(label, seconds), tuple(group_names), np.column_stack(columns))
        )
    return series, repeated, non_finite


@dataclass(frozen=True, eq=False)
class _ImuLog:
    """IMU messages sorted by stamp: ns stamps, (M, 13) rows as in ``_Recording.imu_rows``."""

    stamps_ns: np.ndarray
    rows: np.ndarray
    repeated: int

    @property
    def orientation_valid(self) -> np.ndarray:
        q = self.rows[:, :4]
        norm = np.linalg.norm(q, axis=1)
        return np.isfinite(norm) & (norm > 1e-9) & (self.rows[:, 4] != -1.0)

    @property
    def raw_valid(self) -> np.ndarray:
        """(M,) gyro and accel both present (covariance[0] != -1) and finite."""
        rows = self.rows
        return (
            (rows[:, 8] != -1.0)
            & (rows[:, 12] != -1.0)
            & np.isfinite(rows[:, 5:8]).all(axis=1)
            & np.isfinite(rows[:, 9:12]).all(axis=1)
        )


def _imu_log(recording: _Recording) -> _ImuLog:
    stamps = np.asarray(recording.imu_stamps, dtype=np.int64)
    rows = np.asarray(recording.imu_rows, dtype=float).reshape(-1, 13)
    order, repeated = _sorted_unique(stamps)
    return _ImuLog(stamps[order], rows[order], repeated)


def _orientation_source(mode: str, imu: _ImuLog, topic: str) -> str:
    """'field' or 'ekf' for ``--orientation mode``."""
    total = imu.stamps_ns.size
    valid = imu.orientation_valid
    raw = imu.raw_valid
    if mode == "field" or (mode == "auto" and valid.all()):
        if not valid.any():
            raise BagMessageError(
                f"{topic}: --orientation field, but none of the {total} Imu messages has an "
                f"orientation (orientation_covariance[0] = -1 or a zero quaternion); use "
                f"--orientation ekf"
            )
        norms = np.linalg.norm(imu.rows[valid, :4], axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
        if bad.size:
            stamp = int(imu.stamps_ns[np.flatnonzero(valid)[bad[0]]])
            raise BagMessageError(
                f"{topic}: message at stamp {format_stamp(stamp)} has an orientation of norm "
                f"{norms[bad[0]]:.6g}; expected a unit quaternion ({bad.size} such messages)"
            )
        return "field"
    if not raw.any():
        reason = (
            "" if mode == "ekf" else f" and {int((~valid).sum())} of {total} lack an orientation"
        )
        raise BagMessageError(
            f"{topic}: no Imu message has both angular_velocity and linear_acceleration "
            f"(covariance[0] = -1 or non-finite){reason}: the EKF cannot run"
        )
    if mode == "auto":
        log.info("%s: %d of %d messages lack an orientation: EKF", topic, (~valid).sum(), total)
    return "ekf"


# --------------------------------------------------------------------------- reports


@dataclass(frozen=True, eq=False)
class PairingReport:
    """How close in time each frame's image is to its samples.

    Attributes:
        joint_gap: (F,) [s] per frame, the largest over joints of the distance to
            the nearest joint state.
        imu_gap: (F,) [s] distance to the nearest IMU sample used.
        max_gap: [s] the pairing limit on either side.
        left_out: reason -> images left out (``skip_unpaired``).
    """

    joint_gap: np.ndarray
    imu_gap: np.ndarray
    max_gap: float
    left_out: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        """One or two lines for the terminal."""

        def stats(gaps: np.ndarray) -> str:
            return f"median {1e3 * np.median(gaps):.1f} ms, max {1e3 * gaps.max():.1f} ms"

        text = (
            f"pairing error (image to nearest sample): joint states {stats(self.joint_gap)}; "
            f"IMU {stats(self.imu_gap)} (limit {1e3 * self.max_gap:g} ms on both sides)"
        )
        if self.left_out:
            text += "\nleft out: " + ", ".join(
                f"{n} image(s) {reason}" for reason, n in self.left_out.items()
            )
        return text


@dataclass(frozen=True, eq=False)
class BagImport:
    """What ``import_bag`` did: topics used, frames written, pairing errors, detection."""

    dataset_dir: Path
    bag: Path
    topics: dict[str, str]
    image_type: str
    orientation: str
    images: int
    frames: int
    pairing: PairingReport
    dropped_samples: dict[str, int]
    ignored_joints: tuple[str, ...]
    detection: DetectionReport | None = None
    #: samples written to joints.csv (0: no joint stream, a version-1 dataset)
    joint_samples: int = 0

    def summary(self) -> str:
        """A few lines for the terminal."""
        source = {
            "field": "the Imu orientation field (orientation: frames)",
            "ekf": "raw gyro / accel through the EKF (orientation: imu, imu.csv)",
        }[self.orientation]
        lines = [
            f"bag {self.bag}: " + ", ".join(f"{role} {t}" for role, t in self.topics.items()),
            f"{self.frames} frames from {self.images} images ({self.image_type}); "
            f"orientation from {source}",
            self.pairing.summary(),
        ]
        if self.joint_samples:
            lines.append(
                f"joints.csv: {self.joint_samples} joint states (dataset v2: calibrate "
                "estimates the camera's time offset)"
            )
        dropped = {k: v for k, v in self.dropped_samples.items() if v}
        if dropped:
            lines.append(
                "samples dropped: " + ", ".join(f"{n} {what}" for what, n in dropped.items())
            )
        if self.ignored_joints:
            lines.append("ignored JointState names: " + ", ".join(self.ignored_joints))
        if self.detection is not None:
            lines.append(self.detection.summary())
        return "\n".join(lines)


# ---------------------------------------------------------------------------- checks


def _check_out_dir(out: Path, overwrite: bool) -> bool:
    """True when ``out`` is new or empty (then a failed import may clean up after itself)."""
    if out.exists() and not out.is_dir():
        raise DatasetError(f"{out}: exists and is not a directory")
    fresh = not out.is_dir() or not any(out.iterdir())
    if not fresh and not overwrite:
        raise DatasetError(
            f"{out}: directory exists and is not empty; choose a new dataset directory or "
            f"overwrite (--force)"
        )
    return fresh


def _reference(path: str | os.PathLike[str], out: Path) -> str:
    """dataset.yaml reference: a bundled name, or the path relative to the dataset."""
    if isinstance(path, str) and path in BUNDLED_ROBOTS:
        return path
    return Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()


def _check_joint_names(
    robot: RobotModel, recording: _Recording, where: str, ignore_unknown: bool
) -> tuple[list[str], tuple[str, ...]]:
    """URDF joints the JointStates carry (URDF order), and the ignored unknown names."""
    recorded = list(recording.joint_stamps)
    known = set(robot.joint_names)
    unknown = tuple(n for n in recorded if n not in known)
    if unknown and not ignore_unknown:
        hints = "; ".join(
            f"'{n}' (close: {', '.join(close_names(n, robot.joint_names, 3))})" for n in unknown[:5]
        )
        raise BagJointError(
            f"{where}: {len(unknown)} JointState name(s) are not moving joints of the URDF "
            f"{robot.config.urdf}: {hints}{' ...' if len(unknown) > 5 else ''}; rename them, use "
            f"the robot's URDF, or leave them out with --ignore-unknown-joints"
        )
    fixed = robot.config.fixed_joints
    missing = [n for n in robot.joint_names if n not in recording.joint_stamps and n not in fixed]
    if missing:
        raise BagJointError(
            f"{where}: the JointStates lack the URDF joint(s) {', '.join(missing)} (they carry "
            f"{', '.join(recorded) or 'no joints'}); record them, or fix them with fixed_joints "
            f"in the robot config"
        )
    return [n for n in robot.joint_names if n in recording.joint_stamps], unknown


def _camera_model(recording: _Recording, where: str) -> CameraModel:
    """The intrinsics of the CameraInfo messages (all must be the same)."""
    return _camera_model_of(recording.camera_infos, where)


def _camera_model_of(infos: list[Any], where: str) -> CameraModel:
    """The intrinsics of CameraInfo messages ``infos`` (all must be the same)."""
    if not infos:
        raise BagMessageError(f"{where}: no CameraInfo message")
    first = infos[0]
    for index, message in enumerate(infos):
        if not _same_camera(first, message):
            raise BagMessageError(
                f"{where}: message {index} has other intrinsics than message 0; the "
                f"calibration needs one camera model for the whole bag"
            )
    return camera_from_info(first, f"{where} message 0")


# --------------------------------------------------------------------------- session


@dataclass(frozen=True, eq=False)
class _Session:
    """The checked non-image data: time origin [ns], joint series, IMU log and stream."""

    robot: RobotModel
    camera: CameraModel
    joint_names: list[str]
    ignored: tuple[str, ...]
    series: list[_JointSeries]
    imu: _ImuLog
    mode: str  # 'field' or 'ekf'
    imu_usable: np.ndarray  # (M,) IMU rows that pair
    imu_stream: _Stream
    origin: int
    dropped: dict[str, int]

    @property
    def streams(self) -> list[_Stream]:
        return [s.stream for s in self.series] + [self.imu_stream]

    def seconds(self, stamps_ns: np.ndarray | int) -> np.ndarray:
        """[s] after the origin of ROS-time stamps [ns]."""
        return (np.asarray(stamps_ns, dtype=np.int64) - self.origin) / _NS


def _session(
    recording: _Recording,
    selected: dict[str, str | None],
    robot: RobotModel,
    camera: CameraModel | None,
    orientation: str,
    ignore_unknown: bool,
    source: str,
) -> _Session:
    joint_topic, imu_topic = str(selected["joints"]), str(selected["imu"])
    if camera is None:
        camera = _camera_model(recording, f"{source}: {selected['camera_info']}")
    if recording.joint_messages == 0:
        raise BagMessageError(f"{source}: {joint_topic} has no JointState message")
    names, ignored = _check_joint_names(
        robot, recording, f"{source}: {joint_topic}", ignore_unknown
    )
    imu = _imu_log(recording)
    if imu.stamps_ns.size == 0:
        raise BagMessageError(f"{source}: {imu_topic} has no Imu message")
    mode = _orientation_source(orientation, imu, f"{source}: {imu_topic}")
    usable = imu.orientation_valid if mode == "field" else imu.raw_valid
    first = [min(recording.joint_stamps[n]) for n in names] + [int(imu.stamps_ns[0])]
    origin = (min(first) // _NS) * _NS  # a whole second: stamps stay readable
    series, repeated, non_finite = _joint_series(recording, names, origin, joint_topic)
    label = "IMU orientation" if mode == "field" else "IMU gyro / accel sample"
    imu_stream = _Stream(f"{label} on {imu_topic}", (imu.stamps_ns[usable] - origin) / _NS)
    dropped = {
        "joint samples with a repeated stamp": repeated,
        "non-finite joint positions": sum(non_finite.values()),
        "Imu messages with a repeated stamp": imu.repeated,
        f"Imu messages without {'an orientation' if mode == 'field' else 'gyro / accel'}": int(
            (~usable).sum()
        ),
    }
    return _Session(
        robot, camera, names, ignored, series, imu, mode, usable, imu_stream, origin, dropped
    )


# ---------------------------------------------------------------------------- images


@dataclass
class _Images:
    """Images written (frame id = message index, stamp [ns], path), and those left out."""

    kept: list[tuple[int, int, str]] = field(default_factory=list)
    count: int = 0
    left_out: Counter[str] = field(default_factory=Counter)


def _unpaired(session: _Session, when: np.ndarray, max_gap: float) -> tuple[_Stream, str] | None:
    """The first stream without samples around ``when`` (1,) [s], with the reason."""
    for stream in session.streams:
        pairing = pair_stamps(stream.stamps, when, max_gap)
        if pairing.paired[0]:
            continue

        def side(gap: float, word: str) -> str:
            if not math.isfinite(gap):
                return f"{word} none"
            return f"{word} {1e3 * gap:.1f} ms" if gap < 1.0 else f"{word} {gap:.3f} s"

        first = session.origin + int(round(stream.stamps[0] * _NS))
        last = session.origin + int(round(stream.stamps[-1] * _NS))
        return stream, (
            f"no {stream.label} within {max_gap:g} s on both sides "
            f"({side(float(pairing.before[0]), 'previous')}, "
            f"{side(float(pairing.after[0]), 'next')}); those samples cover "
            f"{format_stamp(first)} .. {format_stamp(last)}"
        )
    return None


def _image_file(message: Any, compressed: bool, where: str) -> tuple[np.ndarray, bytes, str]:
    """(grey image, file bytes, suffix): compressed images as they are, raw ones as grey PNG."""
    if compressed:
        return decode_compressed(message, where)
    grey = image_to_grey(message, where)
    ok, buffer = cv2.imencode(".png", grey)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise BagMessageError(f"{where}: cannot encode the image as PNG")
    return grey, buffer.tobytes(), ".png"


def _write_images(
    reader: Reader,
    session: _Session,
    topic: str,
    compressed: bool,
    out: Path,
    written: list[Path],
    *,
    max_gap: float,
    skip_unpaired: bool,
    bar: Progress,
    source: str,
    camera: CameraModel | None = None,
    camera_name: str | None = None,
    slot: tuple[int, int] = (0, 1),
) -> _Images:
    """Pair each image as it is read (fail early), write the paired ones.

    Several cameras: ``camera`` and ``camera_name`` are this topic's; image i of
    camera k of n (``slot`` (k, n)) is frame ``i * n + k``, written under
    ``images/<camera_name>/``.
    """
    images = _Images()
    seen: dict[int, int] = {}
    camera = camera or session.camera
    k, n_cameras = slot
    for index, (_, message) in enumerate(_messages(reader, [topic], source)):
        images.count = index + 1
        where = f"{source}: {topic} message {index}"
        stamp = stamp_ns(message.header)
        if stamp == 0:
            raise BagMessageError(
                f"{where}: header stamp is zero; the camera driver must stamp its images"
            )
        if stamp in seen:
            raise BagMessageError(
                f"{where}: same header stamp {format_stamp(stamp)} as message {seen[stamp]}; "
                f"each image needs its own capture stamp"
            )
        seen[stamp] = index
        failure = _unpaired(session, session.seconds(np.array([stamp])), max_gap)
        if failure is not None:
            stream, reason = failure
            if not skip_unpaired:
                raise BagPairingError(
                    f"{where} at stamp {format_stamp(stamp)}: {reason} (header stamps: are "
                    f"they from another clock?); raise --max-pairing-gap or leave such images "
                    f"out with --skip-unpaired"
                )
            images.left_out["without " + stream.label.split(" on ")[0]] += 1
            bar.update(index + 1)
            continue
        grey, data, suffix = _image_file(message, compressed, where)
        if grey.shape != (camera.height, camera.width):
            raise BagMessageError(
                f"{where}: image is {grey.shape[1]} x {grey.shape[0]} px but the camera model "
                f"is {camera.width} x {camera.height} px"
            )
        frame_id = index * n_cameras + k
        pattern = (
            IMAGE_PATTERN.format(frame_id)
            if camera_name is None
            else CAMERA_IMAGE_PATTERN.format(camera=camera_name, frame=frame_id)
        )
        relative = pattern.removesuffix(".png") + suffix
        atomic_write_bytes(out / relative, data)
        written.append(out / relative)
        images.kept.append((frame_id, stamp, relative))
        bar.update(index + 1)
    if images.count == 0:
        raise BagMessageError(f"{source}: {topic} has no image message")
    if not images.kept:
        raise BagPairingError(
            f"{source}: none of the {images.count} images on {topic} is paired: "
            + ", ".join(f"{n} {reason}" for reason, n in images.left_out.items())
        )
    return images


# ----------------------------------------------------------------------------- frames


def _frames(
    session: _Session,
    images: _Images,
    max_gap: float,
    cameras_of: dict[int, str] | None = None,
) -> tuple[FrameTable, ImuSamples | None, PairingReport]:
    """frames.csv (interpolated joints, SLERPed orientation, gap columns), imu.csv, report.

    ``cameras_of``: frame id -> camera name (several cameras: the ``camera`` column)."""
    kept = sorted(images.kept, key=lambda item: item[1])
    frame_ids = np.array([k[0] for k in kept], dtype=np.int64)
    stamps = session.seconds(np.array([k[1] for k in kept], dtype=np.int64))
    joints: dict[str, np.ndarray] = {}
    joint_gap = np.zeros(len(kept))
    for group in session.series:
        pairing = pair_stamps(group.stream.stamps, stamps, max_gap)
        values = interpolate(pairing, group.values)
        joints.update({name: values[:, j] for j, name in enumerate(group.names)})
        joint_gap = np.maximum(joint_gap, pairing.nearest)
    imu_pairing = pair_stamps(session.imu_stream.stamps, stamps, max_gap)
    rows = session.imu.rows
    quaternions, samples = None, None
    if session.mode == "field":
        q = rows[session.imu_usable, :4]
        quaternions = slerp(imu_pairing, q / np.linalg.norm(q, axis=1, keepdims=True))
    else:
        raw = np.where(session.imu_usable[:, None], rows, np.nan)  # the EKF skips NaN rows
        samples = ImuSamples(session.seconds(session.imu.stamps_ns), raw[:, 5:8], raw[:, 9:12])
    frames = FrameTable(
        frame_ids=frame_ids,
        stamps=stamps,
        joints={name: joints[name] for name in session.joint_names},
        imu_quaternions=quaternions,
        extra_columns={"extra_joint_gap": joint_gap, "extra_imu_gap": imu_pairing.nearest},
        cameras=None if cameras_of is None else np.array([cameras_of[k[0]] for k in kept], object),
    )
    report = PairingReport(joint_gap, imu_pairing.nearest, max_gap, dict(images.left_out))
    return frames, samples, report


def joint_stream_of(session: _Session) -> JointStream:
    """joints.csv: the JointState samples at their own stamps [s after the origin].

    Joints published together (one stamp series, the usual /joint_states) are
    written as recorded. Joints on several series are written on the union of
    their stamps within the span they all cover, each series interpolated
    linearly there (what pairing does for an image).
    """
    series = session.series
    if len(series) == 1:
        group = series[0]
        stamps, columns = group.stream.stamps, dict(zip(group.names, group.values.T, strict=True))
    else:
        start = max(g.stream.stamps[0] for g in series)
        end = min(g.stream.stamps[-1] for g in series)
        stamps = np.unique(np.concatenate([g.stream.stamps for g in series]))
        stamps = stamps[(stamps >= start) & (stamps <= end)]
        columns = {
            name: np.interp(stamps, g.stream.stamps, g.values[:, j])
            for g in series
            for j, name in enumerate(g.names)
        }
    if len(stamps) < 2:
        raise BagMessageError(
            "the JointState series do not overlap in time: no joint stream to write "
            "(pass --no-joint-stream)"
        )
    return JointStream(stamps, {name: columns[name] for name in session.joint_names})


# ---------------------------------------------------------------------------- import


def import_bag(
    bag: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    topics: BagTopics | None = None,
    robot: str | os.PathLike[str] | None = None,
    config: str | os.PathLike[str] | None = None,
    carpet: str | os.PathLike[str] | Carpet | None = None,
    camera: str | os.PathLike[str] | CameraModel | None = None,
    orientation: str = "auto",
    max_pairing_gap: float = DEFAULT_MAX_PAIRING_GAP,
    placement: Placement | None = None,
    skip_unpaired: bool = False,
    ignore_unknown_joints: bool = False,
    detect: bool = True,
    workers: int = 1,
    overwrite: bool = False,
    progress: bool = False,
    stream: TextIO | None = None,
    joint_stream: bool = True,
    cameras: Sequence[BagCamera] | None = None,
) -> BagImport:
    """Write the dataset of a ROS 2 bag into ``out_dir``, then detect the markers.

    Args:
        bag: rosbag2 directory (metadata.yaml + .db3 or .mcap), or one .db3 / .mcap file.
        out_dir: dataset directory to write (new or empty, unless ``overwrite``).
        topics: topic of each role (default: the one topic of each message type).
        robot: URDF path or bundled name; None: the bag's /robot_description
            (std_msgs/String), written as robot.urdf.
        config: robot config file (robot-config v1).
        carpet: carpet layout (file or Carpet; default the paper's carpet).
        camera: intrinsics (camera_info YAML / OpenCV file, or CameraModel)
            instead of a CameraInfo topic.
        orientation: 'field' (the Imu orientation), 'ekf' (raw gyro / accel,
            filtered at calibration), or 'auto' (field when every Imu message has
            one: orientation_covariance[0] != -1 and a non-zero quaternion).
        max_pairing_gap: [s] largest distance from an image to the samples on both sides.
        placement: feet centre on the carpet [m, m, rad] (default 0, 0, 0).
        skip_unpaired: leave unpaired images out (counted) instead of raising.
        ignore_unknown_joints: leave JointState names the URDF lacks out (reported).
        detect: run marker detection (writes detections.csv) after writing.
        workers: detection processes.
        overwrite: write into a non-empty ``out_dir``.
        progress: progress lines on ``stream`` (default stderr).
        joint_stream: also write the JointState samples as joints.csv (a dataset
            v2: calibration then estimates the camera's time offset); frames.csv
            keeps the joints paired at each image's stamp either way.
        cameras: several cameras (a dataset v2 with ``cameras:`` and a ``camera``
            column): each camera's name (the robot config's), image topic and
            CameraInfo topic or intrinsics; replaces ``topics.image``,
            ``topics.camera_info`` and ``camera``. Image i of camera k (of n) is
            frame ``i * n + k``, in ``images/<camera>/``.

    Raises:
        BagReadError, BagTopicError, BagMessageTypeError, BagMessageError,
        BagJointError, BagPairingError: what is wrong in the bag, named.
        DatasetError: a non-empty ``out_dir``. DetectionError: from detection.
    """
    bag, out = Path(bag), Path(out_dir)
    topics = topics or BagTopics()
    if orientation not in ORIENTATION_MODES:
        raise BagError(
            f"orientation: expected one of {', '.join(ORIENTATION_MODES)}, got {orientation!r}"
        )
    gap_ok = isinstance(max_pairing_gap, int | float) and 0 < max_pairing_gap < math.inf
    if not gap_ok:
        raise BagError(
            f"--max-pairing-gap: expected a positive number [s], got {max_pairing_gap!r}"
        )
    if camera is not None and topics.camera_info is not None:
        raise BagError("give either a camera file or a CameraInfo topic, not both")
    cameras = list(cameras or [])
    if cameras:
        if topics.image is not None or topics.camera_info is not None or camera is not None:
            raise BagError(
                "--camera NAME:IMAGE_TOPIC:INFO_TOPIC (several cameras) replaces --image-topic, "
                "--camera-info-topic and a camera file: give one or the other"
            )
        names = [c.name for c in cameras]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise BagError(f"--camera: camera(s) {twice} given more than once")
    created = not out.exists()
    fresh = _check_out_dir(out, overwrite)
    if not isinstance(carpet, Carpet):
        carpet = default_carpet() if carpet is None else load_carpet(carpet)
    if camera is not None and not isinstance(camera, CameraModel):
        camera = CameraModel.from_file(camera)
    model = RobotModel.load(robot, config) if robot is not None else None
    source = str(bag)
    written: list[Path] = []
    try:
        with _open_bag(bag) as reader:
            present = {name: info.msgtype for name, info in reader.topics.items()}
            selected: dict[str, str | None] = {
                role: None
                if (role == "camera_info" and camera is not None)
                or (cameras and role in ("image", "camera_info"))
                else _select_topic(present, getattr(topics, role), role, source)
                for role in _ROLES
            }
            camera_topics = {  # several cameras: name -> (image topic, CameraInfo topic)
                c.name: (
                    _select_topic(present, c.image, "image", source),
                    None
                    if c.file is not None
                    else _select_topic(present, c.camera_info, "camera_info", source),
                )
                for c in cameras
            }
            if model is None and present.get(ROBOT_DESCRIPTION_TOPIC) != STRING_TYPE:
                raise BagTopicError(
                    f"{source}: no robot given and no {ROBOT_DESCRIPTION_TOPIC} ({STRING_TYPE}) "
                    f"topic to read the URDF from; pass --robot URDF|NAME; {_topic_list(present)}"
                )
            recording = _read_small_topics(
                reader, selected, model is None, source,
                [t for _, t in camera_topics.values() if t is not None],
            )  # fmt: skip
            out.mkdir(parents=True, exist_ok=True)
            if robot is None:  # the URDF of /robot_description, kept in the dataset
                robot_reference = "robot.urdf"
                atomic_write_text(out / robot_reference, recording.urdf_text or "")
                written.append(out / robot_reference)
            else:
                robot_reference = _reference(robot, out)
            if model is None:
                model = RobotModel.load(out / robot_reference, config)
            models: dict[str, CameraModel] = {}
            for c in cameras:
                if c.name not in model.camera_names:
                    raise BagError(
                        f"--camera {c.name}: not a camera of the robot config "
                        f"{model.config.source} ({', '.join(model.camera_names)})"
                    )
                info = camera_topics[c.name][1]
                models[c.name] = c.file or _camera_model_of(
                    recording.camera_infos_by_topic[str(info)], f"{source}: {info}"
                )
            session = _session(
                recording, selected, model, next(iter(models.values())) if models else camera,
                orientation, ignore_unknown_joints, source,
            )  # fmt: skip
            jobs = (
                [(str(selected["image"]), None)]
                if not cameras
                else [(camera_topics[c.name][0], c.name) for c in cameras]
            )
            images, cameras_of, types = _Images(), {}, []
            for k, (image_topic, name) in enumerate(jobs):
                image_type = str(present[image_topic])
                types.append(image_type)
                total = sum(c.msgcount for c in reader.connections if c.topic == image_topic)
                these = _write_images(
                    reader,
                    session,
                    image_topic,
                    image_type == COMPRESSED_IMAGE_TYPE,
                    out,
                    written,
                    max_gap=float(max_pairing_gap),
                    skip_unpaired=skip_unpaired,
                    bar=Progress(total, f"images {name}" if name else "images", stream, progress),
                    source=source,
                    camera=models.get(name) if name else None,
                    camera_name=name,
                    slot=(k, len(jobs)),
                )
                images.kept += these.kept
                images.count += these.count
                images.left_out.update(these.left_out)
                cameras_of.update({kept[0]: name for kept in these.kept})
            image_type = ", ".join(sorted(set(types)))
        frames, imu_samples, report = _frames(
            session, images, float(max_pairing_gap), cameras_of if cameras else None
        )
        role_topics = {role: t for role, t in selected.items() if t is not None}
        for name, (image_topic, info_topic) in camera_topics.items():
            role_topics[f"image:{name}"] = image_topic
            if info_topic is not None:
                role_topics[f"camera_info:{name}"] = info_topic
        metadata = {
            METADATA_KEY: {
                "bag": str(bag.resolve()),
                "topics": role_topics,
                "image_type": image_type,
                "stamps": "header stamps [s] after stamp_origin",
                "stamp_origin": {"sec": session.origin // _NS, "nanosec": 0},
                "orientation_source": session.mode,
                "imu_frame_id": recording.imu_frame,
                "max_pairing_gap": float(max_pairing_gap),
                "images_in_bag": images.count,
                "images_left_out": dict(images.left_out),
            }
        }
        dataset = Dataset(
            root=out,
            robot_urdf=robot_reference,
            robot_config=None if config is None else _reference(Path(config), out),
            camera=session.camera,
            carpet=carpet,
            placement=placement or Placement(),
            orientation="frames" if session.mode == "field" else "imu",
            frames=frames,
            detections=Detections.empty(with_corners=True),
            imu=imu_samples,
            images={k[0]: k[2] for k in images.kept},
            metadata=metadata,
            joint_stream=joint_stream_of(session) if joint_stream else None,
            cameras=models or None,
        )
        write_dataset(dataset, out)
    except BaseException:
        if fresh:  # no half dataset; an overwritten one keeps what it had
            for path in written:
                path.unlink(missing_ok=True)
            for directory in (out / "images", out) if created else (out / "images",):
                with contextlib.suppress(OSError):
                    directory.rmdir()  # only if empty
        raise
    result = BagImport(
        dataset_dir=out,
        bag=bag,
        topics=role_topics,
        image_type=image_type,
        orientation=session.mode,
        images=images.count,
        frames=len(frames),
        pairing=report,
        dropped_samples=session.dropped,
        ignored_joints=session.ignored,
        joint_samples=0 if dataset.joint_stream is None else len(dataset.joint_stream),
    )
    if detect:
        _, detection = detect_dataset(out, workers=workers, progress=progress, stream=stream)
        result = dataclasses.replace(result, detection=detection)
    return result
