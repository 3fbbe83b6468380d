"""ipmcal from-bag: ROS 2 bags (sqlite3 and MCAP) written with rosbags' Writer.

End to end: a rendered simulated session is recorded into a bag as a robot
would (images, CameraInfo, JointState at 100 Hz between the images, Imu at
200 Hz), imported, detected and calibrated; the offsets must match the direct
simulator path. The rest uses small synthetic bags with known signals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from calibrate.cli.main import main
from calibrate.exceptions import (
    BagJointError,
    BagMessageError,
    BagMessageTypeError,
    BagPairingError,
    BagReadError,
    BagTopicError,
    DatasetError,
)
from calibrate.pipeline import calibrate_dataset
from calibrate.session.reader import load_dataset
from calibrate.session.rosbag import (
    BagTopics,
    camera_from_info,
    decode_compressed,
    image_to_grey,
    import_bag,
    interpolate,
    pair_stamps,
    slerp,
)
from calibrate.simulation.simulate import SimulationSettings, default_camera, paper_truth, simulate
from estimation.ekf import estimate_orientation
from ipm.camera import CameraModel
from robot_description.model import RobotModel
from robot_description.offsets import read_offsets
from robot_description.urdf import bundled_path

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
NS = 1_000_000_000
EPOCH_NS = 1_700_000_000 * NS  # wall-clock ROS time, as on a robot
STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
MATCH_DEG = 0.05


# ------------------------------------------------------------------------ messages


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


# --------------------------------------------------------------------- simulation


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def session():
    """A rendered session with raw IMU, and the direct path's offsets [rad]."""
    robot = kidsize()
    settings = SimulationSettings(n_frames=90, render=True, orientation="imu", seed=3)
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    direct = calibrate_dataset(sim.dataset).result.offsets
    return sim, direct


def session_recording(compressed: bool, field_orientation: bool) -> Recording:
    """The simulated session as published: joints at 100 Hz, 3 ms off the image stamps."""
    sim, _ = session()
    frames, imu = sim.dataset.frames, sim.dataset.imu
    names = list(frames.joints)
    joint_times = np.arange(frames.stamps[0] - 0.5, frames.stamps[-1] + 0.5, 0.01) + 0.003
    # a smooth motion through the recorded values (a real neck does not turn in a kink)
    values = CubicSpline(frames.stamps, np.column_stack([frames.joints[n] for n in names]))(
        joint_times
    )
    imu_times, quaternions = imu.stamps, None
    if field_orientation:
        # the robot's own filter: our EKF's track, published at the IMU rate
        track = estimate_orientation(imu)
        imu_times, quaternions = track.stamps, track.quaternions
    return Recording(
        camera=sim.dataset.camera,
        image_stamps=EPOCH_NS + np.round(frames.stamps * NS).astype(np.int64),
        images=sim.images,
        joint_names=names,
        joint_stamps=EPOCH_NS + np.round(joint_times * NS).astype(np.int64),
        joint_values=values,
        imu_stamps=EPOCH_NS + np.round(imu_times * NS).astype(np.int64),
        imu_gyro=imu.gyro,
        imu_accel=imu.accel,
        imu_quaternions=quaternions,
        compressed=compressed,
    )


def assert_offsets_match(found: dict[str, float], direct: dict[str, float]) -> None:
    assert set(found) == set(direct)
    error = {k: math.degrees(found[k] - direct[k]) for k in direct}
    assert all(abs(e) < MATCH_DEG for e in error.values()), error


def test_sqlite3_raw_images_ekf_matches_direct_path(tmp_path) -> None:
    sim, direct = session()
    bag = write_bag(tmp_path / "bag", session_recording(compressed=False, field_orientation=False))
    result = import_bag(bag, tmp_path / "ds", robot="kidsize")
    assert result.orientation == "ekf"  # orientation_covariance[0] = -1 in every message
    assert (result.images, result.frames) == (90, 90)
    # joints 100 Hz, 3 ms after the 10 Hz images: the nearest joint state is 3 ms away
    np.testing.assert_allclose(result.pairing.joint_gap, 0.003, atol=1e-6)
    np.testing.assert_allclose(result.pairing.imu_gap, 0.0, atol=1e-6)
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.orientation == "imu" and dataset.imu is not None
    np.testing.assert_allclose(dataset.frames.stamps, sim.dataset.frames.stamps, atol=1e-9)
    for name, column in sim.dataset.frames.joints.items():
        np.testing.assert_allclose(dataset.frames.joints[name], column, atol=1e-3)
    # lossless images: the detector finds exactly what the simulator's detector found
    assert len(dataset.detections) == len(sim.dataset.detections)
    np.testing.assert_allclose(dataset.detections.pixels, sim.dataset.detections.pixels, atol=1e-9)
    found = calibrate_dataset(dataset).result.offsets
    assert_offsets_match(found, direct)


def test_mcap_compressed_field_orientation_through_cli(tmp_path, capsys) -> None:
    _, direct = session()
    rec = session_recording(compressed=True, field_orientation=True)
    bag = write_bag(tmp_path / "bag", rec, storage="mcap")
    assert main(["from-bag", str(bag), "--out", str(tmp_path / "ds"), "--robot", "kidsize"]) == 0
    out = capsys.readouterr().out
    assert "90 frames from 90 images" in out and "orientation field" in out
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.orientation == "frames" and dataset.imu is None
    assert dataset.images[0] == "images/frame_0000.png"  # the PNG bytes as recorded
    assert (tmp_path / "ds" / dataset.images[0]).read_bytes() == rec_png(rec, 0)
    assert main(["calibrate", str(tmp_path / "ds"), "--out", str(tmp_path / "cal")]) == 0
    assert_offsets_match(read_offsets(tmp_path / "cal" / "calibration.yaml"), direct)


def rec_png(rec: Recording, index: int) -> bytes:
    return compressed_msg(rec.images[index], 0).data.tobytes()


# ------------------------------------------------------------------ synthetic bags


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


def test_joints_interpolated_and_orientation_slerped_exactly(tmp_path) -> None:
    rec = small_recording()
    bag = write_bag(tmp_path / "bag", rec, storage="mcap")
    result = import_bag(bag, tmp_path / "ds", robot="kidsize", detect=False)
    assert result.orientation == "field"
    dataset = load_dataset(tmp_path / "ds", require_detections=False)
    origin = yaml.safe_load((tmp_path / "ds" / "dataset.yaml").read_text())["ros2_bag"][
        "stamp_origin"
    ]
    assert origin == {"sec": EPOCH_NS // NS, "nanosec": 0}
    t = dataset.frames.stamps
    np.testing.assert_allclose(t, 1.0 + 0.1 * np.arange(6), atol=1e-9)
    expected = joint_signal(t, rec.joint_names)
    for j, name in enumerate(rec.joint_names):
        np.testing.assert_allclose(dataset.frames.joints[name], expected[:, j], atol=1e-9)
    truth = imu_rotation(t)
    angle = (Rotation.from_quat(dataset.frames.imu_quaternions).inv() * truth).magnitude()
    assert angle.max() < 1e-9
    # images between samples: 4 ms after a joint state, 1 ms after an IMU sample
    np.testing.assert_allclose(dataset.frames.extra_columns["extra_joint_gap"], 0.004, atol=1e-7)
    np.testing.assert_allclose(dataset.frames.extra_columns["extra_imu_gap"], 0.001, atol=1e-7)


def test_orientation_auto_uses_ekf_without_orientation_field(tmp_path) -> None:
    rec = small_recording(orientation=False)
    result = import_bag(
        write_bag(tmp_path / "bag", rec), tmp_path / "ds", robot="kidsize", detect=False
    )
    assert result.orientation == "ekf"
    dataset = load_dataset(tmp_path / "ds", require_detections=False)
    assert dataset.orientation == "imu"
    np.testing.assert_allclose(dataset.imu.accel, rec.imu_accel)
    np.testing.assert_allclose(dataset.imu.stamps, (rec.imu_stamps - EPOCH_NS) / NS, atol=1e-12)
    with pytest.raises(BagMessageError, match="none of the .* Imu messages has an orientation"):
        import_bag(
            tmp_path / "bag", tmp_path / "ds2", robot="kidsize", orientation="field", detect=False
        )


def test_filter_start_up_without_orientation(tmp_path) -> None:
    """A robot filter that publishes no orientation for its first 20 messages."""
    rec = small_recording(imu_without_orientation=20)
    bag = write_bag(tmp_path / "bag", rec)
    auto = import_bag(bag, tmp_path / "auto", robot="kidsize", detect=False)
    assert auto.orientation == "ekf"
    field_ = import_bag(bag, tmp_path / "field", robot="kidsize", orientation="field", detect=False)
    assert field_.orientation == "field"
    assert field_.dropped_samples["Imu messages without an orientation"] == 20
    assert "20 Imu messages without an orientation" in field_.summary()
    dataset = load_dataset(tmp_path / "field", require_detections=False)
    truth = imu_rotation(dataset.frames.stamps)
    angle = (Rotation.from_quat(dataset.frames.imu_quaternions).inv() * truth).magnitude()
    assert angle.max() < 1e-9


def test_camera_file_instead_of_camera_info(tmp_path) -> None:
    rec = small_recording()
    rec.topics["info"] = None
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(BagTopicError, match="no sensor_msgs/msg/CameraInfo topic"):
        import_bag(bag, tmp_path / "ds", robot="kidsize", detect=False)
    import_bag(bag, tmp_path / "ds", robot="kidsize", camera=small_camera(), detect=False)
    assert load_dataset(tmp_path / "ds", require_detections=False).camera == small_camera()


def test_every_image_encoding_gives_the_same_grey(tmp_path) -> None:
    rng = np.random.default_rng(1)
    bgr = cv2.GaussianBlur(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (5, 5), 2)
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    assert np.array_equal(image_to_grey(image_msg(bgr, 1, "bgr8"), "x"), grey)
    assert np.array_equal(image_to_grey(image_msg(bgr[..., ::-1], 1, "rgb8"), "x"), grey)
    padded = image_msg(grey, 1, "mono8", step=40)  # rows padded to 40 bytes
    assert np.array_equal(image_to_grey(padded, "x"), grey)
    # UYVY: U Y0 V Y1 per pixel pair; the grey image is the Y bytes
    uyvy = np.zeros((24, 32, 2), np.uint8)
    uyvy[..., 1] = grey
    uyvy[..., 0] = 128
    assert np.array_equal(image_to_grey(image_msg(uyvy, 1, "yuv422"), "x"), grey)
    # RGGB Bayer mosaic of a flat colour: the grey of that colour
    flat = np.zeros((24, 32, 3), np.uint8)
    flat[...] = (40, 120, 200)  # BGR
    mosaic = np.zeros((24, 32), np.uint8)
    mosaic[0::2, 0::2], mosaic[1::2, 1::2] = 200, 40  # R, B
    mosaic[0::2, 1::2] = mosaic[1::2, 0::2] = 120  # G
    out = image_to_grey(image_msg(mosaic, 1, "bayer_rggb8"), "x")
    expected = cv2.cvtColor(flat, cv2.COLOR_BGR2GRAY)
    assert np.abs(out[4:-4, 4:-4].astype(int) - expected[4:-4, 4:-4]).max() <= 1
    decoded, raw, suffix = decode_compressed(compressed_msg(bgr, 1, ".jpg"), "x")
    assert suffix == ".jpg" and raw.startswith(b"\xff\xd8")
    assert np.abs(decoded.astype(int) - grey).mean() < 3  # JPEG loss
    with pytest.raises(
        BagMessageError, match="encoding '16UC1' is not supported; supported: mono8"
    ):
        image_to_grey(image_msg(grey, 1, "16UC1"), "cam")
    with pytest.raises(BagMessageError, match="step"):
        image_to_grey(image_msg(grey, 1, "bgr8"), "cam")  # 1 byte per pixel for bgr8


def test_camera_from_camera_info() -> None:
    camera = default_camera()
    assert camera_from_info(info_msg(camera, 1), "info") == camera
    with pytest.raises(BagMessageError, match="not calibrated"):
        camera_from_info(info_msg(camera, 1, k=np.zeros(9)), "/camera/camera_info")


# -------------------------------------------------------------------------- pairing


def test_pairing_interpolation_and_gaps() -> None:
    samples = np.array([0.0, 0.01, 0.02, 0.2, 0.21])
    # a sample within the gap on one side only is not enough (0.03, 0.23)
    queries = np.array([0.005, 0.01, 0.1, 0.205, 0.3, -0.1, 0.03, 0.23])
    p = pair_stamps(samples, queries, max_gap=0.05)
    assert p.paired.tolist() == [True, True, False, True, False, False, False, False]
    np.testing.assert_allclose(p.nearest[:4], [0.005, 0.0, 0.08, 0.005])
    np.testing.assert_allclose(p.before[6:], [0.01, 0.02])
    assert math.isinf(p.after[4]) and math.isinf(p.before[5]) and math.isinf(p.after[7])
    values = np.column_stack([3.0 * samples + 1.0, -samples])
    ok = p.paired
    np.testing.assert_allclose(
        interpolate(p, values)[ok], np.column_stack([3 * queries + 1, -queries])[ok]
    )


def test_slerp_matches_scipy() -> None:
    rng = np.random.default_rng(4)
    stamps = np.sort(rng.uniform(0, 1, 20))
    stamps = np.unique(stamps)
    rotations = Rotation.random(len(stamps), random_state=5)
    quaternions = rotations.as_quat()
    quaternions[::3] *= -1  # either sign of a quaternion is the same orientation
    queries = rng.uniform(stamps[0], stamps[-1], 50)
    p = pair_stamps(stamps, queries, max_gap=1.0)
    ours = Rotation.from_quat(slerp(p, quaternions))
    reference = Slerp(stamps, rotations)(queries)
    assert (ours.inv() * reference).magnitude().max() < 1e-9


# --------------------------------------------------------------------------- errors


def test_missing_topic_lists_the_topics_in_the_bag(tmp_path) -> None:
    bag = write_bag(tmp_path / "bag", small_recording())
    with pytest.raises(
        BagTopicError, match="no topic '/imu' .*--imu-topic.*/imu/data .sensor_msgs/msg/Imu."
    ) as error:
        import_bag(bag, tmp_path / "ds", robot="kidsize", topics=BagTopics(imu="/imu"))
    assert "/joint_states (sensor_msgs/msg/JointState)" in str(error.value)
    assert not (tmp_path / "ds").exists()
    rec = small_recording()
    rec.topics["imu"] = "/other"
    rec.extra = [
        (
            "/imu2",
            "sensor_msgs/msg/Imu",
            int(rec.imu_stamps[0]),
            imu_msg(1, (0, 0, 0, 1), (0, 0, 0), (0, 0, 9.8), 0.0),
        )
    ]
    bag2 = write_bag(tmp_path / "bag2", rec)
    with pytest.raises(
        BagTopicError, match="several sensor_msgs/msg/Imu topics .*/imu2, /other.*--imu-topic"
    ):
        import_bag(bag2, tmp_path / "ds", robot="kidsize")


def test_wrong_message_type_is_named(tmp_path) -> None:
    bag = write_bag(tmp_path / "bag", small_recording())
    with pytest.raises(
        BagMessageTypeError,
        match="topic '/imu/data' .--joint-topic. has message type sensor_msgs/msg/Imu; "
        "expected sensor_msgs/msg/JointState",
    ):
        import_bag(bag, tmp_path / "ds", robot="kidsize", topics=BagTopics(joints="imu/data"))


def test_joint_states_from_another_clock(tmp_path) -> None:
    # joint states 100 s late (sim time against wall time): no image has joints in time
    bag = write_bag(tmp_path / "bag", small_recording(joint_offset_s=100.0))
    with pytest.raises(
        BagPairingError,
        match=r"message 0 at stamp 1700000001\.000000000: no joint state of 'l_hip_yaw'.*"
        r"previous none, next 99.504 s.*cover 1700000100\.504000000 \.\.",
    ):
        import_bag(bag, tmp_path / "ds", robot="kidsize")
    assert not (tmp_path / "ds").exists()  # nothing half-written: the new directory is gone


def test_skip_unpaired_counts_what_it_leaves_out(tmp_path) -> None:
    rec = small_recording(n_images=8)
    # joints end 26 ms before image 4: within the gap before it, nothing after
    cut = rec.joint_stamps < EPOCH_NS + int(1.38 * NS)
    rec.joint_stamps, rec.joint_values = rec.joint_stamps[cut], rec.joint_values[cut]
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(
        BagPairingError, match=r"message 4 at stamp 1700000001\.400000000.*next none"
    ):
        import_bag(bag, tmp_path / "ds", robot="kidsize", detect=False)
    assert not (tmp_path / "ds").exists()  # the 4 images written before are removed again
    result = import_bag(bag, tmp_path / "ds2", robot="kidsize", detect=False, skip_unpaired=True)
    assert (result.images, result.frames) == (8, 4)
    assert sum(result.pairing.left_out.values()) == 4
    assert "4 image(s) without joint state" in result.summary()
    dataset = load_dataset(tmp_path / "ds2", require_detections=False)
    assert dataset.frames.frame_ids.tolist() == [0, 1, 2, 3]


def test_joint_names_must_match_the_urdf(tmp_path) -> None:
    rec = small_recording()
    rec.joint_names = ["head_yaw" if n == "neck_yaw" else n for n in rec.joint_names]
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(BagJointError, match="'head_yaw' .close: .*neck_yaw"):
        import_bag(bag, tmp_path / "ds", robot="kidsize")
    with pytest.raises(BagJointError, match="lack the URDF joint.s. neck_yaw "):
        import_bag(bag, tmp_path / "ds", robot="kidsize", ignore_unknown_joints=True)


def test_image_and_camera_info_must_agree(tmp_path) -> None:
    rng = np.random.default_rng(2)
    rec = small_recording(images=[rng.integers(0, 255, (40, 64), np.uint8) for _ in range(6)])
    with pytest.raises(
        BagMessageError, match="image is 64 x 40 px but the camera model is 64 x 48"
    ):
        import_bag(write_bag(tmp_path / "bag", rec), tmp_path / "ds", robot="kidsize")


def test_unstamped_and_duplicate_images(tmp_path) -> None:
    stamps = small_recording().image_stamps.copy()
    stamps[2] = stamps[1]
    bag = write_bag(tmp_path / "bag", small_recording(image_stamps=stamps))
    with pytest.raises(BagMessageError, match="message 2: same header stamp .* as message 1"):
        import_bag(bag, tmp_path / "ds", robot="kidsize")


def test_robot_from_robot_description_topic(tmp_path) -> None:
    rec = small_recording()
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(BagTopicError, match="no robot given and no /robot_description"):
        import_bag(bag, tmp_path / "ds")
    urdf = bundled_path("kidsize").read_text()
    rec.extra = [
        (
            "/robot_description",
            "std_msgs/msg/String",
            int(rec.image_stamps[0]) - NS,
            T["std_msgs/msg/String"](data=urdf),
        )
    ]
    bag2 = write_bag(tmp_path / "bag2", rec)
    import_bag(
        bag2, tmp_path / "ds2", config=bundled_path("kidsize").with_suffix(".yaml"), detect=False
    )
    assert (tmp_path / "ds2" / "robot.urdf").read_text() == urdf
    dataset = load_dataset(tmp_path / "ds2", require_detections=False)
    assert dataset.robot_urdf == "robot.urdf"


def test_output_and_bag_paths(tmp_path) -> None:
    bag = write_bag(tmp_path / "bag", small_recording())
    before = {p: p.read_bytes() for p in bag.iterdir()}
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match="not empty"):
        import_bag(bag, tmp_path / "full", robot="kidsize")
    with pytest.raises(BagReadError, match="no such bag"):
        import_bag(tmp_path / "nope", tmp_path / "ds", robot="kidsize")
    (tmp_path / "junk.mcap").write_bytes(b"not a bag")
    with pytest.raises(BagReadError, match="cannot open the bag"):
        import_bag(tmp_path / "junk.mcap", tmp_path / "ds", robot="kidsize")
    db3 = next(bag.glob("*.db3"))  # a bare storage file is a bag too
    import_bag(db3, tmp_path / "ds", robot="kidsize", detect=False)
    assert {p: p.read_bytes() for p in bag.iterdir()} == before  # the bag is never modified


def test_cli_error_is_one_line(tmp_path, capsys) -> None:
    bag = write_bag(tmp_path / "bag", small_recording())
    code = main(
        [
            "from-bag",
            str(bag),
            "--out",
            str(tmp_path / "ds"),
            "--robot",
            "kidsize",
            "--image-topic",
            "/cam",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("ipmcal from-bag: error: ") and "no topic '/cam'" in err
    assert main(["from-bag", str(bag), "--out", str(tmp_path / "ds"), "--placement", "1,2"]) == 2
    assert "--placement: expected X,Y,YAW" in capsys.readouterr().err
