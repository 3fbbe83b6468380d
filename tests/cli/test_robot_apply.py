"""``ipmcal robot`` and ``ipmcal apply`` through main(argv)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calibrate.cli.program import main
from robot_description.model import RobotModel
from robot_description.offsets import write_offsets
from tests.conftest import THIRD_PARTY


def test_robot_bundled(capsys) -> None:
    assert main(["robot"]) == 0
    out = capsys.readouterr().out
    assert "camera_optical (optical)" in out and "neck_yaw" in out and "20 (Pinocchio nq 20)" in out


@pytest.mark.parametrize(
    ("name", "camera", "yaw", "pitch", "imu"),
    [
        ("op3", "cam_link", "head_pan", "head_tilt", "body_link"),
        (
            "wolfgang",
            "camera_optical_frame_uncalibrated",
            "HeadPan",
            "HeadTilt",
            "imu_frame_uncalibrated",
        ),
    ],
)
def test_robot_third_party_with_config(capsys, name, camera, yaw, pitch, imu) -> None:
    urdf, config = THIRD_PARTY[name]
    if not urdf.is_file():
        pytest.skip(f"third-party URDF not found at {urdf} (../shared/urdf)")
    assert main(["robot", str(urdf), "--config", str(config), "--json"]) == 0
    resolved = json.loads(capsys.readouterr().out)
    assert resolved["camera_frame"] == camera
    assert (resolved["neck_yaw_joint"], resolved["neck_pitch_joint"]) == (yaw, pitch)
    assert resolved["imu_frame"] == imu
    assert resolved["urdf"] == str(urdf.resolve())


def test_robot_detection_on_wolfgang_without_config(capsys) -> None:
    urdf, _ = THIRD_PARTY["wolfgang"]
    if not urdf.is_file():
        pytest.skip(f"third-party URDF not found at {urdf} (../shared/urdf)")
    assert main(["robot", str(urdf)]) == 0
    out = capsys.readouterr().out
    assert "HeadPan" in out and "guessed: imu_frame: 'imu_frame_uncalibrated'" in out


def test_robot_detection_says_what_it_cannot_detect(capsys) -> None:
    urdf, _ = THIRD_PARTY["op3"]
    if not urdf.is_file():
        pytest.skip(f"third-party URDF not found at {urdf} (../shared/urdf)")
    assert main(["robot", str(urdf)]) == 2
    err = capsys.readouterr().err
    assert "cannot auto-detect camera_frame" in err and "cam_gazebo_link" in err
    # ankle links only, and no collision shapes to put the sole on
    assert "sole_offset (sole_frames would be the ankle links 'l_ank_roll_link'" in err
    assert "Traceback" not in err


def test_apply_writes_calibrated_urdf(tmp_path, capsys) -> None:
    offsets = tmp_path / "offsets.yaml"
    write_offsets(offsets, {"torso_roll": 0.1, "neck_yaw": 0.02})
    out = tmp_path / "calibrated.urdf"
    assert main(["apply", str(offsets), "--robot", "kidsize", "--out", str(out)]) == 0
    model = RobotModel.load("kidsize", offsets=["torso_roll", "neck_yaw"])
    calibrated = RobotModel.load(out, "robot_description/bundled/kidsize.yaml", offsets=[])
    joints = {n: np.full(2, 0.3) for n in model.joint_names}
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
    a = model.camera_poses(joints, quats, offsets=[0.1, 0.02])
    b = calibrated.camera_poses(joints, quats)
    np.testing.assert_allclose(b.t_world_camera, a.t_world_camera, atol=1e-9)
    np.testing.assert_allclose(b.R_world_camera, a.R_world_camera, atol=1e-9)
