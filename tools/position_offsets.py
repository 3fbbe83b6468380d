"""Camera position offsets on simulated kidsize sessions: found within their s.e.? And do
the default five absorb them?

Each seed simulates one default session (600 frames, 0.5 px) of the kidsize robot whose
true offsets are the paper-like five plus ``camera_x`` = +1 cm and ``camera_z`` = -1 cm
(``--truth``), and calibrates it twice with default settings: with the five and the two
lengths (``--offsets torso_roll,torso_pitch,neck_roll,neck_pitch,neck_yaw,camera_x,camera_z``,
the true model) and with the default five. Per seed: each length's error in its reported
s.e., and the held-out RMS of both models over the RMS of the true offsets on the same
held-out detections (the split and the measurement of tools/scenarios.py: every 5th
marker by distance held out, the model fitted on the rest, the held-out detections that
pass the outlier rule at that fit; the default five are evaluated as the true model with
both lengths 0).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scenarios import subset  # noqa: E402

from calibrate.assess.validation import held_out_mask  # noqa: E402
from calibrate.pipeline import CalibrationSettings, calibrate_dataset  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.solve.outliers import OutlierRule, remove_outliers  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

FIVE = ("torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw")
LENGTHS = {"camera_x": 0.01, "camera_z": -0.01}
TRUE_MODEL = (*FIVE, *LENGTHS)


def held_out_ratio(problem, x_true: np.ndarray, names: tuple[str, ...], offsets) -> float:  # noqa: ANN001
    """Held-out RMS of the model ``offsets`` over the RMS at ``x_true`` (``problem``: the
    true model's, whose offsets ``names`` the fitted model's values are placed into)."""
    held, _ = held_out_mask(problem, "markers", 0.2)
    train = calibrate_dataset(
        subset(problem.bound.dataset, ~held), CalibrationSettings(offsets=offsets)
    )
    x = np.zeros(len(names))
    for name, value in train.result.offsets.items():
        x[names.index(name)] = value
    points, valid = problem.ground_points(x, inliers_only=False)
    kept = remove_outliers(
        np.nan_to_num(points[:, :2]), problem.marker_ids_all, valid, OutlierRule()
    ).keep
    used = kept & held & problem.ground_points(np.zeros(len(names)), inliers_only=False)[1]
    truth_points = problem.ground_points(x_true, inliers_only=False)[0]

    def rms(p: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((p[used, :2] - problem.targets_all[used]) ** 2, 1))))

    return rms(points) / rms(truth_points)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--frames", type=int, default=600)
    args = parser.parse_args(argv)
    robot = RobotModel.load("kidsize", offsets=TRUE_MODEL)
    truth = {**paper_truth(FIVE), **LENGTHS}
    x_true = np.array([truth[n] for n in TRUE_MODEL])
    print(
        f"Measured with `python tools/position_offsets.py --seeds {args.seeds} --frames "
        f"{args.frames}`:\n\n| seed | camera_x [mm] (s.e.) | z | camera_z [mm] (s.e.) | z | "
        "held-out RMS / truth's: true model | default five | five: worst angle error [deg] "
        "| five: self-check |\n| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"
    )
    within = 0
    for seed in range(args.seeds):
        dataset = simulate(robot, truth, SimulationSettings(n_frames=args.frames, seed=seed)).dataset
        seven = calibrate_dataset(dataset, CalibrationSettings(offsets=TRUE_MODEL))
        five = calibrate_dataset(dataset)
        se = dict(zip(TRUE_MODEL, seven.selfcheck.uncertainty.standard_errors, strict=True))
        cells = []
        for name, true in LENGTHS.items():
            error = seven.offsets[name] - true
            z = error / se[name]
            within += abs(z) <= 3
            cells += [f"{1000 * seven.offsets[name]:+.2f} ({1000 * se[name]:.2f})", f"{z:+.1f}"]
        worst = max(abs(math.degrees(five.offsets[n] - truth[n])) for n in FIVE)
        ratios = [
            held_out_ratio(seven.problem, x_true, TRUE_MODEL, offsets)
            for offsets in (TRUE_MODEL, None)
        ]
        check = "passed" if five.selfcheck.passed else "FAILED"
        print(
            f"| {seed} | {' | '.join(cells)} | {ratios[0]:.4f} | {ratios[1]:.4f} | "
            f"{worst:.3f} | {check} |",
            flush=True,
        )
    print(f"\n{within} of {2 * args.seeds} lengths within 3 s.e. of the truth")
    return 0


if __name__ == "__main__":
    sys.exit(main())
