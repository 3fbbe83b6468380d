"""The lean protocol (SimulationSettings.lean_sweep_deg, ``ipmcal simulate --lean``): the
torso bows and leans at the hips (or waist) with the feet flat, which makes the neck's
yaw offset separable from the placement's yaw on the field (docs/field.md)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibrate.cli.program import main
from calibrate.session.binding import bind
from calibrate.simulation.lean import lean_joints
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from calibrate.targets.field.model import load_field
from calibrate.targets.field.problem import FieldProblem
from calibrate.targets.field.run import calibrate_field
from calibrate.targets.field.session import FieldSession, load_field_session
from calibrate.targets.field.simulate import FieldSimulationOptions, simulate_field
from calibrate.targets.field.solve import _yaw_degenerate
from robot_description.model import RobotModel
from tests.conftest import THIRD_PARTY


@pytest.fixture(scope="module")
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


def _world_attitudes(robot: RobotModel, sim) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """(F, 3, 3) R_world_torso from the dataset's IMU orientations, and (F, 3, 3) the left
    sole's attitude in the world by the same FK calibration uses (recorded joints, truth)."""
    frames = sim.dataset.frames
    x = np.array([sim.truth[n] for n in robot.offsets])
    kinematics = robot.torso_kinematics(robot.configuration(dict(frames.joints), x))
    R_world_imu = Rotation.from_quat(frames.imu_quaternions).as_matrix()
    R_world_torso = R_world_imu @ np.swapaxes(kinematics.R_torso_imu, -1, -2)
    return R_world_torso, R_world_torso @ kinematics.sole_rotations[0]


def test_the_lean_turns_the_torso_and_keeps_the_feet_flat(kidsize) -> None:
    """The same session with and without the lean (noise-free joints and orientations):
    the torso (and so the IMU) bows up to the amplitude and leans sideways, while the
    sole's attitude in the world, by the FK calibration uses, stays exactly as it was."""
    quiet = SimulationSettings(
        n_frames=200, seed=3, joint_noise=0.0, encoder_noise=0.0, orientation_noise_deg=0.0
    )
    truth = paper_truth(kidsize.offsets)
    still = simulate(kidsize, truth, quiet)
    leaning = simulate(kidsize, truth, dataclasses.replace(quiet, lean_sweep_deg=(30.0, 10.0)))
    # (the head takes the bow back: neck_pitch moves too; the hips carry the lean)
    torso_still, sole_still = _world_attitudes(kidsize, still)
    torso, sole = _world_attitudes(kidsize, leaning)
    assert np.abs(sole - sole_still).max() < 1e-9
    # the torso's turn against standing still: forward 0..30 deg, sideways +-10 deg
    turn = np.einsum("fji,fjk->fik", torso_still, torso)  # R_still^T R_lean, torso frame
    bow = np.degrees(np.arcsin(turn[:, 0, 2]))
    side = np.degrees(np.arcsin(turn[:, 1, 2]))
    assert bow.min() > -0.5 and 28.0 < bow.max() < 31.0
    assert side.min() < -9.0 and side.max() > 9.0
    # the hips moved in the recorded joints (calibration sees the legs as they were)
    gains = lean_joints(kidsize)
    assert set(gains) == {"l_hip_pitch", "r_hip_pitch", "l_hip_roll", "r_hip_roll"}
    moved = leaning.dataset.frames.joints["l_hip_pitch"] - still.dataset.frames.joints["l_hip_pitch"]
    assert np.abs(moved).max() == pytest.approx(math.radians(bow.max()), abs=0.02)


@pytest.mark.skipif(not THIRD_PARTY["g1"][0].is_file(), reason="G1 URDF not in ../shared/urdf")
def test_a_robot_with_a_waist_leans_with_the_waist() -> None:
    urdf, config = THIRD_PARTY["g1"]
    gains = lean_joints(RobotModel.load(urdf, config))
    assert set(gains) == {"waist_pitch_joint", "waist_roll_joint"}
    assert abs(gains["waist_pitch_joint"][0]) == pytest.approx(1.0, abs=0.05)
    assert abs(gains["waist_roll_joint"][1]) == pytest.approx(1.0, abs=0.05)


def _session(robot: RobotModel, lean, frames: int, seed: int):  # noqa: ANN001, ANN202
    field = load_field("kidsize")
    settings = SimulationSettings(n_frames=frames, seed=seed, lean_sweep_deg=lean)
    sim = simulate_field(
        robot, paper_truth(robot.offsets), field, settings,
        FieldSimulationOptions(placement_error=(0.03, -0.02, math.radians(2.5))),
    )  # fmt: skip
    return sim, FieldSession(sim.dataset, field, sim.points)


def test_without_the_lean_neck_yaw_and_place_yaw_are_degenerate_and_with_it_not(kidsize) -> None:
    for lean, degenerate in ((None, ["neck_yaw"]), ((45.0, 10.0), [])):
        sim, session = _session(kidsize, lean, 120, 4)
        problem = FieldProblem(bind(sim.dataset, kidsize), session, gate=0.25)
        assert _yaw_degenerate(problem, problem.parameters(sim.truth, sim.placement_error)) == (
            degenerate
        )


def test_the_lean_lets_the_default_calibration_estimate_the_placement_yaw(kidsize) -> None:
    """A 2.5 deg placement yaw error: the default run estimates place_yaw (no NOTE, no
    pair warning) and neither it nor neck_yaw takes the other's error."""
    sim, session = _session(kidsize, (45.0, 10.0), 100, 1)
    run = calibrate_field(session)
    assert "place_yaw" in run.problem.offsets
    assert not run.notes and not run.uncertainty.warnings
    errors = {n: math.degrees(run.offsets[n] - sim.truth[n]) for n in kidsize.offsets}
    assert max(abs(e) for e in errors.values()) < 0.15, errors
    assert math.degrees(run.values["place_yaw"] - sim.placement_error[2]) == pytest.approx(
        0.0, abs=0.15
    )
    assert run.values["place_x"] == pytest.approx(0.03, abs=0.005)
    assert run.values["place_y"] == pytest.approx(-0.02, abs=0.005)


def test_cli_lean(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    def tilt_range(folder: Path) -> float:
        q = load_field_session(folder).dataset.frames.imu_quaternions
        z = Rotation.from_quat(q).as_matrix()[:, :, 2]  # the IMU's z axis in the world
        angles = np.degrees(np.arccos(np.clip(z @ z.mean(axis=0) / np.linalg.norm(z.mean(0)), -1, 1)))
        return float(angles.max())

    common = ["simulate", "--target", "field", "--frames", "60"]
    assert main([*common, "--out", str(tmp_path / "lean"), "--lean", "20,5"]) == 0
    assert main([*common, "--out", str(tmp_path / "still"), "--lean", "0"]) == 0
    assert main([*common, "--out", str(tmp_path / "default")]) == 0
    capsys.readouterr()
    assert tilt_range(tmp_path / "still") < 3.0
    assert 8.0 < tilt_range(tmp_path / "lean") < 15.0  # about the mean of a 0..20 deg bow
    assert tilt_range(tmp_path / "default") > 18.0  # the field's default lean, 0..45 deg
    meta = load_field_session(tmp_path / "lean").dataset.metadata["simulated"]
    assert meta["lean_deg"] == [20.0, 5.0]
    for bad, message in (
        ("20", "--lean: expected BOW_DEG,SIDE_DEG"),
        ("a,b", "--lean: expected BOW_DEG,SIDE_DEG"),
        ("nan,3", "--lean: expected BOW_DEG,SIDE_DEG"),
        ("90,5", "--lean BOW,SIDE must be within 0..60 deg each, got 90,5"),
        ("-5,5", "--lean BOW,SIDE must be within 0..60 deg each, got -5,5"),
    ):
        assert main([*common, "--out", str(tmp_path / "bad"), f"--lean={bad}"]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
