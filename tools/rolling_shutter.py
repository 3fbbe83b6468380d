"""The rolling shutter's readout estimated or not: held-out ground RMS over the true model's.

A kidsize session per seed (the library's simulator: a continuous sweep at 30 Hz,
image stamps 25 ms late, a rolling shutter reading out in 30 ms; ``--frames``
frames) is calibrated as ``ipmcal calibrate`` does by default
(:func:`calibrate.pipeline.calibrate_dataset`) without its held-out frames, once
as it is and once with the readout not estimated (the pipeline's
``estimate_readout`` replaced by a no-op). Held-out frames: the frames in stamp
order cut into 20 blocks, every 5th (the 3rd, 8th, ...) held out, as the report's
``--holdout poses``. The ratio is the RMS ground error [m] of their detections
with what the calibration found (its offsets, time offset and, when added, the
readout) over the RMS of the same detections with the true model (the true
offsets, time offset and readout): 1.00 is as good as knowing the truth.

    python tools/rolling_shutter.py --seeds 3
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import calibrate.pipeline as pipeline  # noqa: E402
from calibrate.session.binding import bind  # noqa: E402
from calibrate.session.dataset import Detections  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.solve.outliers import OutlierRule  # noqa: E402
from calibrate.solve.points import CalibrationProblem  # noqa: E402
from calibrate.solve.rolling_shutter import rolling_shutter_problem  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

LATENCY, READOUT = 0.025, 0.030
BLOCKS = 20


def _without(dataset, held_rows: np.ndarray):  # noqa: ANN001, ANN202
    """``dataset`` without the detections of the frames ``held_rows``."""
    d = dataset.detections
    keep = ~np.isin(dataset.detection_frame_index(), held_rows)
    detections = Detections(
        frame_ids=d.frame_ids[keep],
        marker_ids=d.marker_ids[keep],
        pixels=d.pixels[keep],
        corners=None if d.corners is None else d.corners[keep],
    )
    return dataclasses.replace(dataset, detections=detections)


def _ground_errors(dataset, robot, offsets, time_offset, readout):  # noqa: ANN001, ANN202
    """(N, 2) ground errors [m] of every detection (no false ones simulated) and (N,) valid."""
    problem = CalibrationProblem.build(
        bind(dataset, robot, time_offset), rule=OutlierRule(passes=0)
    )
    if readout:
        problem = rolling_shutter_problem(
            problem, readout, estimate_time_offset=False, estimate_readout=False, shared=True
        )
    x = np.array([offsets.get(n, 0.0) for n in problem.offsets])
    points, valid = problem.ground_points(x, inliers_only=False)
    return points[:, :2] - problem.targets_all, valid


def _no_readout(problem, result, latency, **_):  # noqa: ANN001, ANN003, ANN202
    return problem, result, latency, None


def one_seed(robot: RobotModel, seed: int, frames: int) -> dict[str, float]:
    truth = paper_truth(robot.offsets)
    settings = SimulationSettings(
        n_frames=frames, frame_interval=1 / 30, latency=LATENCY, rolling_shutter=READOUT,
        seed=seed,
    )  # fmt: skip
    sim = simulate(robot, truth, settings)
    dataset = sim.dataset
    order = np.argsort(dataset.frames.stamps, kind="stable")
    blocks = np.array_split(order, BLOCKS)
    held_rows = np.concatenate([b for i, b in enumerate(blocks) if i % 5 == 2])
    held = np.isin(dataset.detection_frame_index(), held_rows)
    errors, valid = _ground_errors(dataset, robot, truth, -LATENCY, READOUT)
    oracle = errors[held & valid]
    row = {}
    estimate = pipeline.estimate_readout
    for name in ("default", "no_readout"):
        pipeline.estimate_readout = estimate if name == "default" else _no_readout
        try:
            run = pipeline.calibrate_dataset(_without(dataset, held_rows))
        finally:
            pipeline.estimate_readout = estimate
        readout = run.readout.value if run.readout is not None and run.readout.added else 0.0
        fitted, ok = _ground_errors(
            dataset, run.bound.robot, run.result.offsets, run.bound.time_offset, readout
        )
        used = held & valid & ok
        rms = math.sqrt(np.mean(np.sum(fitted[used] ** 2, axis=1)))
        rms_true = math.sqrt(np.mean(np.sum(errors[used] ** 2, axis=1)))
        row[name] = rms / rms_true
        row[f"{name}_readout_ms"] = 1000 * readout
        row[f"{name}_time_offset_ms"] = 1000 * run.bound.time_offset
        row[f"{name}_model"] = ",".join(run.result.offsets)
        row[f"{name}_worst_deg"] = max(
            abs(math.degrees(v - truth.get(k, 0.0))) for k, v in run.result.offsets.items()
        )
    row["oracle_rms_m"] = math.sqrt(np.mean(np.sum(oracle**2, axis=1)))
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args()
    robot = RobotModel.load("kidsize")
    print(
        "| seed | ratio default | ratio no readout | readout [ms] | time offset [ms] default / "
        "no readout | worst offset error [deg] default / no readout | model default / no readout |"
    )
    print("|---|---|---|---|---|---|---|")
    for seed in range(args.seeds):
        r = one_seed(robot, seed, args.frames)
        print(
            f"| {seed} | {r['default']:.3f} | {r['no_readout']:.3f} | "
            f"{r['default_readout_ms']:.2f} | {r['default_time_offset_ms']:+.2f} / "
            f"{r['no_readout_time_offset_ms']:+.2f} | {r['default_worst_deg']:.4f} / "
            f"{r['no_readout_worst_deg']:.4f} | {r['default_model']} / {r['no_readout_model']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
