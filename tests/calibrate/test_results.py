"""The result record and calibration.yaml: written from the record without any work, read
back the same (compare's summary and the report's rebuilt run)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibrate.output.summary import summary_table
from calibrate.pipeline import calibrate_dataset, rebuild_run
from calibrate.results import read_calibration, write_results
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.points import CalibrationProblem
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):  # noqa: ANN201
    root = tmp_path_factory.mktemp("results")
    robot = RobotModel.load("kidsize")
    settings = SimulationSettings(n_frames=80, seed=5, false_positive_rate=0.05, false_kind="wrong-id")
    write_dataset(simulate(robot, paper_truth(robot.offsets), settings).dataset, root / "data")
    run = calibrate_dataset(load_dataset(root / "data"))
    return root, run


def test_writing_the_record_solves_and_evaluates_nothing(calibrated, monkeypatch, tmp_path) -> None:
    root, run = calibrated

    def no_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("writing the results evaluated the problem")

    for name in ("residuals", "jacobian", "normal_equations", "cost", "ground_points"):
        monkeypatch.setattr(CalibrationProblem, name, no_work)
    paths = write_results(run, tmp_path / "out", dataset_path=str(root / "data"))
    assert set(paths) == {"calibration", "urdf"}
    assert "self-check" in summary_table(run)
    assert run.to_mapping()["self_check"]["passed"] is run.selfcheck.passed


def test_calibration_yaml_reads_back_as_written(calibrated, tmp_path) -> None:
    root, run = calibrated
    write_results(run, tmp_path / "out", dataset_path=str(root / "data"))
    mapping = run.to_mapping(str(root / "data"))
    saved = read_calibration(tmp_path / "out")
    assert saved.robot == run.bound.robot.tree.name == "kidsize"
    assert saved.offsets_deg == pytest.approx({k: math.degrees(v) for k, v in run.offsets.items()})
    assert saved.standard_errors_deg == pytest.approx(mapping["standard_errors_deg"])
    for name, row in mapping["covariance_deg2"].items():
        assert saved.covariance_deg2[name] == pytest.approx(row), name
    assert saved.calibrated_at.strftime("%Y-%m-%dT%H:%M:%S.%fZ") == run.calibrated_at


def test_the_rebuilt_run_is_the_run(calibrated, tmp_path) -> None:
    root, run = calibrated
    write_results(run, tmp_path / "out", dataset_path=str(root / "data"))
    rebuilt, dataset_path = rebuild_run(tmp_path / "out")
    assert dataset_path == root / "data"
    assert rebuilt.problem.offsets == run.problem.offsets
    np.testing.assert_allclose(rebuilt.result.x, run.result.x, atol=1e-12)
    np.testing.assert_array_equal(rebuilt.problem.inlier, run.problem.inlier)
    assert rebuilt.after == pytest.approx(run.after, rel=1e-9)
    assert rebuilt.before == pytest.approx(run.before, rel=1e-9)
    np.testing.assert_allclose(
        rebuilt.selfcheck.uncertainty.standard_errors,
        run.selfcheck.uncertainty.standard_errors,
        rtol=1e-6,
    )
    again = rebuilt.to_mapping(str(root / "data"))
    first = run.to_mapping(str(root / "data"))
    for key in ("offsets_deg", "outlier_x_deg", "standard_errors_deg"):
        assert again[key] == pytest.approx(first[key]), key
    for key in ("detections_used", "detections_total", "residual", "robot", "estimator"):
        assert again[key] == first[key], key
