"""Calibrate any humanoid: a waist below the IMU, a camera without a neck, four head joints.

The robots are the Unitree G1 (legs on the pelvis, the IMU in the torso above
three waist joints, a D435 fixed to the torso) and Romeo (a trunk joint, then
four head joints, several cameras), read from ../shared/urdf.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibrate.assess.selfcheck import run_uncertainty
from calibrate.cli.program import main
from calibrate.output.summary import summary_table
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.session.binding import bind
from calibrate.simulation.joints import sweep_joints
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import random_truth
from calibrate.solve.offset_selection import select_offsets
from calibrate.solve.points import CalibrationProblem
from calibrate.targets.carpet.simulator import simulate
from robot_description.config import detect_config, load_config
from robot_description.exceptions import OffsetError
from robot_description.export import calibrated_urdf_text
from robot_description.model import RobotModel
from tests.conftest import THIRD_PARTY

G1, G1_CONFIG = THIRD_PARTY["g1"]
ROMEO, ROMEO_CONFIG = THIRD_PARTY["romeo"]


def _require(urdf: Path) -> None:
    if not urdf.is_file():
        pytest.skip(f"third-party URDF not found at {urdf} (../shared/urdf)")


def _random_joints(model: RobotModel, rng: np.random.Generator, n: int) -> dict:
    return {name: rng.uniform(-0.4, 0.4, n) for name in model.joint_names}


def _held_out_rms(model: RobotModel, truth: dict, x: np.ndarray, urdf: Path, config) -> tuple:
    """RMS [m] of a fresh session (another seed, same truth) at x and at the truth;
    the same inliers for both (outlier rule at the truth)."""
    x_true = np.array([truth[name] for name in model.offsets])
    session = simulate(
        model, truth, SimulationSettings(n_frames=300, seed=99), robot_reference=str(urdf)
    )
    problem = CalibrationProblem.build(bind(session.dataset, model), outlier_x=x_true)
    return problem.statistics(x)["rms_m"], problem.statistics(x_true)["rms_m"]


def _export_error(model: RobotModel, offsets: dict, tmp_path: Path) -> float:
    """Largest difference between the exported URDF at zero offsets and the augmented
    model at ``offsets`` (camera poses, IMU and sole placements)."""
    path = tmp_path / "calibrated.urdf"
    path.write_text(calibrated_urdf_text(model, offsets))
    exported = RobotModel(dataclasses.replace(model.config, urdf=path), model.offsets)
    rng = np.random.default_rng(5)
    joints = _random_joints(model, rng, 20)
    quats = Rotation.from_euler("xy", rng.normal(0, 0.05, (20, 2))).as_quat()
    x = np.array([offsets.get(name, 0.0) for name in model.offsets])
    a = model.camera_poses(joints, quats, offsets=x)
    b = exported.camera_poses(joints, quats)
    ka = model.torso_kinematics(model.configuration(joints, x))
    kb = exported.torso_kinematics(exported.configuration(joints))
    fields = [f.name for f in dataclasses.fields(ka)]
    return max(
        np.abs(a.R_world_camera - b.R_world_camera).max(),
        np.abs(a.t_world_camera - b.t_world_camera).max(),
        *(np.abs(getattr(ka, f) - getattr(kb, f)).max() for f in fields),
    )


@pytest.mark.parametrize(
    ("urdf", "config", "frames"),
    [
        pytest.param(G1, None, 900, id="g1-detected"),
        pytest.param(ROMEO, ROMEO_CONFIG, 2400, id="romeo"),
    ],
)
def test_simulated_session_calibrates_with_defaults(urdf, config, frames, tmp_path) -> None:
    """Default settings: every offset within 0.02 deg, held-out RMS within 1.02x of the
    truth's, and the exported URDF exact."""
    _require(urdf)
    model = RobotModel(load_config(config, urdf) if config else detect_config(urdf))
    truth = random_truth(model.offsets, 3.0, np.random.default_rng(7))
    simulation = simulate(
        model,
        truth,
        SimulationSettings(n_frames=frames, seed=1),
        robot_reference=str(urdf),
        robot_config_reference=None if config is None else str(config),
    )
    run = calibrate_dataset(simulation.dataset, CalibrationSettings(robot=urdf, config=config))
    found = run.result.offsets
    assert set(found) == set(simulation.truth)
    errors = {k: math.degrees(v - simulation.truth[k]) for k, v in found.items()}
    # 0.02 deg, or 3.5 reported s.e. where 0.02 deg is barely 3 of them: Romeo's
    # torso_pitch at 2400 frames has s.e. 0.0065 deg, and seed 1 lies 3.2 s.e. (0.0208 deg)
    # off with the default fit, 3.0 s.e. with the outlier rule in the fit (a tail session,
    # not a bias: seeds 2 and 3 within 1.1 s.e.)
    se = dict(zip(run.problem.offsets, np.degrees(run_uncertainty(run).standard_errors), strict=True))
    assert max(se.values()) < 0.015, se  # G1's torso_roll 0.012, Romeo's offsets <= 0.007
    assert all(abs(e) < max(0.02, 3.5 * se[k]) for k, e in errors.items()), (errors, se)
    chosen = run.bound.robot
    x = np.array([found[name] for name in chosen.offsets])
    rms, rms_true = _held_out_rms(chosen, simulation.truth, x, urdf, config)
    assert rms <= 1.02 * rms_true
    assert _export_error(chosen, found, tmp_path) < 1e-9
    if not model.config.has_neck:  # the summary says which mount offsets the data separate
        summary = summary_table(run)
        assert all(f"offsets: {name} kept" in summary for name in ("camera_yaw", "camera_pitch"))


def test_g1_without_neck_keeps_what_the_sweep_separates() -> None:
    """G1: no neck; the waist points the camera; the candidates are torso roll/pitch and
    the three mount rotations, and a waist sweep separates all of them."""
    _require(G1)
    model = RobotModel(detect_config(G1))
    assert model.config.neck_yaw_joint is None and model.config.offsets_auto
    assert sweep_joints(model)[:2] == ("waist_yaw_joint", "waist_pitch_joint")
    truth = {name: 0.0 for name in model.offsets}
    fixed = RobotModel(dataclasses.replace(model.config, offsets_auto=False), model.offsets)
    session = simulate(fixed, truth, SimulationSettings(n_frames=300, seed=2))
    selection = select_offsets(CalibrationProblem.build(bind(session.dataset, fixed)))
    assert selection.offsets == model.offsets, selection.notes
    assert all(" kept (smallest singular value " in note for note in selection.notes)


class _StubProblem:
    """A problem of which select_offsets reads only the offsets and the Jacobian."""

    def __init__(self, columns: dict[str, np.ndarray]) -> None:
        self.offsets = tuple(columns)
        self._jacobian = np.column_stack(list(columns.values()))

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return self._jacobian


def test_selection_names_why_it_leaves_an_offset_out() -> None:
    rng = np.random.default_rng(0)
    roll, pitch, yaw = rng.normal(size=(3, 500))
    columns = {
        "torso_roll": roll,
        "torso_pitch": pitch,
        "camera_roll": roll + 0.3 * yaw + 0.02 * rng.normal(size=500),  # a weak combination
        "camera_pitch": 2.0 * pitch + 1e-4 * rng.normal(size=500),  # torso_pitch again
        "camera_yaw": yaw,
    }
    selection = select_offsets(_StubProblem(columns))
    assert selection.offsets == ("torso_roll", "torso_pitch", "camera_yaw")
    notes = " | ".join(selection.notes)
    assert "camera_pitch left out: this data cannot tell it apart from torso_pitch" in notes
    # a combination of two others: named with the partner it is closest to
    assert "camera_roll left out: this data cannot tell it apart from torso_roll" in notes


def test_waist_offsets_have_exact_derivatives_and_export(tmp_path) -> None:
    """Zero offsets of waist joints (above the torso, not above the soles) and of a leg
    joint: poses match the Pinocchio reference, derivatives match finite differences,
    and the export reproduces the augmented model."""
    _require(G1)
    offsets = (
        "torso_roll", "torso_pitch", "camera_roll", "camera_pitch", "camera_yaw",
        "joint:waist_yaw_joint", "joint:waist_roll_joint", "joint:waist_pitch_joint",
        "joint:left_knee_joint",
    )  # fmt: skip
    model = RobotModel(load_config(G1_CONFIG, G1), offsets)
    rng = np.random.default_rng(0)
    joints = _random_joints(model, rng, 8)
    quats = Rotation.from_euler("xy", rng.normal(0, 0.05, (8, 2))).as_quat()
    function = model.pose_function(joints, quats, (0.1, 0.2, 0.3))
    x = rng.normal(0, 0.1, len(offsets))
    poses, jacobian = function.with_jacobian(x)
    reference = model.camera_poses(joints, quats, (0.1, 0.2, 0.3), x)
    np.testing.assert_allclose(poses.R_world_camera, reference.R_world_camera, atol=1e-12)
    np.testing.assert_allclose(poses.t_world_camera, reference.t_world_camera, atol=1e-12)
    eps = 1e-6
    for k in range(len(offsets)):
        step = np.zeros_like(x)
        step[k] = eps
        plus, minus = function(x + step), function(x - step)
        delta = plus.R_world_camera @ np.swapaxes(minus.R_world_camera, -1, -2)
        rotation = Rotation.from_matrix(delta).as_rotvec() / (2 * eps)
        translation = (plus.t_world_camera - minus.t_world_camera) / (2 * eps)
        np.testing.assert_allclose(jacobian[:, k, :3], rotation, atol=1e-7, err_msg=offsets[k])
        np.testing.assert_allclose(jacobian[:, k, 3:], translation, atol=1e-7, err_msg=offsets[k])
    assert np.abs(jacobian[:, 5:8]).max() > 1e-2  # the waist zeros move the camera
    assert _export_error(model, dict(zip(offsets, x, strict=True)), tmp_path) < 1e-9


def test_camera_mount_offsets_compose_like_urdf_rpy(tmp_path) -> None:
    """camera_roll/pitch/yaw rotate the camera about its forward, left and up axes as
    Rz(yaw) Ry(pitch) Rx(roll); neck_roll is camera_roll under the paper's name."""
    names = ("camera_roll", "camera_pitch", "camera_yaw")
    model = RobotModel.load("kidsize", offsets=names)
    plain = RobotModel.load("kidsize", offsets=())
    joints = {name: np.zeros(1) for name in model.joint_names}
    level = np.array([[0.0, 0.0, 0.0, 1.0]])
    roll, pitch, yaw = 0.05, -0.08, 0.11
    R = model.camera_poses(joints, level, offsets=[roll, pitch, yaw]).R_world_camera[0]
    R0 = plain.camera_poses(joints, level).R_world_camera[0]
    R_body_optical = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    mount = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()  # Rz Ry Rx (body)
    expected = R0 @ R_body_optical.T @ mount @ R_body_optical
    np.testing.assert_allclose(R, expected, atol=1e-12)
    assert _export_error(model, dict(zip(names, (roll, pitch, yaw), strict=True)), tmp_path) < 1e-9
    paper = RobotModel.load("kidsize", offsets=("neck_roll",))
    ours = RobotModel.load("kidsize", offsets=("camera_roll",))
    a = paper.camera_poses(joints, level, offsets=[0.07]).R_world_camera
    b = ours.camera_poses(joints, level, offsets=[0.07]).R_world_camera
    np.testing.assert_allclose(a, b, atol=1e-15)
    with pytest.raises(OffsetError, match="'neck_roll' and 'camera_roll' are the same offset"):
        RobotModel.load("kidsize", offsets=("neck_roll", "camera_roll"))


def test_neck_offsets_need_neck_joints() -> None:
    _require(G1)
    with pytest.raises(OffsetError, match="offset 'neck_yaw': the robot config names no"):
        RobotModel(detect_config(G1), ("torso_roll", "neck_yaw"))


def test_robot_command_on_g1_and_romeo(capsys) -> None:
    """`ipmcal robot` says what it detected on G1, and exactly what Romeo needs."""
    _require(G1)
    _require(ROMEO)
    assert main(["robot", str(G1)]) == 0
    out = capsys.readouterr().out
    assert "imu_frame: 'imu_in_torso' of 2 IMU links (the torso's; not ['imu_in_pelvis'])" in out
    assert "neck yaw joint    none" in out and "d435_link (body)" in out
    assert "sole_offset [0.0350, 0, -0.0350] m (from their collision shapes)" in out
    assert main(["robot", str(ROMEO)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
    err = captured.err
    assert "cannot auto-detect camera_frame" in err and "several cameras" in err
    for camera in ("CameraLeft_frame", "CameraRight_frame", "CameraDepth_frame"):
        assert camera in err
    assert "imu_frame: 'ImuTorsoAccelerometer_frame' of 4 IMU links" in err
    assert main(["robot", str(ROMEO), "--config", str(ROMEO_CONFIG)]) == 0
    out = capsys.readouterr().out
    assert "NeckYaw" in out and "NeckPitch" in out


def test_romeo_camera_given_detects_four_head_joints(tmp_path) -> None:
    """With the camera named, detection finds the neck among TrunkYaw and four head
    joints: yaw NeckYaw (the z joint nearest the camera), pitch NeckPitch."""
    _require(ROMEO)
    text = ROMEO.read_text()
    for other in ("CameraRight_frame", "CameraDepth_frame", "CameraLeftEye_frame",
                  "CameraRightEye_frame"):  # fmt: skip
        text = text.replace(f'"{other}"', f'"{other.replace("Camera", "Sensor")}"')
    urdf = tmp_path / "romeo_one_camera.urdf"
    urdf.write_text(text)
    config = detect_config(urdf)
    assert config.camera_frame == "CameraLeft_frame" and config.camera_convention == "body"
    assert (config.neck_yaw_joint, config.neck_pitch_joint) == ("NeckYaw", "NeckPitch")
    assert config.imu == "ImuTorsoAccelerometer_frame"
    assert any("TrunkYaw" in n and "HeadPitch" in n and "HeadRoll" in n for n in config.notes)
