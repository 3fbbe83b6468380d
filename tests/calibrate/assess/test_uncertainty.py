"""Offset uncertainty: standard errors vs the spread over noise seeds, references, warnings."""

from __future__ import annotations

import dataclasses
import importlib
import re
from functools import cache
from unittest import mock

import numpy as np
import pytest
from scipy import stats

from calibrate.assess.uncertainty import offset_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.session.binding import bind
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import solve
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel
from tests.conftest import roll_mount_urdf

# the module that looks the neck sweep up (both the per-frame and the continuous joints)
motion_module = importlib.import_module("calibrate.simulation.motion")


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
        sweep = motion_module.neck_sweep

        def fixed(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            out = sweep(*args, **kwargs)
            if isinstance(out, dict):  # {joint: angles}
                out = dict(out)
                yaw = robot.config.neck_yaw_joint
                out[yaw] = np.full(len(out[yaw]), fixed_yaw)
                return out
            _, pitch = out
            return np.full(len(pitch), fixed_yaw), pitch

        with mock.patch.object(motion_module, "neck_sweep", fixed):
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


def _reference(problem, x, loss: str, scale: float):  # noqa: ANN001, ANN202
    """CR3 sandwich, its Satterthwaite dof and the naive covariance, from a
    finite-difference Jacobian and dense per-frame matrices (independent of the module)."""
    k, eps = len(x), 1e-7
    jac = np.column_stack(
        [
            (problem.residuals(x + eps * e) - problem.residuals(x - eps * e)) / (2 * eps)
            for e in np.eye(k)
        ]
    )
    r = problem.residuals(x)
    n = len(r)
    z = np.repeat(np.sum(r.reshape(-1, 2) ** 2, axis=1) / scale**2, 2)
    if loss == "linear":
        w, w2 = np.ones(n), np.zeros(n)
    else:  # cauchy: rho = log1p(z)
        w, w2 = 1 / (1 + z), -1 / (1 + z) ** 2
    frames = np.repeat(problem.pose_index, 2)
    bread_f, score_f, square_f = [], [], []
    for frame in np.unique(frames):
        sel = frames == frame
        jf, rf, wf, w2f = jac[sel], r[sel], w[sel], w2[sel]
        a = jf.T @ (wf[:, None] * jf)
        for d in range(0, len(rf), 2):  # per detection: the 2-D residual's rho'' term
            jr = jf[d : d + 2].T @ rf[d : d + 2]
            a += 2 * w2f[d] / scale**2 * np.outer(jr, jr)
        bread_f.append(a)
        score_f.append(jf.T @ (wf * rf))
        square_f.append(jf.T @ ((wf**2)[:, None] * jf))
    total = sum(bread_f)
    shifts = np.array(
        [np.linalg.solve(total - a, g) for a, g in zip(bread_f, score_f, strict=True)]
    )
    cr3 = shifts.T @ shifts
    working = np.array(
        [
            np.diag(np.linalg.inv(total - a) @ m @ np.linalg.inv(total - a))
            for a, m in zip(bread_f, square_f, strict=True)
        ]
    )
    dof = np.clip(working.sum(0) ** 2 / (working**2).sum(0), 1, len(bread_f) - 1)
    inv = np.linalg.inv(total)
    s2 = np.sum(w**2 * r**2) / np.sum(w**2) * n / (n - k)
    naive = s2 * inv @ sum(square_f) @ inv
    return cr3, dof, naive, jac


@pytest.mark.parametrize("loss", ["linear", "cauchy"])
def test_covariances_match_finite_difference_reference(loss) -> None:
    problem, x = solved(120, 3)
    if loss != "linear":
        x = solve(problem, "lm", x0=x, loss=loss).x
    u = offset_uncertainty(problem, x, loss=loss, scale=0.01)
    cr3, dof, naive, jac = _reference(problem, x, loss, 0.01)
    np.testing.assert_allclose(u.sandwich_covariance, cr3, rtol=1e-4)
    np.testing.assert_allclose(u.degrees_of_freedom, dof, rtol=1e-4)
    np.testing.assert_allclose(u.naive_covariance, naive, rtol=1e-4)
    # reported: each s.e. widened so that +-3 s.e. is the t(dof) 99.73 % interval
    factor = stats.t.ppf(stats.norm.cdf(3), dof) / 3
    np.testing.assert_allclose(u.standard_errors, np.sqrt(np.diag(cr3)) * factor, rtol=1e-4)
    assert np.all(factor > 1) and np.all(dof <= u.n_frames - 1)
    np.testing.assert_allclose(u.correlation, _correlation(cr3), atol=1e-9)
    if loss == "linear":
        r = problem.residuals(x)
        n, k = len(r), len(x)
        bread = np.linalg.inv(jac.T @ jac)
        np.testing.assert_allclose(u.naive_covariance, (r @ r) / (n - k) * bread, rtol=1e-5)
    np.testing.assert_allclose(np.diag(u.correlation), 1.0)
    assert np.all(np.abs(u.correlation) <= 1 + 1e-12)
    np.testing.assert_allclose(
        u.singular_values, problem.observability(x).singular_values, rtol=1e-9
    )


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.diag(cov))
    return cov / np.outer(d, d)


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
