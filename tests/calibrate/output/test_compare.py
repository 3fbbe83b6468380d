"""``ipmcal compare``: changes in degrees and combined s.e., the flag, the history, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from calibrate.output.compare import (
    CompareError,
    compare_calibrations,
    history_table,
    joint_change,
    offset_changes,
)
from calibrate.pipeline import calibrate_dataset
from calibrate.results import calibration_from_mapping
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

OFFSETS = ("torso_roll", "neck_yaw")


def mapping(values: dict, se: dict, robot: str = "kidsize", at: str | None = None) -> dict:
    out = {
        "format": "ipm-calibration-offsets",
        "version": 1,
        "offsets_deg": values,
        "standard_errors_deg": se,
        "robot": robot,
    }
    if at is not None:
        out["calibrated_at"] = at
    return out


def write(path, content: dict):  # noqa: ANN001, ANN201
    path.mkdir(parents=True, exist_ok=True)
    (path / "calibration.yaml").write_text(yaml.safe_dump(content, sort_keys=False))
    return path


def test_change_in_combined_standard_errors() -> None:
    old = calibration_from_mapping(mapping({"a": 1.0, "b": 2.0}, {"a": 0.03, "b": 0.01}), "old")
    new = calibration_from_mapping(mapping({"a": 1.1, "b": 2.02}, {"a": 0.04, "b": 0.01}), "new")
    a, b = offset_changes(old, new)
    assert a.change == pytest.approx(0.1) and a.combined_se == pytest.approx(0.05)
    assert a.change_se == pytest.approx(2.0) and not a.flagged
    assert b.change_se == pytest.approx(0.02 / math.hypot(0.01, 0.01)) and not b.flagged
    assert [c.flagged for c in offset_changes(old, new, limit=1.0)] == [True, True]


def test_flag_limit_and_undetermined() -> None:
    old = calibration_from_mapping(mapping({"a": 0.0, "b": 0.0}, {"a": 0.01, "b": "inf"}), "o")
    new = calibration_from_mapping(mapping({"a": 0.05, "b": 3.0}, {"a": 0.01, "b": 0.01}), "n")
    a, b = offset_changes(old, new, limit=3.0)
    assert a.change_se == pytest.approx(0.05 / math.hypot(0.01, 0.01)) and a.flagged
    assert math.isinf(b.combined_se) and b.change_se == 0.0 and not b.flagged


def test_history_in_time_order_and_baseline() -> None:
    se = {"a": 0.01}
    c = [
        calibration_from_mapping(mapping({"a": 0.5}, se, at="2026-03-01T10:00:00Z"), "march"),
        calibration_from_mapping(mapping({"a": 0.0}, se, at="2026-01-01T10:00:00Z"), "jan"),
        calibration_from_mapping(mapping({"a": 0.01}, se, at="2026-02-01T10:00:00+00:00"), "feb"),
    ]
    history = compare_calibrations(c)
    assert [x.source for x in history.calibrations] == ["jan", "feb", "march"]
    assert [(s.old, s.new) for s in history.steps] == [(0, 1), (1, 2)]
    assert [bool(s.flagged) for s in history.steps] == [False, True]
    assert "camera knocked?" in history.verdict and "[2] to [3]" in history.verdict
    base = compare_calibrations(c, baseline=True)
    assert [(s.old, s.new) for s in base.steps] == [(0, 1), (0, 2)]
    # without times: the order given
    untimed = [calibration_from_mapping(mapping({"a": v}, se), n) for v, n in ((0, "x"), (1, "y"))]
    assert [x.source for x in compare_calibrations(untimed).calibrations] == ["x", "y"]


@pytest.mark.parametrize(
    "second, message",
    [
        (mapping({"torso_roll": 1.0, "neck_yaw": 1.0}, {"torso_roll": 0.01, "neck_yaw": 0.01},
                 robot="op3"), "robot 'op3'"),
        (mapping({"torso_roll": 1.0}, {"torso_roll": 0.01}), "only there: ['neck_yaw']"),
        ({"format": "ipm-calibration-offsets", "version": 1, "offsets_deg": {"torso_roll": 1.0,
          "neck_yaw": 1.0}}, "no key 'standard_errors_deg'"),
        (mapping({"torso_roll": 1.0, "neck_yaw": 1.0}, {"torso_roll": 0.01}), "no value for"),
        (mapping({"torso_roll": 1.0, "neck_yaw": "x"}, {"torso_roll": 0.01, "neck_yaw": 0.1}),
         "offsets_deg.neck_yaw' must be a finite number"),
        (mapping({"torso_roll": 1.0, "neck_yaw": 1.0}, {"torso_roll": 0.01, "neck_yaw": 0.1},
                 at="yesterday"), "calibrated_at' must be an ISO 8601 time"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, second, message) -> None:
    first = write(
        tmp_path / "a", mapping({"torso_roll": 1.0, "neck_yaw": 1.0}, dict.fromkeys(OFFSETS, 0.01))
    )
    other = write(tmp_path / "b", second)
    assert main(["compare", str(first), str(other)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert err.startswith("ipmcal compare: error: ")


def test_missing_inputs_exit_2(tmp_path, capsys) -> None:
    first = write(tmp_path / "a", mapping({"a": 1.0}, {"a": 0.01}))
    (tmp_path / "empty").mkdir()
    assert main(["compare", str(first), str(tmp_path / "nope")]) == 2
    assert "nope: no such file or directory" in capsys.readouterr().err
    assert main(["compare", str(first), str(tmp_path / "empty")]) == 2
    assert "no calibration.yaml in this directory" in capsys.readouterr().err
    assert main(["compare", str(first)]) == 2
    assert "needs two calibrations" in capsys.readouterr().err


def test_cli_json_plot_and_fail_on_change(tmp_path, capsys) -> None:
    se = dict.fromkeys(OFFSETS, 0.01)
    a = write(
        tmp_path / "a", mapping({"torso_roll": 7.0, "neck_yaw": 1.4}, se, at="2026-01-01T00:00:00Z")
    )
    b = write(
        tmp_path / "b", mapping({"torso_roll": 7.0, "neck_yaw": 1.7}, se, at="2026-02-01T00:00:00Z")
    )
    plot = tmp_path / "drift.png"
    assert (
        main(["compare", str(b), str(a / "calibration.yaml"), "--json", "--plot", str(plot)]) == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert result["changed"] is True and result["steps"][0]["flagged"] == ["neck_yaw"]
    change = result["steps"][0]["changes"]["neck_yaw"]
    assert change["change_deg"] == pytest.approx(0.3)
    assert change["change_se"] == pytest.approx(0.3 / math.hypot(0.01, 0.01))
    assert result["calibrations"][0]["source"].endswith("a/calibration.yaml")  # time order
    assert plot.read_bytes()[:4] == b"\x89PNG"
    assert main(["compare", str(a), str(b), "--fail-on-change"]) == 1
    text = capsys.readouterr().out
    assert "CHANGED: camera knocked?" in text and "neck_yaw" in text
    assert main(["compare", str(a), str(a), "--fail-on-change"]) == 0
    # the plot never replaces an input
    assert main(["compare", str(a), str(b), "--plot", str(a / "calibration.yaml")]) == 2
    assert "is an input" in capsys.readouterr().err


def _calibrated(robot: RobotModel, truth: dict, seed: int):  # noqa: ANN202
    sim = simulate(robot, truth, SimulationSettings(n_frames=120, seed=seed))
    run = calibrate_dataset(sim.dataset)
    return calibration_from_mapping(run.to_mapping(), f"seed {seed}")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_simulated_knock_flagged_fresh_noise_not(seed) -> None:
    """Two short sessions of the kidsize robot: unchanged -> no flag; 0.3 deg knock -> flagged.

    The 20-seed measurement at 400 frames is tools/compare_seeds.py (docs/compare.md).
    """
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    first = _calibrated(robot, truth, 100 + 2 * seed)
    second = _calibrated(robot, truth, 101 + 2 * seed)
    assert not any(c.flagged for c in offset_changes(first, second))
    knocked = robot.offsets[(2 * seed) % len(robot.offsets)]
    moved = dict(truth, **{knocked: truth[knocked] + math.radians(0.3)})
    changes = offset_changes(first, _calibrated(robot, moved, 101 + 2 * seed))
    assert [c.offset for c in changes if c.flagged] == [knocked]


def _with_covariance(values: dict, covariance: np.ndarray, source: str):  # noqa: ANN202
    names = list(values)
    content = mapping(values, {n: float(np.sqrt(covariance[i, i])) for i, n in enumerate(names)})
    content["covariance_deg2"] = {
        a: {b: float(covariance[i, j]) for j, b in enumerate(names)} for i, a in enumerate(names)
    }
    return calibration_from_mapping(content, source)


def test_one_offset_a_little_beyond_3_se_is_within_noise_jointly() -> None:
    """Five offsets, one 3.5 combined s.e. off: D^2 12.25 < 18.2 (p 0.27 %), not flagged,
    and the table says so; 10 s.e. is flagged naming that offset alone."""
    names = [f"o{k}" for k in range(5)]
    zero = dict.fromkeys(names, 0.0)
    se = dict.fromkeys(names, 0.01 / math.sqrt(2))  # combined s.e. 0.01
    old = calibration_from_mapping(mapping(zero, se), "old")
    new = calibration_from_mapping(mapping({**zero, "o2": 0.035}, se), "new")
    joint = joint_change(old, new)
    assert joint.dof == 5 and joint.distance2 == pytest.approx(12.25)
    assert joint.threshold == pytest.approx(18.2, abs=0.05) and not joint.changed
    assert not joint.correlations  # no covariance_deg2: the diagonal, and it says so
    changes = offset_changes(old, new)
    assert changes[2].exceeds and not any(c.flagged for c in changes)
    history = compare_calibrations([old, new])
    text = history_table(history)
    assert "within noise jointly" in text and "without correlations" in text
    assert not history.changed
    knocked = calibration_from_mapping(mapping({**zero, "o2": 0.1}, se), "knocked")
    assert [c.offset for c in offset_changes(old, knocked) if c.flagged] == ["o2"]


def test_correlations_decide_the_joint_test() -> None:
    """Two offsets correlated 0.95: both 3 s.e. up (as their errors go) is noise; one up
    and one down by 3 s.e. is not, and none beyond 3 s.e. alone names the largest."""
    cov = 0.5e-4 * np.array([[1.0, 0.95], [0.95, 1.0]])  # each file; combined s.e. 0.01
    old = _with_covariance({"a": 0.0, "b": 0.0}, cov, "old")
    along = _with_covariance({"a": 0.03, "b": 0.03}, cov, "along")
    across = _with_covariance({"a": 0.0299, "b": -0.03}, cov, "across")
    assert joint_change(old, along).correlations and not joint_change(old, along).changed
    joint = joint_change(old, across)
    assert joint.changed and joint.distance2 > 300
    assert [c.offset for c in offset_changes(old, across) if c.flagged] == ["b"]


@pytest.mark.parametrize("k", [5, 8])
def test_false_alarm_rate_is_the_3_sigma_rate_whatever_the_number_of_offsets(k) -> None:
    """Changes drawn from the combined covariance (a random correlated one): the joint
    test flags 0.27 % of them; a per-offset 3 s.e. test would flag 1.3 % (5) or 2.1 % (8)."""
    rng = np.random.default_rng(k)
    root = rng.normal(size=(k, k)) + 2 * np.eye(k)
    cov = 1e-4 * root @ root.T  # each file's
    names = [f"o{i}" for i in range(k)]
    old = _with_covariance(dict.fromkeys(names, 0.0), cov, "old")
    draws = rng.multivariate_normal(np.zeros(k), 2 * cov, size=4000)
    flagged = per_offset = 0
    for d in draws:
        new = _with_covariance(dict(zip(names, d, strict=True)), cov, "new")
        flagged += joint_change(old, new).changed
        per_offset += any(c.exceeds for c in offset_changes(old, new))
    assert flagged <= 30  # 0.27 %: 10.8 expected of 4000 (P(> 30) ~ 1e-6)
    assert per_offset >= 35  # 1.3 % / 2.1 %: 52 / 84 expected


def test_bad_covariance_is_one_line(tmp_path, capsys) -> None:
    first = write(tmp_path / "a", mapping({"a": 1.0, "b": 1.0}, {"a": 0.01, "b": 0.01}))
    bad = mapping({"a": 1.0, "b": 1.0}, {"a": 0.01, "b": 0.01})
    bad["covariance_deg2"] = {"a": {"a": 1e-4, "b": 0.0}, "b": {"a": 0.0, "b": "x"}}
    other = write(tmp_path / "b", bad)
    assert main(["compare", str(first), str(other)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "key 'covariance_deg2.b.b' must be a finite number" in err


def test_calibrate_writes_what_compare_needs(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "--out", str(data), "--frames", "60", "--seed", "4"]) == 0
    out = tmp_path / "calib"
    assert main(["calibrate", str(data), "--out", str(out), "--no-report"]) == 0
    saved = yaml.safe_load((out / "calibration.yaml").read_text())
    assert saved["robot"] == "kidsize"
    assert set(saved["standard_errors_deg"]) == set(saved["offsets_deg"])
    assert all(0 < v < 1 for v in saved["standard_errors_deg"].values())
    assert str(saved["calibrated_at"]).endswith("Z")
    covariance = saved["covariance_deg2"]  # the joint test's correlations
    for name, se in saved["standard_errors_deg"].items():
        assert covariance[name][name] == pytest.approx(se**2, rel=1e-9)
        assert all(abs(v) <= se * saved["standard_errors_deg"][o] * 1.000001
                   for o, v in covariance[name].items())  # fmt: skip
    capsys.readouterr()
    assert main(["compare", str(out), str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["changed"] is False and result["robot"] == "kidsize"
    assert result["steps"][0]["joint"]["correlations"] is True


def test_compare_error_is_a_calibration_error() -> None:
    from calibrate.exceptions import CalibrationError

    assert issubclass(CompareError, CalibrationError)
