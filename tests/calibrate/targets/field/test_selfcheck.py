"""The field run's self-check (calibrate/targets/field/selfcheck.py): robust vs linear vs held-out fit,
one line with the likely cause, in the summary, report.md and calibration.yaml; --strict."""

from __future__ import annotations

import dataclasses
import importlib
import math
from functools import cache

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.field.defaults import FIELD_LEAN_DEG
from calibrate.targets.field.model import load_field
from calibrate.targets.field.run import calibrate_field, summary_table
from calibrate.targets.field.selfcheck import field_self_check
from calibrate.targets.field.session import FieldSession, LinePoints
from calibrate.targets.field.simulate import FieldSimulationOptions, simulate_field
from calibrate.targets.field.solve import FieldSettings
from robot_description.model import RobotModel

field_selfcheck = importlib.import_module("calibrate.targets.field.selfcheck")
#: where the field's run takes its self-check from
field_run = importlib.import_module("calibrate.targets.field.run")
PLACEMENT_ERROR = (0.03, -0.02, math.radians(2.5))


@cache
def simulation(frames: int, seed: int):  # noqa: ANN201
    robot = RobotModel.load("kidsize")
    settings = SimulationSettings(n_frames=frames, seed=seed, lean_sweep_deg=FIELD_LEAN_DEG)
    field = load_field("kidsize")
    return simulate_field(
        robot, paper_truth(robot.offsets), field, settings,
        FieldSimulationOptions(placement_error=PLACEMENT_ERROR),
    )  # fmt: skip


@cache
def run(frames: int, seed: int, false_share: float = 0.0):  # noqa: ANN201
    """A leaning session calibrated; ``false_share``: that many false line points added
    (per point of the session, at uniform random pixels of random frames)."""
    sim = simulation(frames, seed)
    points = sim.points
    if false_share:
        rng = np.random.default_rng(seed)
        n = int(false_share * len(points))
        camera = sim.dataset.camera
        frame_ids = points.frame_ids[rng.choice(len(points), n)]
        pixels = rng.uniform((0, 0), (camera.width - 1, camera.height - 1), (n, 2))
        points = LinePoints(
            np.r_[points.frame_ids, frame_ids],
            np.r_[points.pixels, pixels],
            np.r_[points.kinds, np.full(n, "line")].astype("<U4"),
        )
    return calibrate_field(FieldSession(sim.dataset, load_field("kidsize"), points))


def test_a_clean_leaning_session_passes() -> None:
    r = run(100, 1)
    check = r.selfcheck
    assert check.passed and check.causes == (), check.message
    # the field's heavy tail (ground noise grows with range squared): a few % beyond 5 sigma
    assert 0 < check.left_out == check.ignored < 0.08 * r.problem.n_detections
    assert check.message.startswith(
        f"self-check passed: the linear fit (without the {check.left_out} line points > 5 sigma "
        "off that the robust fit ignores) and the held-out fit agree with the robust fit within "
        "3 s.e. (largest: "
    )
    assert check.offsets == r.problem.offsets and "place_yaw" in check.offsets
    assert check.held_out_frames == 20  # every 5th of 20 blocks of the 100 frames
    assert np.abs(check.z_linear).max() < 3 and np.abs(check.z_held_out).max() < 3
    assert check.message in summary_table(r).splitlines()
    saved = r.to_mapping()["self_check"]
    assert saved["passed"] is True and saved["message"] == check.message
    assert set(saved["held_out_minus_fit_se"]) == set(r.problem.offsets)


def test_false_line_points_far_off_are_left_out_of_the_linear_fit_and_counted() -> None:
    """30 % false line points at random pixels: the robust fit stays within 0.05 deg of the
    truth, the far ones (> 5 sigma) are left out of the linear fit, the nearer ones lie on
    both sides of the lines and move it within its spread: the check passes, counting them.
    (On 60-frame sessions 1 seed of 3 fails instead, naming false line points: docs/field.md.)"""
    r = run(100, 1, 0.3)
    truth = simulation(100, 1).truth
    errors = [abs(math.degrees(r.offsets[n] - truth[n])) for n in truth]
    assert max(errors) < 0.05, errors
    check = r.selfcheck
    assert check.passed, check.message
    clean = run(100, 1).selfcheck
    assert check.left_out == check.ignored > clean.left_out + 500
    assert check.message.startswith(
        f"self-check passed: the linear fit (without the {check.left_out} line points > 5 sigma "
        "off that the robust fit ignores) and the held-out fit agree"
    )


def test_held_out_disagreement_alone_is_too_little_data() -> None:
    r = run(100, 1)
    k = r.problem.offsets.index("torso_pitch")
    shifted = r.x + 5 * r.uncertainty.standard_errors * np.eye(len(r.x))[k]
    check = field_self_check(r, held_out_x=shifted)
    assert not check.passed and check.failed_offsets == ("torso_pitch",)
    assert check.z_held_out[k] == pytest.approx(5.0)
    assert check.message.startswith(
        "self-check FAILED: the held-out fit (torso_pitch 5.0 s.e.) differs from the robust fit "
        "by more than 3 s.e.; likely cause: too little data ("
    )


def test_strict_on_a_field_dataset(tmp_path, capsys, monkeypatch) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "--target", "field", "--frames", "40", "--seed", "2",
                 "--out", str(data)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["calibrate", str(data), "--out", str(tmp_path / "a"), "--strict"]) == 0
    out = capsys.readouterr()
    passed = [line for line in out.out.splitlines() if line.startswith("self-check passed")]
    assert out.err == "" and len(passed) == 1
    saved = yaml.safe_load((tmp_path / "a" / "calibration.yaml").read_text())
    assert saved["self_check"]["passed"] is True and saved["self_check"]["message"] == passed[0]
    assert f"- [x] {passed[0]}" in (tmp_path / "a" / "report.md").read_text()
    # a failing check (a limit no fit meets): written, then exit 2 with the one line on stderr
    original = field_selfcheck.field_self_check
    monkeypatch.setattr(
        field_run, "field_self_check", lambda r, **kw: original(r, limit=1e-6, **kw)
    )
    assert main(["calibrate", str(data), "--out", str(tmp_path / "b"), "--strict",
                 "--no-report"]) == 2  # fmt: skip
    out = capsys.readouterr()
    failed = [line for line in out.out.splitlines() if line.startswith("self-check FAILED")]
    assert len(failed) == 1 and out.err == f"ipmcal calibrate: error: {failed[0]} (--strict)\n"
    assert (tmp_path / "b" / "calibration.yaml").is_file()
    assert (tmp_path / "b" / "calibrated.urdf").is_file()


def test_with_the_off_the_lines_warning_the_likely_cause_is_wrong_lines() -> None:
    r = run(100, 1)
    warned = dataclasses.replace(
        r, notes=(f"{field_selfcheck.OFF_THE_LINES}: median distance 9 cm after the fit",)
    )
    k = r.problem.offsets.index("neck_yaw")
    shifted = r.x + 4 * r.uncertainty.standard_errors * np.eye(len(r.x))[k]
    check = field_self_check(warned, held_out_x=shifted)
    assert not check.passed and check.off_the_lines
    assert check.causes[0].startswith("wrong lines (median distance ")
    assert "likely cause: wrong lines (" in check.message


def test_a_least_squares_run_is_checked_against_a_robust_refit() -> None:
    sim = simulation(100, 1)
    r = calibrate_field(FieldSession(sim.dataset, load_field("kidsize"), sim.points), FieldSettings(loss="linear"))
    check = r.selfcheck
    assert r.loss == "linear" and check.loss == "linear"
    assert check.passed, check.message
    assert check.message.startswith(
        "self-check passed: the robust fit and the held-out fit agree with the linear fit"
    )
    assert set(check.to_mapping()["cauchy_minus_fit_se"]) == set(r.problem.offsets)
