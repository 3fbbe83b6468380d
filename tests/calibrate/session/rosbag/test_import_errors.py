"""What is wrong in a bag, named: topics missing or of another type, samples on another
clock, unknown joints, images that do not fit the camera or repeat a stamp; one line
at the command line."""

from __future__ import annotations

import numpy as np
import pytest

from calibrate.cli.program import main
from calibrate.exceptions import (
    BagError,
    BagJointError,
    BagMessageError,
    BagMessageTypeError,
    BagPairingError,
    BagTopicError,
)
from calibrate.session.rosbag.importer import BagImportSettings, import_bag
from calibrate.session.rosbag.topics import BagCamera, BagTopics
from calibrate.targets.carpet.layout import default_carpet
from tests.calibrate.session.rosbag.bags import imu_msg, small_recording, write_bag

CARPET = default_carpet()


def test_missing_topic_lists_the_topics_in_the_bag(tmp_path) -> None:
    bag = write_bag(tmp_path / "bag", small_recording())
    with pytest.raises(
        BagTopicError, match="no topic '/imu' .*--imu-topic.*/imu/data .sensor_msgs/msg/Imu."
    ) as error:
        import_bag(
            bag,
            tmp_path / "ds",
            CARPET,
            BagImportSettings(robot="kidsize", topics=BagTopics(imu="/imu")),
        )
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
        import_bag(bag2, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))


def test_wrong_message_type_is_named(tmp_path) -> None:
    bag = write_bag(tmp_path / "bag", small_recording())
    with pytest.raises(
        BagMessageTypeError,
        match="topic '/imu/data' .--joint-topic. has message type sensor_msgs/msg/Imu; "
        "expected sensor_msgs/msg/JointState",
    ):
        import_bag(
            bag,
            tmp_path / "ds",
            CARPET,
            BagImportSettings(robot="kidsize", topics=BagTopics(joints="imu/data")),
        )


def test_joint_states_from_another_clock(tmp_path) -> None:
    # joint states 100 s late (sim time against wall time): no image has joints in time
    bag = write_bag(tmp_path / "bag", small_recording(joint_offset_s=100.0))
    with pytest.raises(
        BagPairingError,
        match=r"message 0 at stamp 1700000001\.000000000: no joint state of 'l_hip_yaw'.*"
        r"previous none, next 99.504 s.*cover 1700000100\.504000000 \.\.",
    ):
        import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    assert not (tmp_path / "ds").exists()  # nothing half-written: the new directory is gone


def test_joint_names_must_match_the_urdf(tmp_path) -> None:
    rec = small_recording()
    rec.joint_names = ["head_yaw" if n == "neck_yaw" else n for n in rec.joint_names]
    bag = write_bag(tmp_path / "bag", rec)
    with pytest.raises(BagJointError, match="'head_yaw' .close: .*neck_yaw"):
        import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    with pytest.raises(BagJointError, match="lack the URDF joint.s. neck_yaw "):
        import_bag(
            bag,
            tmp_path / "ds",
            CARPET,
            BagImportSettings(robot="kidsize", ignore_unknown_joints=True),
        )


def test_image_and_camera_info_must_agree(tmp_path) -> None:
    rng = np.random.default_rng(2)
    rec = small_recording(images=[rng.integers(0, 255, (40, 64), np.uint8) for _ in range(6)])
    with pytest.raises(
        BagMessageError, match="image is 64 x 40 px but the camera model is 64 x 48"
    ):
        import_bag(
            write_bag(tmp_path / "bag", rec),
            tmp_path / "ds",
            CARPET,
            BagImportSettings(robot="kidsize"),
        )


def test_unstamped_and_duplicate_images(tmp_path) -> None:
    stamps = small_recording().image_stamps.copy()
    stamps[2] = stamps[1]
    bag = write_bag(tmp_path / "bag", small_recording(image_stamps=stamps))
    with pytest.raises(BagMessageError, match="message 2: same header stamp .* as message 1"):
        import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))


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


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (BagImportSettings(orientation="gyro"), r"^orientation: expected one of auto, field, ekf"),
        (BagImportSettings(max_pairing_gap=0.0), r"^--max-pairing-gap: expected a positive number"),
        (
            BagImportSettings(camera="cam.yaml", topics=BagTopics(camera_info="/info")),
            r"^give either a camera file or a CameraInfo topic, not both",
        ),
        (
            BagImportSettings(
                topics=BagTopics(image="/image"), cameras=(BagCamera("top", "/top/image"),)
            ),
            r"^--camera NAME:IMAGE_TOPIC:INFO_TOPIC \(several cameras\) replaces --image-topic",
        ),
        (
            BagImportSettings(cameras=(BagCamera("top", "/a"), BagCamera("top", "/b"))),
            r"^--camera: camera\(s\) \['top'\] given more than once",
        ),
    ],
)
def test_contradicting_settings_are_refused_before_the_bag_is_read(
    tmp_path, settings: BagImportSettings, message: str
) -> None:
    with pytest.raises(BagError, match=message):
        import_bag(tmp_path / "no-bag", tmp_path / "ds", CARPET, settings)
    assert not (tmp_path / "ds").exists()
