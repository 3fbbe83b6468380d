"""Does ``ipmcal plan`` keep its promise? Sessions simulated along the default plan.

For each robot: the default plan (automatic duration, 30 Hz, a joint stream;
its prediction from sessions of seeds 0 and 1), then ``--sessions`` fresh
sessions along it (seeds 1000..., recorded as the plan assumes), each
calibrated with the default estimator. Prints per robot: the plan's length
against the demo's sweep (``ipmcal demo``'s own settings), the predicted
largest 3 s.e., the ratio of each session's reported s.e. to the prediction
(range over sessions and offsets), the ratio of the sessions' spread around
the truth to the prediction (per offset, range over offsets), the largest
error; for comparison the demo's neck sweep recorded as the plan assumes at
the plan's frame count, the demo's own 400-frame session (10 Hz, one joint
reading per frame, the frames' orientation) and the default plan for one joint
reading per frame (``--per-frame-joints``).

    python tools/plan_check.py --sessions 20
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.assess.selfcheck import run_uncertainty  # noqa: E402
from calibrate.output.plan import PlanSettings, PredictionSettings, make_plan  # noqa: E402
from calibrate.pipeline import calibrate_dataset  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from calibrate.targets.carpet.target import demo_settings  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402
from tools.compare_seeds import ROBOTS  # noqa: E402

DEMO = demo_settings()


def session(robot, urdf, config, truth, frames, seed, trajectory=None, plan=None):  # noqa: ANN001, ANN201
    """(reported s.e., error) [deg] of one simulated session, calibrated by default;
    with ``plan``: recorded as it assumes (its frame rate, a joint stream or not)."""
    settings = SimulationSettings(
        n_frames=frames, seed=seed,
        frame_interval=DEMO.frame_interval if plan is None else 1.0 / plan.frame_rate,
        latency=0.0 if plan is not None and plan.joint_stream else None,
    )  # fmt: skip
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
        "| robot | plan [s] | frames | demo sweep [s] | predicted largest 3 s.e. [deg] "
        "| reported / predicted s.e. | spread / predicted s.e. | largest error [deg] "
        "| sessions with every \\|error\\| <= 0.02 deg | demo sweep recorded so: largest 3 s.e. "
        "| demo session: largest 3 s.e. | plan --per-frame-joints: s, predicted largest 3 s.e. "
        "| time [s] |"
    )
    print(
        "| --- | ---: | ---: | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    for name in args.robots.split(","):
        start = time.perf_counter()
        urdf, config = ROBOTS[name]
        robot = RobotModel.load(urdf, config)
        references = PredictionSettings(robot_reference=urdf, config_reference=config)
        plan = make_plan(robot, PlanSettings(prediction=references))
        predicted = np.degrees(plan.prediction.standard_errors)
        truth = paper_truth(robot.offsets)
        frames = plan.prediction.frames
        results = [
            session(robot, urdf, config, truth, frames, 1000 + s, plan.trajectory, plan)
            for s in range(args.sessions)
        ]
        se = np.array([r[0] for r in results])
        err = np.array([r[1] for r in results])
        reported = se / predicted
        spread = np.sqrt(np.mean(err**2, axis=0)) / predicted
        within = int(np.sum(np.all(np.abs(err) <= 0.02, axis=1)))

        demo, demo_own = (
            np.sqrt(
                np.mean(
                    [
                        np.square(session(robot, urdf, config, truth, n, 2000 + s, None, p)[0])
                        for s in range(2)
                    ],
                    axis=0,
                )
            )
            for n, p in ((frames, plan), (DEMO.n_frames, None))
        )
        per_frame = dataclasses.replace(references, joint_stream=False)
        short = make_plan(robot, PlanSettings(prediction=per_frame))
        print(
            f"| {name} | {plan.trajectory.duration:.0f} | {frames} "
            f"| {DEMO.n_frames * DEMO.frame_interval:g} ({DEMO.n_frames} frames) "
            f"| {3 * predicted.max():.4f} "
            f"| {reported.min():.2f}..{reported.max():.2f} "
            f"| {spread.min():.2f}..{spread.max():.2f} "
            f"| {np.abs(err).max():.4f} | {within} of {args.sessions} "
            f"| {3 * demo.max():.4f} | {3 * demo_own.max():.4f} "
            f"| {short.trajectory.duration:.0f}, "
            f"{3 * np.degrees(short.prediction.standard_errors.max()):.4f} "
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
