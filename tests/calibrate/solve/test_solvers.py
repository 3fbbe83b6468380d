"""The default estimator: robust with its scale from the data, a global stage, --paper.

Sessions of the bundled kidsize robot at ~60k detections (1600 frames) with
each kind of false detection the simulator makes, short sweeps, large
offsets and random starts. "Held-out RMS ratio": the held-out validation of
the report (every 5th marker left out of the refit), its RMS over the RMS of
the very same held-out detections at the true offsets.

The statistical error of an offset at 60k detections is up to ~0.01 deg
(torso_pitch, the least determined; per-frame encoder and IMU noise) and at
40 frames up to ~0.08 deg: the seeds are ones where the truth is reachable
within the tolerances, and each accuracy test also compares the fit with the
same estimator on the real detections alone (what the data allow).
"""

from __future__ import annotations

import dataclasses
import json
import math
from functools import cache

import numpy as np
import pytest
import yaml
from scipy.optimize import minimize

from calibrate.assess.validation import held_out_mask
from calibrate.cli.program import main
from calibrate.exceptions import CalibrationError
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.results import CalibrationRun
from calibrate.session.binding import bind
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth, random_truth
from calibrate.simulation.writer import write_simulation
from calibrate.solve.outliers import OutlierRule, remove_outliers
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import TUNING, _Groups, data_scale, global_start, noise_sigma, solve
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

DEG = math.pi / 180
KINDS = ("wrong-id", "random", "duplicate", "mix")


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def session(
    kind: str = "random",
    rate: float = 0.0,
    frames: int = 1600,
    seed: int = 1,
    truth_deg: tuple[float, ...] | None = None,
):
    robot = kidsize()
    if truth_deg is None:
        truth = paper_truth(robot.offsets)
    else:
        truth = {n: v * DEG for n, v in zip(robot.offsets, truth_deg, strict=True)}
    settings = SimulationSettings(
        n_frames=frames, seed=seed, false_kind=kind, false_positive_rate=rate
    )
    return simulate(robot, truth, settings)


def x_of(truth: dict[str, float]) -> np.ndarray:
    return np.array([truth[n] for n in kidsize().offsets])


def worst_deg(x: np.ndarray, reference: np.ndarray) -> float:
    return float(np.max(np.abs(np.degrees(x - reference))))


def subset(dataset, keep: np.ndarray):  # noqa: ANN001, ANN201
    """The dataset with only the detections ``keep`` (N,)."""
    d = dataset.detections
    detections = dataclasses.replace(
        d,
        frame_ids=d.frame_ids[keep],
        marker_ids=d.marker_ids[keep],
        pixels=d.pixels[keep],
        corners=None if d.corners is None else d.corners[keep],
    )
    return dataclasses.replace(dataset, detections=detections)


def held_out_ratio(run: CalibrationRun, x_true: np.ndarray, **options) -> float:
    """Held-out RMS over the RMS of the same held-out detections at the truth.

    calibrate/assess/validation.py's split and measurement (every 5th marker by distance
    held out; its detections that pass the outlier rule at the training fit),
    with the training fit made by the calibration itself (``options``) on the rest.
    """
    p = run.problem
    held, _ = held_out_mask(p, "markers", 0.2)
    x_train = calibrate_dataset(subset(p.bound.dataset, ~held), CalibrationSettings(**options)).result.x
    points, valid = p.ground_points(x_train, inliers_only=False)
    kept = remove_outliers(np.nan_to_num(points[:, :2]), p.marker_ids_all, valid, p.rule).keep
    used = kept & held & p.ground_points(np.zeros_like(x_true), inliers_only=False)[1]
    assert used.sum() > 100
    truth_points = p.ground_points(x_true, inliers_only=False)[0]

    def rms(points_: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((points_[used, :2] - p.targets_all[used]) ** 2, 1))))

    return rms(points) / rms(truth_points)


def real_only_fit(sim, **options) -> np.ndarray:  # noqa: ANN001
    """The default estimator on the real detections alone (the simulator knows them)."""
    return calibrate_dataset(subset(sim.dataset, ~sim.false_mask), CalibrationSettings(**options)).result.x


# ----------------------------------------------------------------------------- 60k detections
@pytest.mark.parametrize("rate", [0.05, 0.2, 0.4], ids=["5pct", "20pct", "40pct"])
@pytest.mark.parametrize("kind", KINDS)
def test_default_recovers_truth_under_each_false_kind(kind, rate) -> None:
    sim = session(kind, rate)
    assert len(sim.dataset.detections) >= 50_000  # ~54k real ones, ~60k in all
    run = calibrate_dataset(sim.dataset)
    x_true = x_of(sim.truth)
    assert run.estimator == "robust" and run.result.loss == "cauchy" and run.result.scale_from_data
    assert worst_deg(run.result.x, x_true) < 0.02, np.degrees(run.result.x - x_true)
    assert held_out_ratio(run, x_true) <= 1.02
    # the paper's numbers are still over the rule's inliers
    assert run.after["J"] == pytest.approx(run.problem.cost(run.result.x))


def test_robust_fit_matches_the_fit_on_real_detections_alone() -> None:
    """40 % false detections of every kind at once cost less than 0.003 deg."""
    sim = session("mix", 0.4)
    run = calibrate_dataset(sim.dataset)
    assert worst_deg(run.result.x, real_only_fit(sim)) < 0.003


def test_large_offsets_from_a_zero_start() -> None:
    """Offsets of 6-10 deg on every axis, start at zero, 20 % wrong ids."""
    truth = (8.3, -6.4, 9.1, -7.2, 6.6)
    sim = session("wrong-id", 0.2, truth_deg=truth, seed=2)
    run = calibrate_dataset(sim.dataset)
    x_true = x_of(sim.truth)
    assert worst_deg(run.result.x, x_true) < 0.02, np.degrees(run.result.x - x_true)
    assert held_out_ratio(run, x_true) <= 1.02


def test_image_residual_meets_the_same_numbers_and_checks_itself() -> None:
    sim = session("wrong-id", 0.2)
    x_true = x_of(sim.truth)
    run = calibrate_dataset(sim.dataset, CalibrationSettings(residual="image"))
    assert worst_deg(run.result.x, x_true) < 0.02, np.degrees(run.result.x - x_true)
    assert held_out_ratio(run, x_true, residual="image") <= 1.02
    assert run.residual_check is not None and run.residual_check.agree
    assert run.result.f_scale > 0.1  # its own scale, in px
    assert run.residual_check.to_mapping()["agree"] is True


def test_image_residual_is_never_silently_worse(caplog) -> None:
    """Least squares on image residuals with 20 % wrong ids ends 24 deg off: it says so."""
    sim = session("wrong-id", 0.2)
    run = calibrate_dataset(sim.dataset, CalibrationSettings(residual="image", loss="linear"))
    five = run.result.x[: len(sim.truth)]  # the model choice may add a mount yaw after them
    assert worst_deg(five, x_of(sim.truth)) > 1
    assert not run.residual_check.agree
    assert "disagrees with the ground residual fit" in caplog.text
    assert run.residual_check.message.startswith("WARNING")


# ----------------------------------------------------------------------------- short sweeps
@pytest.mark.parametrize(
    ("kind", "seed"), [("wrong-id", 3), ("random", 3), ("duplicate", 5), ("mix", 7)]
)
def test_forty_frames_with_each_false_kind(kind, seed) -> None:
    sim = session(kind, 0.2, frames=40, seed=seed)
    run = calibrate_dataset(sim.dataset)
    x_true = x_of(sim.truth)
    assert worst_deg(run.result.x, x_true) < 0.05, np.degrees(run.result.x - x_true)
    # the false detections cost next to nothing; the rest is the noise of 40 frames
    assert worst_deg(run.result.x, real_only_fit(sim)) < 0.012


# ----------------------------------------------------------------------------- any start
@pytest.mark.parametrize("seed", [21, 22])
def test_random_truths_and_random_starts_within_15_deg(seed) -> None:
    rng = np.random.default_rng(seed)
    robot = kidsize()
    truth = random_truth(robot.offsets, 15.0, rng)
    settings = SimulationSettings(
        n_frames=1000, seed=seed, false_kind="mix", false_positive_rate=0.2
    )
    sim = simulate(robot, truth, settings)
    x_true = x_of(truth)
    starts = [None, *(rng.uniform(-15, 15, len(x_true)) * DEG for _ in range(2))]
    found = [
        calibrate_dataset(sim.dataset, CalibrationSettings(x0=x0, plausibility_limit_deg=20)).result.x for x0 in starts
    ]
    for x in found:
        assert worst_deg(x, x_true) < 0.02, (np.degrees(x_true), np.degrees(x - x_true))
        assert worst_deg(x, found[0]) < 1e-3  # the same minimum, whatever the start


def test_global_stage_starts_from_the_start_and_zero_and_keeps_the_best() -> None:
    robot = kidsize()
    signs = np.array([1, -1, -1, 1, 1])
    truth = 15 * DEG * signs  # a corner of the +-15 deg box
    sim = simulate(
        robot,
        dict(zip(robot.offsets, truth, strict=True)),
        SimulationSettings(n_frames=300, seed=4, false_kind="wrong-id", false_positive_rate=0.2),
    )
    problem = CalibrationProblem.build(bind(sim.dataset, robot))
    stage = global_start(problem, -truth)  # 30 deg from the truth on every axis
    assert stage.starts.shape == (2, 5) and not np.any(stage.starts[1])
    assert stage.frames == 160 and worst_deg(stage.x, truth) < 0.1
    # a start LM cannot come back from loses to zero on the median residual
    hopeless = np.vstack([truth - 120 * DEG * signs, np.zeros(5)])
    stage = global_start(problem, starts=hopeless)
    assert worst_deg(stage.ends[0], truth) > 1 and stage.best == 1
    assert worst_deg(stage.x, truth) < 0.1 and stage.scores[0] > 2 * stage.scores[1]


def test_offsets_are_reported_within_180_deg() -> None:
    """A far first step can take torso_roll from 0 to 380 deg (the same rotation): the
    offsets come back within +-180 deg."""
    robot = kidsize()
    truth = {n: 0.0 for n in robot.offsets} | {"torso_roll": 20 * DEG}
    sim = simulate(robot, truth, SimulationSettings(n_frames=300, seed=0))
    run = calibrate_dataset(sim.dataset)
    assert abs(math.degrees(run.result.offsets["torso_roll"]) - 20.0) < 0.05


# ----------------------------------------------------------------------------- the estimator
def test_noise_sigma_is_consistent_for_2d_gaussian_noise() -> None:
    rng = np.random.default_rng(0)
    r = rng.normal(0.0, 0.004, (200_000, 2))
    assert noise_sigma(r) == pytest.approx(0.004, rel=0.01)
    assert data_scale(r, "cauchy") == pytest.approx(TUNING["cauchy"] * 0.004, rel=0.01)
    # 40 % gross errors inflate it 1.6x, not more
    gross = np.vstack([r[:120_000], rng.uniform(-1, 1, (80_000, 2))])
    assert 1.4 < noise_sigma(gross) / 0.004 < 1.8


def test_tuning_constants_give_95_percent_efficiency() -> None:
    """Asymptotic efficiency of each loss for 2-D Gaussian noise at s = TUNING * sigma."""
    rng = np.random.default_rng(1)
    r = np.linalg.norm(rng.normal(size=(1_000_000, 2)), axis=1)
    h = 1e-6
    for loss, c in TUNING.items():
        from calibrate.solve.solvers import _rho

        w = _rho((r / c) ** 2, loss)[1]
        dw = (_rho(((r + h) / c) ** 2, loss)[1] - _rho(((r - h) / c) ** 2, loss)[1]) / (2 * h)
        a, b = np.mean(w + dw * r / 2), np.mean(w**2 * r**2) / 2
        assert a * a / b == pytest.approx(0.95, abs=0.005), loss


def test_one_detection_per_marker_per_frame_counts() -> None:
    """A ghost beside a real detection (same frame, same id): the nearer one counts."""
    sim = session("duplicate", 0.2, frames=60, seed=2)
    problem = CalibrationProblem.build(bind(sim.dataset, kidsize()), rule=OutlierRule(passes=0))
    groups = _Groups(problem)
    assert len(groups.members) > 100
    x = x_of(sim.truth)
    squared = np.sum(problem.residuals(x).reshape(-1, 2) ** 2, axis=1)
    mask = groups.mask(squared)
    ghost = sim.false_mask[problem.inlier_index]
    shared = np.zeros(len(mask), bool)
    shared[groups.members] = True
    assert np.all(mask[shared & ghost] == 0) and np.all(mask[shared & ~ghost] == 1)
    assert np.all(mask[~shared] == 1)


def test_linear_result_is_least_squares_from_the_robust_solution() -> None:
    sim = session("wrong-id", 0.2, frames=200, seed=2)
    run = calibrate_dataset(sim.dataset)
    assert run.linear_result is not None and run.linear_result.loss == "linear"
    again = solve(run.problem, "lm", x0=run.result.x, loss="linear")
    assert worst_deg(run.linear_result.x, again.x) < 1e-4
    assert worst_deg(run.linear_result.x, run.result.x) > 0.1  # the wrong ids pull it away
    assert calibrate_dataset(sim.dataset, CalibrationSettings(loss="linear")).linear_result is None


def test_fixed_scale_and_every_loss() -> None:
    sim = session("wrong-id", 0.2, frames=200, seed=2)
    x_true = x_of(sim.truth)
    fixed = calibrate_dataset(sim.dataset, CalibrationSettings(f_scale=0.05))
    assert fixed.estimator == "fixed-scale" and fixed.result.f_scale == 0.05
    assert not fixed.result.scale_from_data
    for loss in ("cauchy", "tukey"):
        assert worst_deg(calibrate_dataset(sim.dataset, CalibrationSettings(loss=loss)).result.x, x_true) < 0.05
    # another method: the robust loss with its scale from the data, restarted until stable
    small = session("wrong-id", 0.2, frames=60, seed=2)
    nelder_mead = calibrate_dataset(small.dataset, CalibrationSettings(method="nelder-mead")).result
    lm = calibrate_dataset(small.dataset).result
    assert nelder_mead.scale_from_data and worst_deg(nelder_mead.x, lm.x) < 1e-3


# ----------------------------------------------------------------------------- --paper
def _papers_procedure_fit(dataset) -> np.ndarray:  # noqa: ANN001
    """The paper's procedure written out (`--method nelder-mead --outlier-passes 1
    --no-refine --loss linear`): one 2-sigma pass at x = 0, then scipy's Nelder-Mead from
    a 1 deg simplex on J (summed with the scale s = 5 cm, as the solvers' least squares)."""
    robot = kidsize()
    problem = CalibrationProblem.build(bind(dataset, robot), rule=OutlierRule(passes=1))
    s = 0.05

    def objective(x: np.ndarray) -> float:
        z = np.sum(problem.residuals(x).reshape(-1, 2) ** 2, axis=1) / s**2
        return float(np.sum(z) * s**2)

    k = len(robot.offsets)
    x0 = np.zeros(k)
    before = objective(x0)
    result = minimize(
        objective,
        x0,
        method="Nelder-Mead",
        options={
            "initial_simplex": np.vstack([x0, x0 + DEG * np.eye(k)]),
            "xatol": 1e-8,
            "fatol": 1e-12 * max(before, 1.0),
            "maxfev": 20000,
            "adaptive": k > 4,
        },
    )
    return result.x


#: The paper's procedure (`ipmcal calibrate --method nelder-mead --outlier-passes 1
#: --no-refine --loss linear`) on session("random", 0.1, frames=120, seed=5) [rad], the
#: numbers --paper reproduces; regenerate only if the simulator's output changes.
PAPER_X = [
    0.12071086920487589,
    -0.012108673627746938,
    0.012075267211555189,
    0.011209584228795807,
    0.026312405361073862,
]


def test_paper_is_exactly_the_papers_procedure() -> None:
    sim = session("random", 0.1, frames=120, seed=5)
    run = calibrate_dataset(sim.dataset, CalibrationSettings(paper=True))
    assert run.estimator == "paper" and run.result.method == "nelder-mead"
    assert run.problem.rule == OutlierRule(passes=1) and not np.any(run.problem.outlier_x)
    assert run.result.global_stage is None and run.linear_result is None
    assert np.array_equal(run.result.x, _papers_procedure_fit(sim.dataset))
    np.testing.assert_allclose(run.result.x, PAPER_X, rtol=0, atol=1e-12)
    explicit = calibrate_dataset(
        sim.dataset,
        CalibrationSettings(method="nelder-mead",
        rule=OutlierRule(passes=1),
        refine=False,
        loss="linear",
        global_stage=False),
    )
    assert np.array_equal(explicit.result.x, run.result.x)


@pytest.mark.parametrize(
    "options",
    [
        {"method": "lm"},
        {"loss": "cauchy"},
        {"refine": True},
        {"global_stage": True},
        {"f_scale": 0.05},
        {"rule": OutlierRule()},
        {"residual": "image"},
    ],
    ids=lambda o: next(iter(o)),
)
def test_paper_refuses_conflicting_options(options) -> None:
    sim = session("random", 0.0, frames=20, seed=5)
    with pytest.raises(CalibrationError, match="--paper runs the paper's procedure"):
        calibrate_dataset(sim.dataset, CalibrationSettings(paper=True, **options))


def test_cli_default_paper_and_conflicts(tmp_path, capsys) -> None:
    data = write_simulation(session("random", 0.1, frames=120, seed=5), tmp_path / "data")
    out = {}
    for name, flags in {
        "default": [],
        "paper": ["--paper"],
        "explicit": "--method nelder-mead --outlier-passes 1 --no-refine --loss linear "
        "--no-global-start".split(),
    }.items():
        args = ["calibrate", str(data), "--out", str(tmp_path / name), "--no-report", "--json"]
        assert main(args + flags) == 0
        out[name] = json.loads(capsys.readouterr().out.split("\nwrote")[0])
        assert out[name] == yaml.safe_load((tmp_path / name / "calibration.yaml").read_text())
    default, paper = out["default"], out["paper"]
    assert default["estimator"] == "robust" and default["loss"] == "cauchy"
    assert default["loss_scale_from_data"] is True and 0 < default["loss_scale"] < 0.05
    assert default["loss_scale_unit"] == "m" and default["global_stage"]["frames"] == 120
    assert default["linear_offsets_deg"].keys() == default["offsets_deg"].keys()
    assert paper["estimator"] == "paper" and paper["method"] == "nelder-mead"
    assert paper["loss"] == "linear" and paper["loss_scale"] is None
    assert paper["outlier_rule"]["passes"] == 1 and paper["global_stage"] is None
    assert paper["offsets_deg"] == out["explicit"]["offsets_deg"]
    np.testing.assert_allclose(
        list(paper["offsets_deg"].values()), np.degrees(PAPER_X), rtol=0, atol=1e-9
    )
    # the summary: the paper's J over the inliers, and the estimator
    assert main(["calibrate", str(data), "--out", str(tmp_path / "s"), "--no-report"]) == 0
    text = capsys.readouterr().out
    assert "J [m^2]" in text and "estimator robust: cauchy loss, scale" in text
    for flags in (["--paper", "--loss", "cauchy"], ["--paper", "--outlier-passes", "3"]):
        code = main(["calibrate", str(data), "--out", str(tmp_path / "x"), *flags])
        err = capsys.readouterr().err
        assert code == 2 and "--paper runs the paper's procedure" in err
        assert len(err.strip().splitlines()) == 1


def test_irls_weights_count_one_detection_per_marker_per_frame() -> None:
    from calibrate.solve.solvers import counted, irls_weights

    sim = session("duplicate", 0.2, frames=60, seed=2)
    run = calibrate_dataset(sim.dataset)
    weights = irls_weights(run.problem, run.result.x, run.result.loss, run.result.f_scale)
    ghost = sim.false_mask[run.problem.inlier_index]
    assert weights.shape == (run.problem.n_detections,)
    assert np.median(weights[ghost]) < 0.05 < 0.5 < np.median(weights[~ghost])
    not_counted = counted(run.problem, run.result.x) == 0
    assert not_counted.any() and np.all(weights[not_counted] == 0)
    assert np.all(irls_weights(run.problem, run.result.x, "linear", None) == 1)
