"""Calibration on simulated data: accuracy, robustness, solvers, derivatives, errors."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest

from calibrate.exceptions import CalibrationError, DatasetError, ObservabilityError
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.session.binding import bind
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import solve
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel
from tests.conftest import roll_mount_urdf

DEG = math.pi / 180


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def simulation(n_frames: int = 1600, false_positives: float = 0.0, seed: int = 11):
    robot = kidsize()
    settings = SimulationSettings(n_frames=n_frames, seed=seed, false_positive_rate=false_positives)
    return simulate(robot, paper_truth(robot.offsets), settings)


def truth_vector(robot: RobotModel) -> np.ndarray:
    truth = paper_truth(robot.offsets)
    return np.array([truth[name] for name in robot.offsets])


@pytest.mark.parametrize("false_positives", [0.0, 0.2], ids=["clean", "20pct-false"])
def test_lm_recovers_truth_on_60k_detections(false_positives) -> None:
    sim = simulation(false_positives=false_positives)
    n = len(sim.dataset.detections)
    assert 55_000 <= n * (1 - false_positives) <= 70_000  # the paper's ~60k true detections
    run = calibrate_dataset(sim.dataset, CalibrationSettings(method="lm"))
    x_true = truth_vector(run.bound.robot)
    error_deg = np.degrees(run.result.x - x_true)
    assert np.all(np.abs(error_deg) < 0.05), error_deg
    oracle_rms = run.problem.statistics(x_true)["rms_m"]
    assert run.after["rms_m"] <= 1.02 * oracle_rms
    assert run.after["rms_m"] < 0.02  # centimetre-level IPM on the carpet
    if false_positives:
        assert run.problem.n_removed >= sim.n_false  # every false detection removed


def test_paper_single_pass_keeps_false_detections_in() -> None:
    """Why the rule iterates: one 2-sigma pass leaves the nearer false detections in."""
    sim = simulation(false_positives=0.2)
    bound = bind(sim.dataset, kidsize())
    single = CalibrationProblem.build(bound, rule=OutlierRule(passes=1))
    iterated = CalibrationProblem.build(bound)
    assert single.n_removed < sim.n_false <= iterated.n_removed
    x_true = truth_vector(kidsize())
    x_single = solve(single, "lm").x
    assert np.max(np.abs(np.degrees(x_single - x_true))) > 0.1


def test_lm_converges_from_any_start_within_10_deg() -> None:
    sim = simulation()
    problem = CalibrationProblem.build(bind(sim.dataset, kidsize()))
    reference = solve(problem, "lm").x
    rng = np.random.default_rng(0)
    starts = rng.uniform(-10, 10, (6, len(reference))) * DEG
    around_truth = truth_vector(kidsize()) + rng.uniform(-10, 10, (4, len(reference))) * DEG
    corners = [np.full(len(reference), 10 * DEG), np.full(len(reference), -10 * DEG)]
    starts = np.vstack([starts, around_truth, *corners])
    for x0 in starts:
        result = solve(problem, "lm", x0=x0)
        np.testing.assert_allclose(result.x, reference, atol=1e-6 * DEG)


@pytest.mark.slow
def test_three_methods_reach_the_same_cost() -> None:
    sim = simulation(n_frames=300)
    problem = CalibrationProblem.build(bind(sim.dataset, kidsize()))
    costs = {method: solve(problem, method).J_after for method in ("lm", "nelder-mead", "cma-es")}
    best = min(costs.values())
    assert all(c <= best * 1.001 for c in costs.values()), costs
    assert costs["lm"] <= best * (1 + 1e-9)


@pytest.mark.parametrize("residual", ["ground", "image"])
def test_jacobian_matches_finite_differences(residual) -> None:
    sim = simulation(n_frames=200)
    problem = CalibrationProblem.build(bind(sim.dataset, kidsize()), residual=residual)
    x = truth_vector(kidsize()) * 0.7
    jac = problem.jacobian(x)
    eps = 1e-7
    fd = np.column_stack(
        [
            (problem.residuals(x + eps * e) - problem.residuals(x - eps * e)) / (2 * eps)
            for e in np.eye(len(x))
        ]
    )
    assert np.abs(jac - fd).max() <= 1e-6 * np.abs(jac).max()
    jtj, jtr, residuals = problem.normal_equations(x)
    np.testing.assert_allclose(jtj, jac.T @ jac, rtol=1e-10, atol=1e-12 * np.abs(jtj).max())
    np.testing.assert_allclose(
        jtr, jac.T @ residuals.ravel(), rtol=1e-9, atol=1e-12 * np.abs(jtr).max()
    )


def test_image_residual_recovers_truth() -> None:
    sim = simulation()
    run = calibrate_dataset(sim.dataset, CalibrationSettings(residual="image"))
    error_deg = np.degrees(run.result.x - truth_vector(run.bound.robot))
    assert np.all(np.abs(error_deg) < 0.05), error_deg
    assert run.after["J"] < 0.01 * run.before["J"]  # J on the ground is reported either way


def test_robust_loss_solves_the_same_problem() -> None:
    sim = simulation()
    run = calibrate_dataset(sim.dataset, CalibrationSettings(loss="soft_l1"))
    error_deg = np.degrees(run.result.x - truth_vector(run.bound.robot))
    assert np.all(np.abs(error_deg) < 0.05), error_deg


def test_outlier_removal_keeps_the_removed_and_says_why() -> None:
    sim = simulation(n_frames=300, false_positives=0.1)
    problem = CalibrationProblem.build(bind(sim.dataset, kidsize()))
    removed = ~problem.inlier
    assert removed.sum() == (problem.outliers.removed_in_pass > 0).sum() + problem.no_ground.sum()
    # the removed false detections are far from their marker, the kept ones near
    points = problem.points_at_outlier_x[:, :2]
    far = np.linalg.norm(points - problem.targets_all, axis=1)
    assert np.median(far[problem.inlier]) < 0.5 * np.median(far[removed])


def test_calibrated_urdf_reproduces_augmented_ground_points(tmp_path) -> None:
    from ipm.runtime import GroundMapper
    from robot_description.export import export_calibrated_urdf

    robot = kidsize()
    sim = simulation(n_frames=50)
    offsets = dict(zip(robot.offsets, truth_vector(robot), strict=True))
    path = tmp_path / "calibrated.urdf"
    export_calibrated_urdf(robot, offsets, path)
    config = dataclasses.replace(robot.config, urdf=path)
    plain = GroundMapper(RobotModel(config, offsets=()), sim.dataset.camera)
    augmented = GroundMapper(robot, sim.dataset.camera, offsets=offsets)
    frames, detections = sim.dataset.frames, sim.dataset.detections
    worst = 0.0
    for row in range(len(frames)):
        joints = {name: float(column[row]) for name, column in frames.joints.items()}
        pixels = detections.pixels[detections.frame_ids == frames.frame_ids[row]]
        a, valid_a = plain.ground_points(pixels, joints, frames.imu_quaternions[row])
        b, valid_b = augmented.ground_points(pixels, joints, frames.imu_quaternions[row])
        assert np.array_equal(valid_a, valid_b)
        if valid_a.any():
            worst = max(worst, float(np.abs(a[valid_a] - b[valid_b]).max()))
    assert 0 < len(detections)
    assert worst < 1e-9


def test_coaxial_offsets_are_unobservable(tmp_path) -> None:
    robot = kidsize()
    path = roll_mount_urdf(robot, tmp_path)
    model = RobotModel(
        dataclasses.replace(robot.config, urdf=path), offsets=["neck_roll", "joint:camera_joint"]
    )
    sim = simulation(n_frames=100)
    joints = dict(sim.dataset.frames.joints)
    joints["camera_joint"] = np.zeros(len(sim.dataset.frames))
    frames = dataclasses.replace(sim.dataset.frames, joints=joints)
    dataset = dataclasses.replace(sim.dataset, frames=frames)
    problem = CalibrationProblem.build(bind(dataset, model))
    with pytest.raises(
        ObservabilityError,
        match=r"offsets \['neck_roll', 'joint:camera_joint'\] cannot be told apart",
    ):
        problem.check_observable()


def test_missing_joint_column_is_a_dataset_error() -> None:
    sim = simulation(n_frames=20)
    joints = {k: v for k, v in sim.dataset.frames.joints.items() if k != "neck_yaw"}
    dataset = dataclasses.replace(
        sim.dataset, frames=dataclasses.replace(sim.dataset.frames, joints=joints)
    )
    with pytest.raises(DatasetError, match=r"frames\.csv: missing joint column\(s\) neck_yaw"):
        calibrate_dataset(dataset)


def test_too_few_detections_is_an_error() -> None:
    sim = simulation(n_frames=20)
    d = sim.dataset.detections
    few = dataclasses.replace(
        d,
        frame_ids=d.frame_ids[:2],
        marker_ids=d.marker_ids[:2],
        pixels=d.pixels[:2],
        corners=d.corners[:2],
    )
    with pytest.raises(CalibrationError, match="too few to calibrate 5 offsets"):
        calibrate_dataset(dataclasses.replace(sim.dataset, detections=few))


def test_a_frame_subset_equals_the_subset_of_the_whole_and_refuses_a_subset_of_it() -> None:
    """frame_subset rebuilds the poses of the dataset rows it is given: its residuals are
    those of the whole problem's detections in those frames; a subset of a subset (rows
    of the dataset, poses of fewer frames) is refused, not silently misindexed."""
    sim = simulate(kidsize(), paper_truth(kidsize().offsets), SimulationSettings(n_frames=40))
    whole = CalibrationProblem(bind(sim.dataset, kidsize()), rule=OutlierRule(passes=0))
    rows = np.arange(0, 40, 3)
    subset = whole.frame_subset(rows)
    x = truth_vector(kidsize())
    in_rows = np.isin(whole.pose_index, rows)
    expected = whole.ground_errors(x)[in_rows]
    assert subset.n_detections == int(in_rows.sum())
    got = subset.ground_errors(x)
    assert np.allclose(np.sort(got, axis=0), np.sort(expected, axis=0), atol=1e-12)
    with pytest.raises(CalibrationError, match="already a frame subset"):
        subset.frame_subset(rows[:3])
