"""The self-check: robust vs linear vs held-out fit, one line with the likely cause, --strict."""

from __future__ import annotations

import dataclasses
import importlib
from functools import cache

import numpy as np
import pytest
import yaml

from calibrate.assess.selfcheck import LIMIT_SE, self_check
from calibrate.cli.program import main
from calibrate.output.summary import summary_table
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.layout import Carpet
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

selfcheck_module = importlib.import_module("calibrate.assess.selfcheck")
HAS_KINDS = "false_kind" in SimulationSettings.__dataclass_fields__
#: 20 % false detections: wrong ids where the simulator has them (else its random ones)
FALSE = {"false_positive_rate": 0.2, **({"false_kind": "wrong-id"} if HAS_KINDS else {})}


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def simulation(n_frames: int, seed: int, false: bool = False):  # noqa: ANN201
    robot = kidsize()
    settings = SimulationSettings(n_frames=n_frames, seed=seed, **(FALSE if false else {}))
    return simulate(robot, paper_truth(robot.offsets), settings)


@cache
def run(n_frames: int, seed: int, false: bool = False, moved: tuple | None = None):  # noqa: ANN201
    """A calibrated session; ``moved`` = (marker id, dx, dy): that marker off in the layout only."""
    dataset = simulation(n_frames, seed, false).dataset
    if moved is not None:
        marker_id, dx, dy = moved
        markers = tuple(
            dataclasses.replace(m, x=m.x + dx, y=m.y + dy) if m.id == marker_id else m
            for m in dataset.carpet.markers
        )
        carpet = Carpet(dataset.carpet.dictionary, dataset.carpet.size, markers)
        dataset = dataclasses.replace(dataset, carpet=carpet)
    return calibrate_dataset(dataset)


def truth_x() -> np.ndarray:
    truth = paper_truth(kidsize().offsets)
    return np.array([truth[n] for n in kidsize().offsets])


@pytest.mark.parametrize("n_frames", [40, 300])
def test_a_clean_session_passes(n_frames) -> None:
    r = run(n_frames, 5)
    check = r.selfcheck
    assert check.passed, check.message
    assert check.message.startswith(
        "self-check passed: the linear fit and the held-out fit agree with the robust fit within 3 s.e."
    )
    assert np.abs(check.z_other).max() < 1.5 and np.abs(check.z_held_out).max() < 1.5
    assert check.causes == () and check.failed_offsets == ()
    assert check.message in summary_table(r)
    saved = r.to_mapping()["self_check"]
    assert saved["passed"] is True and saved["message"] == check.message


def test_wrong_id_false_detections_are_left_out_of_the_linear_fit_and_counted() -> None:
    """40 frames, 20 % false detections: least squares over them is pulled away, the robust
    fit is not; the check compares the linear fit without the detections the robust fit
    ignores, so it passes, and its line counts them."""
    r = run(40, 2, false=True)
    check = r.selfcheck
    se = check.standard_errors
    # the full least-squares fit is off the truth, the robust one within 3 s.e.
    assert np.all(np.abs(r.result.x - truth_x()) <= LIMIT_SE * se)
    assert np.any(np.abs(r.linear_result.x - truth_x()) > LIMIT_SE * se)
    assert check.passed, check.message
    assert check.left_out == check.ignored > 100 and check.left_out_misplaced == 0
    assert np.all(np.abs(check.x_other - truth_x()) <= LIMIT_SE * se)
    line = check.message
    assert "\n" not in line
    assert line.startswith(
        f"self-check passed: the linear fit (without the {check.left_out} detections > 15 sigma "
        "off that the robust fit ignores: false detections) and the held-out fit agree"
    ), line
    assert "misplaced" not in line  # wrong ids land on other markers: not read as misplaced
    assert line in summary_table(r).splitlines()
    saved = r.to_mapping()["self_check"]
    assert saved["passed"] is True and saved["left_out_of_the_other_fit"] == check.left_out


def test_without_leaving_out_the_same_detections_fail_the_check_and_are_named(
    monkeypatch,
) -> None:
    """With nothing left out (the share limit at 0) the linear fit keeps the false
    detections, is pulled away, and the line names them as the likely cause."""
    monkeypatch.setattr(selfcheck_module, "MAX_IGNORED_SHARE", 0.0)
    r = run(40, 2, false=True)
    check = self_check(r, holdout=None)
    assert not check.passed and check.left_out == 0
    line = check.message
    assert line.startswith("self-check FAILED: the linear fit (")
    assert "differs from the robust fit by more than 3 s.e.; likely cause: false detections" in line
    assert check.failed_offsets == tuple(
        n for n, z in zip(check.offsets, check.z_other, strict=True) if abs(z) > LIMIT_SE
    )
    assert f"({check.ignored} detections > 15 sigma off that the robust fit ignores)" in line


def test_a_misplaced_marker_far_off_is_left_out_and_named() -> None:
    """Marker 2, near the feet (seen in many frames), 8 cm off in the layout: the robust
    fit ignores its detections, the linear fit is made without them, the line names it."""
    r = run(300, 0, moved=(2, 0.0, 0.08))
    check = r.selfcheck
    assert [m.marker_id for m in check.misplaced.flagged] == [2]
    assert check.passed, check.message
    assert check.left_out_misplaced == check.left_out > 0
    assert "that the robust fit ignores: on the misplaced marker)" in check.message
    assert check.message.endswith(
        "; but a misplaced marker (2 off by 8.0 cm) (see Misplaced markers)"
    )


def test_a_misplaced_marker_that_pulls_the_linear_fit_is_named(monkeypatch) -> None:
    """The same marker with the linear fit over every inlier: it fails naming the marker."""
    monkeypatch.setattr(selfcheck_module, "MAX_IGNORED_SHARE", 0.0)
    check = self_check(run(300, 0, moved=(2, 0.0, 0.08)), holdout=None)
    assert not check.passed, check.message
    assert check.message.endswith("likely cause: a misplaced marker (2 off by 8.0 cm)"), (
        check.message
    )


def test_a_misplaced_marker_is_named_even_when_the_fits_agree() -> None:
    r = run(300, 5, moved=(37, 0.05, 0.0))
    check = r.selfcheck
    assert check.passed
    assert check.message.endswith(
        "; but a misplaced marker (37 off by 5.0 cm) (see Misplaced markers)"
    )


def test_held_out_disagreement_alone_is_too_little_data() -> None:
    r = run(40, 5)
    check = r.selfcheck
    shifted = check.validation.x_train + 5 * check.standard_errors * np.eye(5)[1]
    fake = dataclasses.replace(check.validation, x_train=shifted)
    again = self_check(r, uncertainty=check.uncertainty, validation=fake)
    assert not again.passed and again.failed_offsets == ("torso_pitch",)
    z = abs(again.z_held_out[1])
    assert 4.5 < z < 5.5
    assert again.message.startswith(
        f"self-check FAILED: the held-out fit (torso_pitch {z:.1f} s.e.) differs from the robust fit"
    )
    assert again.message.endswith(
        "likely cause: too little data (40 frames: the fit hangs on a few of them; record more)"
    )


def test_a_least_squares_run_is_checked_against_a_robust_refit() -> None:
    dataset = simulation(40, 2, True).dataset
    paper = calibrate_dataset(dataset, CalibrationSettings(loss="linear"))
    check = self_check(paper, holdout=None)
    assert check.loss == "linear" and check.other_loss == "cauchy" and check.z_held_out is None
    assert not check.passed
    assert check.message.startswith("self-check FAILED: the robust fit (")
    assert "differs from the linear fit" in check.message and "false detections" in check.message


def _simulate(path, *extra: str) -> None:  # noqa: ANN001
    args = ["simulate", "--robot", "kidsize", "--out", str(path), "--frames", "40", "--seed", "2"]
    assert main([*args, *extra]) == 0


def test_strict_exits_2_with_one_line_and_default_exits_0(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    # near ghosts (duplicates a few cm off the marker) pull least squares within 15 sigma
    _simulate(data, "--false-kind", "duplicate", "--false-frac", "0.2")
    capsys.readouterr()
    # default: exit 0, the line in the summary, report.md and calibration.yaml
    assert main(["calibrate", str(data), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr()
    failed = [line for line in out.out.splitlines() if line.startswith("self-check FAILED")]
    assert len(failed) == 1 and "likely cause: false detections" in failed[0]
    assert out.err == ""
    saved = yaml.safe_load((tmp_path / "a" / "calibration.yaml").read_text())
    assert saved["self_check"] == {**saved["self_check"], "passed": False, "message": failed[0]}
    assert f"- [ ] {failed[0]}" in (tmp_path / "a" / "report.md").read_text()
    # --strict: the results are written, then exit 2 with that line on stderr
    assert main(["calibrate", str(data), "--out", str(tmp_path / "b"), "--strict"]) == 2
    out = capsys.readouterr()
    assert out.err.count("\n") == 1
    assert out.err == f"ipmcal calibrate: error: {failed[0]} (--strict)\n"
    assert (tmp_path / "b" / "calibration.yaml").is_file() and (
        tmp_path / "b" / "report.md"
    ).is_file()
    assert (tmp_path / "b" / "calibrated.urdf").is_file()


def test_strict_passes_a_clean_session(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    _simulate(data)
    assert (
        main(["calibrate", str(data), "--out", str(tmp_path / "c"), "--strict", "--no-report"]) == 0
    )
    out = capsys.readouterr()
    assert out.err == "" and "self-check passed" in out.out
    assert "standard errors: " in out.out and "more frames (same sweep, 40 now)" in out.out
