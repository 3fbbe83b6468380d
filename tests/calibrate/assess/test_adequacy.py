"""The model-adequacy check: structure left in the residuals fails the self-check and
names the parameter the model lacks; a model that fits leaves none."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from calibrate.assess.adequacy import LIMIT_SE, Pattern, model_adequacy
from calibrate.output.report import report_analysis, report_markdown
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

DEG = math.pi / 180
PAPER = CalibrationSettings(model="paper")


def session(extra: dict[str, float], *, seed: int, frames: int = 200, camera=None):  # noqa: ANN001, ANN201
    """A carpet session with the paper's truth plus ``extra`` true offsets, seen through
    ``camera`` (default: the dataset's own)."""
    base = RobotModel.load("kidsize")
    true_robot = RobotModel(base.config, offsets=(*base.offsets, *extra))
    truth = {**paper_truth(base.offsets), **extra}
    return simulate(true_robot, truth, SimulationSettings(n_frames=frames, seed=seed), camera=camera)


def report_text(run) -> str:  # noqa: ANN001
    return report_markdown(run, report_analysis(run), {})


@pytest.fixture(scope="module")
def mount_yaw():  # noqa: ANN201
    return session({"camera_yaw": 0.4 * DEG}, seed=11)


def test_a_missing_mount_yaw_fails_the_self_check_and_is_named(mount_yaw) -> None:
    run = calibrate_dataset(mount_yaw.dataset, PAPER)
    check = run.selfcheck
    assert check.misfit and not check.passed
    found = {p.name for p in check.adequacy.found}
    assert found & {"neck pitch u", "neck pitch v"}, check.adequacy.message
    assert "the model does not fit the data" in check.message
    assert "mount yaw" in check.message and "too little data" not in check.message
    saved = run.to_mapping()["self_check"]["model_adequacy"]
    assert saved["adequate"] is False and saved["patterns"]["neck pitch u"]["unit"] == "px"
    text = report_text(run)
    assert "- [ ] structure left in the residuals" in text


def test_the_model_chosen_on_the_data_leaves_no_structure(mount_yaw) -> None:
    run = calibrate_dataset(mount_yaw.dataset)
    assert "camera_yaw" in run.offsets
    assert run.selfcheck.adequacy.adequate and not run.selfcheck.misfit
    assert "- [x] model adequacy: no structure left" in report_text(run)


@pytest.mark.parametrize("seed", [3, 8])
def test_a_clean_session_raises_no_alarm(seed: int) -> None:
    run = calibrate_dataset(session({}, seed=seed, frames=150).dataset, PAPER)
    adequacy = run.selfcheck.adequacy
    assert adequacy.adequate, adequacy.message
    assert all(p.z < LIMIT_SE for p in adequacy.patterns)


def test_a_focal_length_off_shows_in_the_residuals() -> None:
    """The true camera's focal length 3 % longer than the dataset's: the offsets cannot
    take it; the check points at the intrinsics, not at the amount of data."""
    nominal = default_camera()
    matrix = nominal.camera_matrix.copy()
    matrix[0, 0] *= 1.03
    matrix[1, 1] *= 1.03
    true_camera = dataclasses.replace(nominal, camera_matrix=matrix)
    sim = session({}, seed=5, camera=true_camera)
    dataset = dataclasses.replace(sim.dataset, camera=nominal)
    run = calibrate_dataset(dataset, PAPER)
    adequacy = run.selfcheck.adequacy
    assert not adequacy.adequate
    likely = " ".join(p.likely for p in adequacy.found)
    assert "focal length" in likely, adequacy.message
    assert "too little data" not in run.selfcheck.message


def test_a_pattern_needs_both_its_significance_and_its_size() -> None:
    small = Pattern("shift u", 0.1, 0.001, "px", "principal point")
    noisy = Pattern("shift u", 2.0, 1.0, "px", "principal point")
    big = Pattern("distance", 1.0, 0.1, "cm", "height")
    assert not small.found and not noisy.found and big.found
    assert math.isinf(Pattern("x", 1.0, 0.0, "px", "y").z)


def test_the_check_is_the_same_on_the_fit_and_reports_every_pattern(mount_yaw) -> None:
    run = calibrate_dataset(mount_yaw.dataset, PAPER)
    again = model_adequacy(run)
    assert [p.name for p in again.patterns] == [p.name for p in run.selfcheck.adequacy.patterns]
    assert {"radial", "shift u", "shift v", "neck pitch u", "neck pitch v", "distance"} <= {
        p.name for p in again.patterns
    }
    effects = np.array([p.effect for p in again.patterns])
    assert np.all(np.isfinite(effects))
