"""Does ``ipmcal plan`` keep its promise? Sessions simulated along the default plan.

For each robot: the default plan (automatic duration, its prediction from
sessions of seeds 0 and 1), then ``--sessions`` fresh sessions along it
(seeds 1000...), each calibrated with the default estimator. Prints per
robot: the plan's length against the demo's sweep, the predicted largest
3 s.e., the ratio of each session's reported s.e. to the prediction (range
over sessions and offsets), the ratio of the sessions' spread around the
truth to the prediction (per offset, range over offsets), the largest error,
and the demo's neck sweep at the plan's frame count for comparison.

    python tools/plan_check.py --sessions 20
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.plan import make_plan  # noqa: E402
from calibrate.run import calibrate_dataset  # noqa: E402
from calibrate.selfcheck import run_uncertainty  # noqa: E402
from calibrate.simulate import SimulationSettings, paper_truth, simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402
from tools.compare_seeds import ROBOTS  # noqa: E402

#: ``ipmcal demo``: 400 rendered frames (40 s at 10 Hz); ``--fast``: 1600 (160 s).
DEMO_FRAMES = (400, 1600)


def session(robot, urdf, config, truth, frames, seed, trajectory=None):  # noqa: ANN001, ANN201
    """(reported s.e., error) [deg] of one simulated session, calibrated by default."""
    settings = SimulationSettings(n_frames=frames, seed=seed)
    sim = simulate(
        robot, truth, settings, robot_reference=urdf, robot_config_reference=config,
        trajectory=trajectory,
    )  # fmt: skip
    run = calibrate_dataset(sim.dataset)
    x_true = np.array([truth[k] for k in run.problem.offsets])
    se = np.degrees(run_uncertainty(run).standard_errors)
    return se, np.degrees(run.result.x - x_true)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=20)
    parser.add_argument("--robots", default="kidsize,op3,wolfgang")
    args = parser.parse_args()
    print(f"`python tools/plan_check.py --sessions {args.sessions} --robots {args.robots}`\n")
    print(
        "| robot | plan [s] | frames | demo sweep frames | predicted largest 3 s.e. [deg] "
        "| reported / predicted s.e. | spread / predicted s.e. | largest error [deg] "
        "| sessions with every \\|error\\| <= 0.02 deg | demo sweep at these frames: largest 3 s.e. "
        "| demo sweep, 400 frames: largest 3 s.e. | plan --duration 40: predicted largest 3 s.e. "
        "| time [s] |"
    )
    print(
        "| --- | ---: | ---: | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    for name in args.robots.split(","):
        start = time.perf_counter()
        urdf, config = ROBOTS[name]
        robot = RobotModel.load(urdf, config)
        plan = make_plan(robot, robot_reference=urdf, config_reference=config)
        predicted = np.degrees(plan.prediction.standard_errors)
        truth = paper_truth(robot.offsets)
        frames = plan.prediction.frames
        results = [
            session(robot, urdf, config, truth, frames, 1000 + s, plan.trajectory)
            for s in range(args.sessions)
        ]
        se = np.array([r[0] for r in results])
        err = np.array([r[1] for r in results])
        reported = se / predicted
        spread = np.sqrt(np.mean(err**2, axis=0)) / predicted
        within = int(np.sum(np.all(np.abs(err) <= 0.02, axis=1)))

        demo, demo_400 = (
            np.sqrt(
                np.mean(
                    [
                        np.square(session(robot, urdf, config, truth, n, 2000 + s)[0])
                        for s in range(2)
                    ],
                    axis=0,
                )
            )
            for n in (frames, DEMO_FRAMES[0])
        )
        short = make_plan(robot, duration=40.0, robot_reference=urdf, config_reference=config)
        print(
            f"| {name} | {plan.trajectory.duration:.0f} | {frames} | {DEMO_FRAMES[0]} "
            f"(--fast {DEMO_FRAMES[1]}) | {3 * predicted.max():.4f} "
            f"| {reported.min():.2f}..{reported.max():.2f} "
            f"| {spread.min():.2f}..{spread.max():.2f} "
            f"| {np.abs(err).max():.4f} | {within} of {args.sessions} "
            f"| {3 * demo.max():.4f} | {3 * demo_400.max():.4f} "
            f"| {3 * np.degrees(short.prediction.standard_errors.max()):.4f} "
            f"| {time.perf_counter() - start:.0f} |",
            flush=True,
        )
        cells = ", ".join(
            f"{k} {v:.2f}" for k, v in zip(plan.prediction.offsets, spread, strict=True)
        )
        print(f"  {name}: spread / predicted per offset: {cells}", file=sys.stderr)
        print(f"  {name}: plan rows {plan.to_mapping()['rows']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
