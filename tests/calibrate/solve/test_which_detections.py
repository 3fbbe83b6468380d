"""The default robust fit uses every detection with a ground point; its s.e. the same ones.

The paper's 2-sigma rule runs at the solution for the statistics, figures and
the least-squares cross-check; ``rule_in_fit=True`` (``--rule-in-fit``) is the
robust fit on the rule's inliers (docs/calibration.md, "Which detections";
docs/report.md for the measurements).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibrate.assess.selfcheck import run_loss, run_uncertainty
from calibrate.assess.uncertainty import offset_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel


@pytest.fixture(scope="module")
def sim():  # noqa: ANN201
    robot = RobotModel.load("kidsize")
    settings = SimulationSettings(n_frames=120, seed=3, false_positive_rate=0.1, false_kind="mix")
    return simulate(robot, paper_truth(robot.offsets), settings)


def test_default_fits_every_detection_and_reports_its_se(sim) -> None:  # noqa: ANN001
    run = calibrate_dataset(sim.dataset)
    fitted, shown = run.fitted, run.problem
    total = len(sim.dataset.detections)
    assert fitted is run.fit_problem and not run.rule_in_fit
    assert fitted.n_detections == total - int(fitted.no_ground.sum())
    assert shown.n_removed > 0 and shown.n_detections < fitted.n_detections
    assert shown.rule.passes is None and fitted.rule.passes == 0
    # the offsets are the fit over every detection (refit from them: nothing moves)
    loss, scale = run_loss(run)
    assert loss == "cauchy"
    se = run_uncertainty(run).standard_errors
    np.testing.assert_allclose(
        se, offset_uncertainty(fitted, run.result.x, loss=loss, scale=scale).standard_errors
    )
    saved = run.to_mapping()
    assert saved["outlier_rule"]["in_fit"] is False
    assert saved["detections_fitted"] == fitted.n_detections
    assert saved["detections_used"] == shown.n_detections
    assert saved["standard_errors_cluster_block_s"] == 0.0
    np.testing.assert_allclose(
        [saved["standard_errors_deg"][k] for k in shown.offsets], np.degrees(se)
    )
    assert f"{fitted.n_detections} fitted of {total}" in run.detections_text
    # the least-squares cross-check stays on the rule's inliers (it has no other protection)
    x_truth = np.array([sim.truth[k] for k in shown.offsets])
    assert np.all(np.abs(run.result.x - x_truth) <= 3.5 * se)

    before = calibrate_dataset(sim.dataset, CalibrationSettings(rule_in_fit=True))
    assert before.rule_in_fit and before.fitted is before.problem
    assert before.to_mapping()["outlier_rule"]["in_fit"] is True
    assert before.problem.n_detections == shown.n_detections
    assert np.any(np.abs(before.result.x - run.result.x) > math.radians(1e-4))


def test_least_squares_and_paper_fit_the_rules_inliers(sim) -> None:  # noqa: ANN001
    linear = calibrate_dataset(sim.dataset, CalibrationSettings(loss="linear"))
    assert linear.fitted is linear.problem and linear.rule_in_fit
    paper = calibrate_dataset(sim.dataset, CalibrationSettings(paper=True))
    assert paper.rule_in_fit and paper.problem.rule.passes == 1
    with pytest.raises(CalibrationError, match="rule_in_fit False"):
        calibrate_dataset(sim.dataset, CalibrationSettings(paper=True, rule_in_fit=False))
