"""Shared fixtures: the bundled robot and the third-party URDFs in ../shared/urdf."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_URDF = REPO.parent / "shared" / "urdf"
EXAMPLES = REPO / "examples" / "robots"

#: (robot, config) for every robot the geometry is checked on.
THIRD_PARTY = {
    "op3": (SHARED_URDF / "robotis_op3" / "robotis_op3.urdf", EXAMPLES / "robotis_op3.yaml"),
    "wolfgang": (SHARED_URDF / "wolfgang_op" / "wolfgang.urdf", EXAMPLES / "wolfgang.yaml"),
    # adult-size: a waist below the IMU and a camera without a neck; four head joints
    "g1": (SHARED_URDF / "unitree_g1" / "g1_29dof_rev_1_0.urdf", EXAMPLES / "unitree_g1.yaml"),
    "romeo": (SHARED_URDF / "romeo" / "romeo_small.urdf", EXAMPLES / "romeo.yaml"),
}


def robot_cases() -> list:
    """pytest params: the bundled robot, plus the third-party robots (skipped when absent)."""
    cases = [pytest.param(("kidsize", None), id="kidsize")]
    for name, (urdf, config) in THIRD_PARTY.items():
        marks = pytest.mark.skipif(
            not urdf.is_file(), reason=f"third-party URDF not found at {urdf} (../shared/urdf)"
        )
        cases.append(pytest.param((urdf, config), id=name, marks=marks))
    return cases


@pytest.fixture(params=robot_cases())
def robot_spec(request: pytest.FixtureRequest) -> tuple:
    return request.param


def roll_mount_urdf(robot, tmp_path: Path) -> Path:  # noqa: ANN001 - a RobotModel
    """The robot's URDF with camera_joint made revolute about the optical axis.

    Such a mount joint rotates the camera exactly as neck_roll does, so the two
    offsets cannot be told apart by any data.
    """
    fixed = (
        '<joint name="camera_joint" type="fixed">\n    <parent link="head"/>\n'
        '    <child link="camera_link"/>\n    <origin xyz="0.03 0 0.03" rpy="0 0 0"/>\n'
    )
    revolute = (
        '<joint name="camera_joint" type="revolute">\n    <parent link="head"/>\n'
        '    <child link="camera_link"/>\n    <origin xyz="0.03 0 0.03" rpy="0 0 0"/>\n'
        '    <axis xyz="1 0 0"/>\n    <limit lower="-1" upper="1" effort="1" velocity="1"/>\n'
    )
    assert fixed in robot.urdf_text
    path = tmp_path / "roll_mount.urdf"
    path.write_text(robot.urdf_text.replace(fixed, revolute))
    return path


#: Tight termination for OpenCV's iterative undistortion (its default leaves pixels of error).
OPENCV_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-14)


def opencv_undistort(camera, pixels: np.ndarray) -> np.ndarray:  # noqa: ANN001 - a CameraModel
    """(N, 2) normalized coordinates of raw pixels through OpenCV: the independent reference."""
    src = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
    if camera.distortion_model == "equidistant":
        out = cv2.fisheye.undistortPoints(
            src, camera.camera_matrix, camera.distortion, criteria=OPENCV_CRITERIA
        )
    else:
        out = cv2.undistortPoints(
            src, camera.camera_matrix, camera.distortion, criteria=OPENCV_CRITERIA
        )
    return out.reshape(-1, 2)


# ------------------------------------------- the hardening tests' broken-input folders


@pytest.fixture(scope="session")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two small simulated datasets of the bundled robot: orientation frames and imu."""
    from calibrate.cli.program import main

    base = tmp_path_factory.mktemp("hardening")
    out: dict[str, Path] = {}
    for orientation in ("frames", "imu"):
        path = base / orientation
        argv = ["simulate", "--robot", "kidsize", "--out", str(path), "--frames", "30"]
        assert main([*argv, "--orientation", orientation, "--seed", "3"]) == 0
        out[orientation] = path
    return out


@pytest.fixture
def root(tmp_path: Path, simulated: dict[str, Path], capsys: pytest.CaptureFixture) -> Path:
    """tmp_path with data/ (frames), imu/ (imu.csv), robot.urdf, robot.yaml, offsets.yaml."""
    from robot_description.urdf import bundled_path

    urdf = bundled_path("kidsize")
    shutil.copytree(simulated["frames"], tmp_path / "data")
    shutil.copytree(simulated["imu"], tmp_path / "imu")
    shutil.copy(urdf, tmp_path / "robot.urdf")
    config = urdf.with_suffix(".yaml").read_text().replace("urdf: kidsize.urdf", "urdf: robot.urdf")
    (tmp_path / "robot.yaml").write_text(config)
    (tmp_path / "offsets.yaml").write_text(
        "format: ipm-calibration-offsets\nversion: 1\noffsets_deg: {torso_roll: 1.0}\n"
    )
    (tmp_path / "out").mkdir()
    capsys.readouterr()  # the simulation's output
    return tmp_path
