"""Hard calibration sessions: the default estimator vs ``--paper`` vs each loss.

For each scenario (a simulated kidsize session: false detections of each kind
at 5 / 20 / 40 %, short sweeps, large offsets, image residuals) and each
estimator, one markdown row: the worst offset error [deg], the held-out RMS
over the RMS of the true offsets on the same held-out detections, and the
wall time of ``calibrate_dataset`` [s]. Paste the output into
docs/calibration.md (the command is printed with it).

Held-out RMS (the split and the measurement of calibrate/assess/validation.py):
every 5th marker by distance is left out, the estimator is run again without
them, and the RMS ground error of their detections that pass the outlier rule
at that fit is measured; the ratio divides it by the RMS of the very same
detections at the true offsets (1.00: as good as knowing the truth). A second ratio,
``true only``, counts only the held-out detections that are real (the
simulator knows): false detections the rule keeps inflate both RMS alike
and push the first ratio towards 1. The first row of each table is the
default estimator on the real detections alone: the error the session's
noise leaves (per-frame encoder and IMU noise dominate it).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchlib import ROBOT_FILES  # noqa: E402

from calibrate.assess.validation import held_out_mask  # noqa: E402
from calibrate.exceptions import CalibrationError  # noqa: E402
from calibrate.pipeline import (
    CalibrationSettings,
    calibrate_dataset,  # noqa: E402
)
from calibrate.results import CalibrationRun
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.solve.outliers import OutlierRule, remove_outliers  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

#: robot key -> (URDF, robot config); third-party URDFs from ../shared/urdf
ROBOTS = {k: ROBOT_FILES[k] for k in ("kidsize", "op3", "wolfgang", "g1", "two cameras")}
KINDS = ("wrong-id", "random", "duplicate", "mix")
RATES = (0.05, 0.2, 0.4)
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "tukey")


@dataclass(frozen=True)
class Scenario:
    name: str
    frames: int
    kind: str = "random"
    rate: float = 0.0
    truth_deg: tuple[float, ...] | None = None  # None: the paper-like truth
    residual: str = "ground"
    seed: int = 1
    robot: str = "kidsize"  # a key of ROBOTS
    latency: float | None = None  # [s]: a joint stream and image stamps this late
    orientation: str = "frames"


def large_truth(rng: np.random.Generator, k: int, lo: float, hi: float) -> tuple[float, ...]:
    """k offsets with |value| uniform in [lo, hi] deg and random signs."""
    return tuple(float(v) for v in rng.uniform(lo, hi, k) * rng.choice([-1, 1], k))


def scenarios(frames: int) -> list[Scenario]:
    rng = np.random.default_rng(2027)
    out = [Scenario("clean", frames)]
    out += [
        Scenario(f"{kind} {round(100 * rate)} %", frames, kind, rate, seed=2 + i)
        for i, (kind, rate) in enumerate((k, r) for k in KINDS for r in RATES)
    ]
    out += [Scenario("short sweep: 40 frames", 40, seed=3)]
    out += [
        Scenario(f"40 frames, {kind} 20 %", 40, kind, 0.2, seed=4 + i)
        for i, kind in enumerate(KINDS)
    ]
    big = large_truth(rng, 5, 6.0, 10.0)
    out += [
        Scenario("offsets 6-10 deg on every axis, start at zero", frames, truth_deg=big),
        Scenario("offsets 6-10 deg, wrong-id 20 %", frames, "wrong-id", 0.2, truth_deg=big, seed=5),
        Scenario(
            "offsets up to 15 deg, mix 20 %",
            frames,
            "mix",
            0.2,
            truth_deg=tuple(float(v) for v in rng.uniform(-15, 15, 5)),
            seed=6,
        ),
        Scenario("--residual image, wrong-id 20 %", frames, "wrong-id", 0.2, residual="image"),
    ]
    # latency, the EKF, other robots: a waist (G1), several cameras, OP3, Wolfgang
    out += [
        Scenario("latency 25 ms, joint stream, mix 20 %", frames, "mix", 0.2, latency=0.025, seed=7),
        Scenario("orientation: imu (EKF), wrong-id 20 %", frames, "wrong-id", 0.2,
                 orientation="imu", seed=8),
        Scenario("G1 (waist, no neck), mix 20 %", frames, "mix", 0.2, robot="g1", seed=9),
        Scenario("two cameras, wrong-id 20 %", frames, "wrong-id", 0.2, robot="two cameras",
                 seed=10),
        Scenario("OP3, mix 20 %", frames, "mix", 0.2, robot="op3", seed=11),
        Scenario("Wolfgang, wrong-id 40 %", frames, "wrong-id", 0.4, robot="wolfgang", seed=12),
    ]  # fmt: skip
    return out


def estimators(residual: str) -> list[tuple[str, dict]]:
    """(label, calibrate_dataset keyword arguments) of every estimator compared."""
    extra = {} if residual == "ground" else {"residual": residual}
    fixed = 0.05 if residual == "ground" else 2.0
    unit = "m" if residual == "ground" else "px"
    rows = [("default", dict(extra)), ("--paper", {"paper": True})]
    # the robust fit on the outlier rule's inliers
    rows += [("outlier rule in the fit (before)", {"rule_in_fit": True, **extra})]
    rows += [(f"--loss {loss}", {"loss": loss, **extra}) for loss in LOSSES]
    rows += [
        (
            f"--loss cauchy --f-scale {fixed:g} ({unit})",
            {"loss": "cauchy", "f_scale": fixed, **extra},
        )
    ]
    return rows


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


def held_out_ratios(
    run: CalibrationRun,
    x_true: np.ndarray,
    real: np.ndarray,
    options: dict,
    robot_options: dict | None = None,
) -> tuple[float, float]:
    """(held-out RMS / RMS at the truth, the same over the real held-out detections only).

    calibrate/assess/validation.py's split (every 5th marker by distance) and measurement
    (the held-out detections that pass the outlier rule at the training fit); the
    training fit is the estimator itself (``options``) on the other markers.
    """
    p = run.problem
    robot_options = robot_options or {}
    held, _ = held_out_mask(p, "markers", 0.2)
    x_train = calibrate_dataset(
        subset(p.bound.dataset, ~held), CalibrationSettings(plausibility_limit_deg=90.0, **robot_options, **options)
    ).result.x
    points, valid = p.ground_points(x_train, inliers_only=False)
    # held-out detections chosen by the rule (the default one for an estimator without it)
    rule = OutlierRule() if p.rule.passes == 0 else p.rule
    kept = remove_outliers(np.nan_to_num(points[:, :2]), p.marker_ids_all, valid, rule).keep
    valid_before = p.ground_points(np.zeros_like(x_true), inliers_only=False)[1]
    used = kept & held & valid_before
    truth_points = p.ground_points(x_true, inliers_only=False)[0]

    def rms(points_: np.ndarray, mask: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((points_[mask, :2] - p.targets_all[mask]) ** 2, 1))))

    both = used & real
    return (
        rms(points, used) / rms(truth_points, used),
        rms(points, both) / rms(truth_points, both) if both.any() else math.nan,
    )


def run_scenario(
    scenario: Scenario, log: Callable[[str], None], only: str | None = None
) -> list[str]:
    urdf, config = ROBOTS[scenario.robot]
    robot = RobotModel.load(urdf, config)
    robot_options = {"robot": urdf, "config": config}
    if scenario.truth_deg is None:
        truth = paper_truth(robot.offsets)
    else:
        truth = {n: math.radians(v) for n, v in zip(robot.offsets, scenario.truth_deg, strict=True)}
    settings = SimulationSettings(
        n_frames=scenario.frames,
        seed=scenario.seed,
        false_kind=scenario.kind,
        false_positive_rate=scenario.rate,
        latency=scenario.latency,
        orientation=scenario.orientation,
    )
    cameras = None
    if len(robot.camera_names) > 1:  # every camera sees the carpet: the default model each
        from calibrate.simulation.settings import default_camera

        cameras = {name: default_camera() for name in robot.camera_names}
    sim = simulate(
        robot, truth, settings, cameras=cameras, robot_reference=urdf, robot_config_reference=config
    )
    x_true = np.array([truth[n] for n in robot.offsets])
    real = ~sim.false_mask
    lines = [
        f"**{scenario.name}** ({len(sim.dataset.detections)} detections, {sim.n_false} false; "
        f"truth {', '.join(f'{math.degrees(v):+.1f}' for v in x_true)} deg)",
        "",
        "| estimator | worst offset error [deg] | held-out RMS / truth's | true only | time [s] |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    # what the data allow: the default on the real detections alone (the simulator knows them)
    reference = calibrate_dataset(
        subset(sim.dataset, real),
        CalibrationSettings(plausibility_limit_deg=90.0,
        **robot_options,
        **estimators(scenario.residual)[0][1]),
    )
    lines.append(
        f"| (default on the real detections only) | "
        f"{float(np.max(np.abs(np.degrees(reference.result.x - x_true)))):.4f} | | | |"
    )
    for label, options in estimators(scenario.residual):
        if only is not None and label not in only.split(","):
            continue
        start = time.perf_counter()
        try:
            run = calibrate_dataset(
                sim.dataset, CalibrationSettings(plausibility_limit_deg=90.0, **robot_options, **options)
            )
        except CalibrationError as error:
            lines.append(f"| {label} | error: {error} | | | |")
            continue
        seconds = time.perf_counter() - start
        worst = float(np.max(np.abs(np.degrees(run.result.x - x_true))))
        try:
            ratio, true_only = held_out_ratios(run, x_true, real, options, robot_options)
            ratios = f"{ratio:.3f} | {true_only:.3f}"
        except CalibrationError as error:
            ratios = f"- ({error}) | -"
        lines.append(f"| {label} | {worst:.4f} | {ratios} | {seconds:.2f} |")
        log(f"{scenario.name}: {label} {worst:.4f} deg, {seconds:.2f} s")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1600, help="frames (default 1600: ~60k)")
    parser.add_argument("--only", default=None, help="run the scenarios whose name has this")
    parser.add_argument(
        "--estimators", default=None, help="comma-separated labels of the estimators to run"
    )
    args = parser.parse_args(argv)
    chosen = [s for s in scenarios(args.frames) if args.only is None or args.only in s.name]
    command = "python tools/scenarios.py" + (
        f" --frames {args.frames}" if args.frames != 1600 else ""
    )
    command += f' --only "{args.only}"' if args.only else ""
    command += f' --estimators "{args.estimators}"' if args.estimators else ""
    out = [f"Measured with `{command}` (kidsize unless named, 0.5 px; every estimator from x = 0):", ""]
    for scenario in chosen:
        out += run_scenario(
            scenario, lambda text: print(text, file=sys.stderr), args.estimators
        )
        out.append("")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
