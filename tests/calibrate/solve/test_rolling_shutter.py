"""The rolling shutter estimated: the problem's derivative against central differences, the
readout and time offset recovered on a simulated sweep, the pipeline's choice and record."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from calibrate.output.report import latency_markdown
from calibrate.output.summary import summary_table
from calibrate.pipeline import calibrate_dataset, rebuild_run
from calibrate.results import write_results
from calibrate.session.binding import bind
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.latency import time_offset_problem
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.rolling_shutter import (
    READOUT,
    Readout,
    RollingShutterProblem,
    rolling_shutter_problem,
)
from calibrate.solve.solvers import solve
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

LATENCY, READOUT_S = 0.025, 0.030
#: 10 s at 30 Hz, a continuous sweep, stamps 25 ms late, a 30 ms readout
SESSION = SimulationSettings(
    n_frames=300, frame_interval=1 / 30, latency=LATENCY, rolling_shutter=READOUT_S, seed=4
)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load("kidsize")


def _numeric_jacobian(problem, x: np.ndarray, step: float = 1e-7) -> np.ndarray:  # noqa: ANN001
    columns = []
    for k in range(len(x)):
        h = np.zeros(len(x))
        h[k] = step
        columns.append((problem.residuals(x + h) - problem.residuals(x - h)) / (2 * step))
    return np.column_stack(columns)


def _assert_jacobian(problem, x: np.ndarray) -> None:  # noqa: ANN001
    for residual in ("ground", "image"):
        view = problem.with_residual(residual)
        jacobian, numeric = view.jacobian(x), _numeric_jacobian(view, x)
        scale = np.abs(numeric).max(axis=0)
        assert np.all(scale > 0), residual  # every parameter moves the residuals
        assert np.all(np.abs(jacobian - numeric).max(axis=0) <= 1e-6 * scale), residual


@pytest.mark.parametrize("orientation", ["frames", "imu"])
def test_jacobian_matches_finite_differences(robot, orientation: str) -> None:
    """d residual / d (offsets, time offset, readout), ground and image residuals, against
    central differences (sway of 2 deg: with 'imu' the EKF track's rate enters)."""
    settings = dataclasses.replace(
        SESSION, n_frames=40, orientation=orientation, sway_deg=2.0, seed=5
    )
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    problem = rolling_shutter_problem(
        CalibrationProblem.build(bind(sim.dataset, robot, -0.0213)), 0.02
    )
    assert problem.offsets[-2:] == ("time_offset", READOUT)
    _assert_jacobian(problem, np.r_[0.7 * np.array(list(sim.truth.values())), -0.0213, 0.02])


def test_jacobian_with_two_cameras(robot) -> None:  # noqa: ARG001
    """Two cameras: a readout each (and one shared), against central differences."""
    from tests.calibrate.test_cameras import TRUTH_DEG, cameras, two_camera_model

    model = two_camera_model()
    truth = {k: math.radians(v) for k, v in TRUTH_DEG.items()}
    sim = simulate(model, truth, dataclasses.replace(SESSION, n_frames=30), cameras=cameras())
    base = CalibrationProblem.build(bind(sim.dataset, model, -0.02))
    x = 0.8 * np.array([truth[n] for n in base.offsets])
    each = rolling_shutter_problem(
        base, {n: 0.02 + 0.005 * i for i, n in enumerate(model.camera_names)}
    )
    assert each.offsets[-2:] == tuple(f"{n}/{READOUT}" for n in model.camera_names)
    _assert_jacobian(each, np.r_[x, -0.02, 0.02, 0.025])
    shared = rolling_shutter_problem(base, 0.02, estimate_time_offset=False, shared=True)
    assert shared.offsets[-1] == READOUT
    _assert_jacobian(shared, np.r_[x, 0.02])
    # holding an offset keeps the rows' times: the same residuals
    name = base.offsets[0]
    held = shared.holding({name: float(x[0])})
    np.testing.assert_allclose(held.residuals(np.r_[x[1:], 0.02]), shared.residuals(np.r_[x, 0.02]))


@pytest.fixture(scope="module")
def session(robot):  # noqa: ANN201
    return simulate(robot, paper_truth(robot.offsets), SESSION)


def test_readout_and_time_offset_recovered(robot, session) -> None:
    """The joint estimate: the readout within 3 s.e. (it runs about 2 % low on the
    simulator's noise, about 3 s.e.: docs/calibration.md), the time offset within 1 ms,
    the offsets within 0.02 deg; the global-shutter model instead moves the offsets."""
    from calibrate.assess.uncertainty import reported_uncertainty

    base = CalibrationProblem.build(bind(session.dataset, robot, 0.0))
    problem = rolling_shutter_problem(base, 0.0)
    fit = solve(problem, "lm", x0=np.zeros(len(problem.offsets)), loss="soft_l1")
    se = reported_uncertainty(problem, fit.x, loss=fit.loss, scale=fit.f_scale).standard_errors
    assert abs(fit.x[-1] - READOUT_S) < 3 * se[-1], (fit.x[-1], se[-1])
    assert abs(fit.x[-2] + LATENCY) < 0.001
    errors = [math.degrees(fit.x[i] - session.truth[k]) for i, k in enumerate(robot.offsets)]
    assert max(map(abs, errors)) < 0.02, errors
    # without the readout: the time offset and offsets take up the rows' skew
    global_fit = solve(
        time_offset_problem(base), "lm", x0=np.zeros(len(base.offsets) + 1), loss="soft_l1"
    )
    errors = [math.degrees(global_fit.x[i] - session.truth[k]) for i, k in enumerate(robot.offsets)]
    assert max(map(abs, errors)) > 0.05, errors
    assert abs(global_fit.x[-1] + LATENCY) > 0.002


@pytest.fixture(scope="module")
def run(session):  # noqa: ANN201
    return calibrate_dataset(session.dataset)


def test_the_pipeline_adds_the_readout_and_records_it(session, run, tmp_path: Path) -> None:
    readout = run.readout
    assert isinstance(readout, Readout) and readout.added and readout.estimated
    assert abs(readout.value - READOUT_S) < 0.002
    # the readout is decided before the model choice: its skew is no mount yaw
    assert run.model_choice is not None and run.model_choice.added == ()
    assert isinstance(run.problem, RollingShutterProblem)
    assert run.problem.offsets == tuple(run.result.offsets)  # the readout held
    assert abs(run.bound.time_offset + LATENCY) < 0.001
    assert "the rolling shutter" in run.time_offset.message
    mapping = run.to_mapping()["rolling_shutter"]
    assert mapping == {
        "readout_s": readout.value,
        "readout_se_s": readout.standard_error,
        "added": True,
        "reason": readout.reason,
    }
    assert readout.message in summary_table(run)
    assert any("readout" in line for line in latency_markdown(run))
    # ipmcal report: the readout read back and held at its saved value (not re-estimated)
    dataset_dir = tmp_path / "dataset"
    write_dataset(session.dataset, dataset_dir)
    saved = dataclasses.replace(
        run, bound=dataclasses.replace(run.bound, dataset=load_dataset(dataset_dir))
    )
    out = tmp_path / "calibration"
    write_results(saved, out, dataset_path=str(dataset_dir))
    rebuilt, _ = rebuild_run(out)
    assert rebuilt.readout == dataclasses.replace(readout, estimated=False)
    assert isinstance(rebuilt.problem, RollingShutterProblem)
    assert rebuilt.problem.shutter.readouts.tolist() == [readout.value]
    assert rebuilt.problem.n_detections == run.problem.n_detections
    assert rebuilt.bound.time_offset == run.bound.time_offset
    np.testing.assert_allclose(rebuilt.after["rms_m"], run.after["rms_m"], rtol=1e-9)
    assert latency_markdown(rebuilt) == latency_markdown(run)


def test_a_global_shutter_session_does_not_add_it(robot) -> None:
    """A clean continuous session: the readout is tried and not needed; the problem,
    fit and time offset are those the run had without the try."""
    settings = dataclasses.replace(SESSION, n_frames=150, rolling_shutter=None, seed=1)
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    run = calibrate_dataset(sim.dataset)
    assert run.readout is not None and not run.readout.added
    assert run.readout.reason.startswith("not needed")
    assert type(run.problem) is CalibrationProblem
    assert "rolling_shutter" in run.to_mapping()
    assert "readout time not added" in run.readout.message
