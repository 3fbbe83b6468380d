"""import_bag on small synthetic bags: joints and orientation at the image stamps, the
orientation source, camera files, the robot from /robot_description, images left
out, output and bag paths."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from calibrate.exceptions import (
    BagMessageError,
    BagPairingError,
    BagReadError,
    BagTopicError,
    DatasetError,
)
from calibrate.session.reader import load_dataset
from calibrate.session.rosbag.importer import BagImportSettings, import_bag
from calibrate.targets.carpet.layout import default_carpet
from robot_description.urdf import bundled_path
from tests.calibrate.session.rosbag.bags import (
    EPOCH_NS,
    NS,
    T,
    imu_rotation,
    joint_signal,
    small_camera,
    small_recording,
    write_bag,
)

CARPET = default_carpet()


def test_joints_interpolated_and_orientation_slerped_exactly(tmp_path) -> None:
    rec = small_recording()
    bag = write_bag(tmp_path / "bag", rec, storage="mcap")
    result = import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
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
        write_bag(tmp_path / "bag", rec),
        tmp_path / "ds",
        CARPET,
        BagImportSettings(robot="kidsize"),
    )
    assert result.orientation == "ekf"
    dataset = load_dataset(tmp_path / "ds", require_detections=False)
    assert dataset.orientation == "imu"
    np.testing.assert_allclose(dataset.imu.accel, rec.imu_accel)
    np.testing.assert_allclose(dataset.imu.stamps, (rec.imu_stamps - EPOCH_NS) / NS, atol=1e-12)
    with pytest.raises(BagMessageError, match="none of the .* Imu messages has an orientation"):
        import_bag(
            tmp_path / "bag",
            tmp_path / "ds2",
            CARPET,
            BagImportSettings(robot="kidsize", orientation="field"),
        )


def test_filter_start_up_without_orientation(tmp_path) -> None:
    """A robot filter that publishes no orientation for its first 20 messages."""
    rec = small_recording(imu_without_orientation=20)
    bag = write_bag(tmp_path / "bag", rec)
    auto = import_bag(bag, tmp_path / "auto", CARPET, BagImportSettings(robot="kidsize"))
    assert auto.orientation == "ekf"
    field_ = import_bag(
        bag,
        tmp_path / "field",
        CARPET,
        BagImportSettings(robot="kidsize", orientation="field"),
    )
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
        import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    import_bag(
        bag,
        tmp_path / "ds",
        CARPET,
        BagImportSettings(robot="kidsize", camera=small_camera()),
    )
    assert load_dataset(tmp_path / "ds", require_detections=False).camera == small_camera()


def test_skip_unpaired_counts_what_it_leaves_out(tmp_path) -> None:
    rec = small_recording(n_images=8)
    # joints end 26 ms before image 4: within the gap before it, nothing after
    cut = rec.joint_stamps < EPOCH_NS + int(1.38 * NS)
    rec.joint_stamps, rec.joint_values = rec.joint_stamps[cut], rec.joint_values[cut]
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(
        BagPairingError, match=r"message 4 at stamp 1700000001\.400000000.*next none"
    ):
        import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    assert not (tmp_path / "ds").exists()  # the 4 images written before are removed again
    result = import_bag(
        bag, tmp_path / "ds2", CARPET, BagImportSettings(robot="kidsize", skip_unpaired=True)
    )
    assert (result.images, result.frames) == (8, 4)
    assert sum(result.pairing.left_out.values()) == 4
    assert "4 image(s) without joint state" in result.summary()
    dataset = load_dataset(tmp_path / "ds2", require_detections=False)
    assert dataset.frames.frame_ids.tolist() == [0, 1, 2, 3]


def test_robot_from_robot_description_topic(tmp_path) -> None:
    rec = small_recording()
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(BagTopicError, match="no robot given and no /robot_description"):
        import_bag(bag, tmp_path / "ds", CARPET)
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
        bag2,
        tmp_path / "ds2",
        CARPET,
        BagImportSettings(config=bundled_path("kidsize").with_suffix(".yaml")),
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
        import_bag(bag, tmp_path / "full", CARPET, BagImportSettings(robot="kidsize"))
    with pytest.raises(BagReadError, match="no such bag"):
        import_bag(tmp_path / "nope", tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    (tmp_path / "junk.mcap").write_bytes(b"not a bag")
    with pytest.raises(BagReadError, match="cannot open the bag"):
        import_bag(
            tmp_path / "junk.mcap", tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize")
        )
    db3 = next(bag.glob("*.db3"))  # a bare storage file is a bag too
    import_bag(db3, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    assert {p: p.read_bytes() for p in bag.iterdir()} == before  # the bag is never modified
