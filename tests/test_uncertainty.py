"""Offset uncertainty: standard errors vs the spread over noise seeds, references, warnings."""

from __future__ import annotations

import dataclasses
import importlib
import re
from functools import cache
from unittest import mock

import numpy as np
import pytest

from calibrate.binding import bind
from calibrate.exceptions import CalibrationError
from calibrate.problem import CalibrationProblem
from calibrate.simulate import SimulationSettings, paper_truth, simulate
from calibrate.solvers import solve
from calibrate.uncertainty import offset_uncertainty
from robot_description.model import RobotModel
from tests.conftest import roll_mount_urdf

# the module, not the function calibrate/__init__ may re-export under the same name
simulate_module = importlib.import_module("calibrate.simulate")


@cache
def kidsize(offsets: tuple[str, ...] | None = None) -> RobotModel:
    return RobotModel.load("kidsize", offsets=offsets)


@cache
def solved(n_frames: int, seed: int, fixed_yaw: float | None = None):  # noqa: ANN201
    """(problem, x*) of a simulated session; ``fixed_yaw`` [rad]: the neck never turns."""
    robot = kidsize()
    settings = SimulationSettings(n_frames=n_frames, seed=seed)
    if fixed_yaw is None:
        sim = simulate(robot, paper_truth(robot.offsets), settings)
    else:
        sweep = simulate_module.neck_sweep

        def fixed(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            _, pitch = sweep(*args, **kwargs)
            return np.full(len(pitch), fixed_yaw), pitch

        with mock.patch.object(simulate_module, "neck_sweep", fixed):
            sim = simulate(robot, paper_truth(robot.offsets), settings)
        assert np.ptp(sim.dataset.frames.joints["neck_yaw"]) < 0.02  # encoder noise only
    problem = CalibrationProblem.build(bind(sim.dataset, robot))
    return problem, solve(problem, "lm").x


def test_standard_errors_match_the_spread_over_50_noise_seeds() -> None:
    estimates, frames_se, naive_se = [], [], []
    for seed in range(50):
        problem, x = solved(150, 1000 + seed)
        u = offset_uncertainty(problem, x)
        estimates.append(x)
        frames_se.append(u.standard_errors)
        naive_se.append(u.naive_standard_errors)
    spread = np.std(estimates, axis=0, ddof=1)
    reported = np.sqrt(np.mean(np.square(frames_se), axis=0))
    ratio = reported / spread
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), dict(zip(problem.offsets, ratio, strict=True))
    # why the clustered estimator: per-frame encoder/IMU errors make the naive one far too small
    naive_ratio = np.sqrt(np.mean(np.square(naive_se), axis=0)) / spread
    assert naive_ratio.min() < 1 / 3, naive_ratio


def test_covariances_match_finite_difference_reference() -> None:
    problem, x = solved(120, 3)
    u = offset_uncertainty(problem, x)
    k = len(x)
    eps = 1e-7
    jac = np.column_stack(
        [
            (problem.residuals(x + eps * e) - problem.residuals(x - eps * e)) / (2 * eps)
            for e in np.eye(k)
        ]
    )
    r = problem.residuals(x)
    n = len(r)
    bread = np.linalg.inv(jac.T @ jac)
    np.testing.assert_allclose(u.naive_covariance, (r @ r) / (n - k) * bread, rtol=1e-5)
    meat = np.zeros((k, k))
    frames = np.repeat(problem.pose_index, 2)
    for frame in np.unique(frames):
        g = jac[frames == frame].T @ r[frames == frame]
        meat += np.outer(g, g)
    g_count = len(np.unique(frames))
    c = g_count / (g_count - 1) * (n - 1) / (n - k)
    np.testing.assert_allclose(u.covariance, c * bread @ meat @ bread, rtol=1e-5)
    np.testing.assert_allclose(np.diag(u.correlation), 1.0)
    assert np.all(np.abs(u.correlation) <= 1 + 1e-12)
    np.testing.assert_allclose(
        u.singular_values, problem.observability(x).singular_values, rtol=1e-9
    )


def test_normal_neck_sweep_gives_no_warning() -> None:
    problem, x = solved(300, 5)
    u = offset_uncertainty(problem, x)
    assert u.warnings == ()
    assert u.to_mapping()["warnings"] == []


def test_one_neck_yaw_cannot_tell_torso_pitch_from_neck_pitch() -> None:
    problem, x = solved(300, 5, fixed_yaw=0.0)
    u = offset_uncertainty(problem, x)
    pairs = [w for w in u.warnings if w.kind == "pair"]
    assert [w.offsets for w in pairs] == [("torso_pitch", "neck_pitch")], u.warnings
    warning = pairs[0]
    assert abs(warning.value) >= 0.99
    assert "cannot be told apart" in warning.message
    assert "turn the head left and right" in warning.advice
    # the recorded yaw is the true one (0) minus the offset, plus encoder noise
    span = re.search(r"neck yaw spans (-?\d+)\.\.(-?\d+) deg here", warning.advice)
    assert span and int(span[2]) - int(span[1]) <= 1, warning.advice
    i, j = problem.offsets.index("torso_pitch"), problem.offsets.index("neck_pitch")
    assert warning.value == pytest.approx(u.design_correlation[i, j])
    # the same data with the neck turning: the pair separates
    normal, x_normal = solved(300, 5)
    assert abs(offset_uncertainty(normal, x_normal).design_correlation[i, j]) < 0.99


def test_coaxial_offsets_are_undetermined(tmp_path) -> None:
    """A camera mount joint about the optical axis duplicates neck_roll exactly."""
    robot = kidsize()
    path = roll_mount_urdf(robot, tmp_path)
    names = (*robot.offsets, "joint:camera_joint")
    model = RobotModel(dataclasses.replace(robot.config, urdf=path), offsets=names)
    sim = simulate(robot, paper_truth(robot.offsets), SimulationSettings(n_frames=100, seed=2))
    joints = dict(sim.dataset.frames.joints)
    joints["camera_joint"] = np.zeros(len(sim.dataset.frames))
    dataset = dataclasses.replace(
        sim.dataset, frames=dataclasses.replace(sim.dataset.frames, joints=joints)
    )
    problem = CalibrationProblem.build(bind(dataset, model))
    x = np.zeros(len(names))
    x[: len(robot.offsets)] = solved(100, 2)[1]
    u = offset_uncertainty(problem, x)
    se = dict(zip(names, u.standard_errors, strict=True))
    assert np.isinf(se["neck_roll"]) and np.isinf(se["joint:camera_joint"])
    assert all(np.isfinite(se[n]) for n in ("torso_pitch", "neck_pitch", "neck_yaw"))
    weak = [w for w in u.warnings if w.kind == "combination"]
    assert weak and {"neck_roll", "joint:camera_joint"} <= set(weak[0].offsets)
    assert u.singular_values[-1] < 1e-6
    assert u.to_mapping()["standard_errors_deg"]["neck_roll"] == "inf"


def test_bad_arguments_are_named_errors() -> None:
    problem, x = solved(120, 3)
    with pytest.raises(CalibrationError, match=r"estimator must be one of \('frames', 'naive'\)"):
        offset_uncertainty(problem, x, estimator="bootstrap")
    with pytest.raises(CalibrationError, match="x must be 5 finite values"):
        offset_uncertainty(problem, x[:3])
    with pytest.raises(CalibrationError, match="x must be 5 finite values"):
        offset_uncertainty(problem, np.full(5, np.nan))


def test_inputs_are_not_modified() -> None:
    problem, x = solved(120, 3)
    before = x.copy(), problem.inlier.copy(), problem.targets.copy()
    offset_uncertainty(problem, x)
    for a, b in zip(before, (x, problem.inlier, problem.targets), strict=True):
        np.testing.assert_array_equal(a, b)
