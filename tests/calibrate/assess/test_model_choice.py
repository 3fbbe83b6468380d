"""The model chosen on the data: a candidate beyond the offset set joins when the data
determines it and needs it, is left out otherwise, and the run says which and why."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from calibrate.exceptions import CalibrationError
from calibrate.output.summary import summary_table
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel
from robot_description.urdf import bundled_path
from tests.conftest import EXAMPLES

DEG = math.pi / 180


def session(extra: dict[str, float], *, frames: int = 300, seed: int = 2, robot=None, config=None):  # noqa: ANN001, ANN201
    """A carpet session of the robot with the paper's truth plus ``extra`` true offsets."""
    base = RobotModel.load(robot or "kidsize", config)
    true_robot = RobotModel(base.config, offsets=(*base.offsets, *extra))
    truth = {**paper_truth(base.offsets), **extra}
    settings = SimulationSettings(n_frames=frames, seed=seed)
    cameras = None
    if base.config.multi_camera:  # every camera records
        cameras = {name: default_camera() for name in base.camera_names}
    sim = simulate(
        true_robot, truth, settings, robot_reference=str(robot or "kidsize"),
        robot_config_reference=None if config is None else str(config), cameras=cameras,
    )  # fmt: skip
    return sim, truth


def worst_error_deg(run, truth) -> float:  # noqa: ANN001
    return max(abs(math.degrees(v - truth[k])) for k, v in run.offsets.items() if k in truth)


def test_a_mount_yaw_joins_the_model_and_is_found() -> None:
    sim, truth = session({"camera_yaw": 0.4 * DEG})
    run = calibrate_dataset(sim.dataset)
    choice = run.model_choice
    assert [c.parameters for c in choice.added] == [("camera_yaw",)]
    assert "camera_yaw" in run.offsets and worst_error_deg(run, truth) < 0.03
    se = dict(zip(run.problem.offsets, run.selfcheck.uncertainty.standard_errors, strict=True))
    assert abs(run.offsets["camera_yaw"] - truth["camera_yaw"]) < 3 * se["camera_yaw"]
    text = summary_table(run)
    assert "model: the mount's yaw (camera_yaw) added" in text
    assert "camera_pitch) not added: not determinable" in text  # the neck pitch's copy
    saved = run.to_mapping()["model"]
    assert saved["added"] == [["camera_yaw"]] and saved["decisions"]
    # the paper's five cannot hold the mount yaw: they are pulled away by it
    paper = calibrate_dataset(sim.dataset, CalibrationSettings(model="paper"))
    assert paper.model_choice is None and worst_error_deg(paper, truth) > 0.1


def test_a_clean_session_keeps_the_paper_five() -> None:
    sim, truth = session({}, seed=3)
    run = calibrate_dataset(sim.dataset)
    assert run.model_choice.added == ()
    assert tuple(run.offsets) == tuple(truth)
    yaw = next(d for d in run.model_choice.decisions if "camera_yaw" in d.candidate.parameters)
    assert not yaw.added and yaw.reason.startswith("not needed") and yaw.p_value > 1e-4


def test_a_listed_or_held_set_and_the_paper_choose_nothing(tmp_path) -> None:
    sim, _ = session({"camera_yaw": 0.4 * DEG}, frames=120)
    listed = calibrate_dataset(
        sim.dataset,
        CalibrationSettings(offsets=("torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw")),
    )
    assert listed.model_choice is None
    paper = calibrate_dataset(sim.dataset, CalibrationSettings(paper=True))
    assert paper.model_choice is None
    with pytest.raises(CalibrationError, match="--model auto"):
        calibrate_dataset(sim.dataset, CalibrationSettings(paper=True, model="auto"))
    with pytest.raises(CalibrationError, match="--model: expected one of auto, paper"):
        calibrate_dataset(sim.dataset, CalibrationSettings(model="five"))
    # a robot config that lists its offsets: the user's set
    bundled = Path(bundled_path("kidsize")).with_suffix(".yaml")
    config = tmp_path / "kidsize.yaml"
    config.write_text(
        bundled.read_text().replace("urdf: kidsize.urdf", f"urdf: {bundled.with_suffix('.urdf')}")
        + "offsets: [torso_roll, torso_pitch, neck_roll, neck_pitch, neck_yaw]\n"
    )
    assert calibrate_dataset(sim.dataset, CalibrationSettings(config=config)).model_choice is None
    held = calibrate_dataset(sim.dataset, CalibrationSettings(fixed={"torso_roll": 7 * DEG}))
    assert held.model_choice is None


def test_the_first_cameras_mount_yaw_on_a_two_camera_robot() -> None:
    urdf, config = EXAMPLES / "kidsize_two_cameras.urdf", EXAMPLES / "kidsize_two_cameras.yaml"
    sim, truth = session(
        {"top/camera_yaw": 0.4 * DEG}, frames=200, robot=urdf, config=config
    )
    run = calibrate_dataset(sim.dataset)
    assert [c.parameters for c in run.model_choice.added] == [("top/camera_yaw",)]
    assert worst_error_deg(run, truth) < 0.05


def test_the_score_screen_agrees_with_the_refit() -> None:
    """The score test at the five-offset fit (no refit) against the refit with the
    candidate: its one-step estimate and s.e. near the refit's, its statistic near Wald."""
    from calibrate.assess.uncertainty import reported_uncertainty, score_test
    from calibrate.pipeline import _extended_by_offsets
    from calibrate.solve.candidates import Candidate
    from calibrate.solve.solvers import solve

    sim, truth = session({"camera_yaw": 0.3 * DEG}, frames=150, seed=6)
    paper = calibrate_dataset(sim.dataset, CalibrationSettings(model="paper"))
    problem = _extended_by_offsets(paper.fit_problem or paper.problem, Candidate("yaw", ("camera_yaw",)))
    start = np.r_[paper.result.x, 0.0]
    screen = score_test(problem, start, [5], loss=paper.result.loss, scale=paper.result.f_scale)
    fit = solve(problem, "lm", x0=start, loss=paper.result.loss, f_scale=paper.result.f_scale)
    refit = reported_uncertainty(problem, fit.x, loss=fit.loss, scale=fit.f_scale)
    se = math.sqrt(refit.covariance[5, 5])
    assert abs(screen.estimate[0] - fit.x[5]) < 0.2 * se
    assert 0.7 < screen.standard_errors[0] / se < 1.3
    assert 0.5 < screen.statistic / (fit.x[5] / se) ** 2 < 2.0
    assert abs(fit.x[5] - truth["camera_yaw"]) < 3 * se
