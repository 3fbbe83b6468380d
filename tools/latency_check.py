"""Camera latency: the offset error it causes, and what estimating the time offset recovers.

For each session (a simulated continuous kidsize session with a joint stream,
back-and-forth neck sweep, image stamps late by ``--latency``) and each seed,
the default calibration twice: with the time offset estimated (the default
with joints.csv) and with it fixed at 0 (``--time-offset 0``: what a
calibration without latency estimation does). Prints markdown rows: the
time-offset error [ms], its standard error, the worst offset error [deg] of
each, and the worst offset error per offset without estimation, as ranges
over the seeds. Paste into docs/calibration.md (the command is printed with it).

    python tools/latency_check.py --seeds 5
    ipmcal plan --robot kidsize --out P && python tools/latency_check.py --plan P/waypoints.csv

``--plan``: one more row, a session along a planned trajectory (``ipmcal
plan``'s waypoints.csv at 10 fps) instead of the built-in sweep.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


from calibrate.pipeline import (
    CalibrationSettings,
    calibrate_dataset,  # noqa: E402
)
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

#: (name, frames, frame interval [s]): the sweep crosses 6 rows of +-72 deg in the session.
SESSIONS = (
    ("10 s at 30 fps (86 deg/s)", 300, 1 / 30),
    ("30 s at 30 fps (29 deg/s)", 900, 1 / 30),
    ("60 s at 10 fps (14 deg/s)", 600, 0.1),
)


def _range(values: list[float], digits: int) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.{digits}f} .. {hi:.{digits}f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--latency", type=float, default=0.025, help="[s] image stamps late")
    parser.add_argument("--orientation", choices=("frames", "imu"), default="frames")
    parser.add_argument("--plan", type=Path, default=None, help="also a session along this plan")
    args = parser.parse_args()
    robot = RobotModel.load("kidsize")
    sessions = [(name, frames, interval, None) for name, frames, interval in SESSIONS]
    if args.plan is not None:
        from calibrate.output.plan import frames_of, read_waypoints

        plan = read_waypoints(args.plan, robot)
        peak = math.degrees(float(plan.peak_speeds().max()))
        frames = frames_of(plan.duration, 10.0)
        sessions = [
            (f"the plan, {plan.duration:g} s at 10 fps ({peak:.0f} deg/s)", frames, 0.1, plan)
        ]
    truth = paper_truth(robot.offsets)
    print(
        f"`python tools/latency_check.py --seeds {args.seeds} --latency {args.latency:g} "
        f"--orientation {args.orientation}{' --plan ' + str(args.plan) if args.plan else ''}` "
        f"(kidsize, paper truth, image stamps "
        f"{1000 * args.latency:g} ms late, joints.csv at 200 Hz; ranges over seeds "
        f"0..{args.seeds - 1})\n"
    )
    print(
        "| session | time offset error [ms] | its s.e. [ms] | worst offset error, estimated "
        "[deg] | worst offset error, time offset 0 [deg] | per offset, time offset 0 [deg] |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for name, frames, interval, trajectory in sessions:
        tau_err, tau_se, worst_est, worst_fixed = [], [], [], []
        per_offset: dict[str, list[float]] = {k: [] for k in robot.offsets}
        start = time.perf_counter()
        for seed in range(args.seeds):
            settings = SimulationSettings(
                n_frames=frames,
                frame_interval=interval,
                latency=args.latency,
                orientation=args.orientation,
                seed=seed,
            )
            data = simulate(robot, truth, settings, trajectory=trajectory).dataset
            estimated = calibrate_dataset(data)
            fixed = calibrate_dataset(data, CalibrationSettings(time_offset=0.0))
            tau_err.append(1000 * (estimated.bound.time_offset + args.latency))
            tau_se.append(1000 * (estimated.time_offset.standard_error or math.nan))
            errors = {k: math.degrees(v - truth[k]) for k, v in estimated.result.offsets.items()}
            worst_est.append(max(abs(e) for e in errors.values()))
            errors = {k: math.degrees(v - truth[k]) for k, v in fixed.result.offsets.items()}
            worst_fixed.append(max(abs(e) for e in errors.values()))
            for k, e in errors.items():
                per_offset[k].append(e)
        per = ", ".join(f"{k} {_range(v, 3)}" for k, v in per_offset.items())
        print(
            f"| {name} | {_range(tau_err, 2)} | {_range(tau_se, 2)} | {_range(worst_est, 4)} "
            f"| {_range(worst_fixed, 3)} | {per} |"
        )
        print(f"  ({time.perf_counter() - start:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
