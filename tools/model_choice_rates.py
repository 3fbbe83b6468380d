"""How often the default model gains a candidate, and the adequacy check fires, on
sessions without any error beyond the paper's five (false inclusions, false alarms).

    python tools/model_choice_rates.py --seeds 20 --frames 150 [--robot kidsize]
        [--latency 0.025] [--two-cameras]

Per seed: a carpet session with the paper's truth (fresh noise), calibrated with
the defaults; prints what joined and the adequacy line, then the rates.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.pipeline import calibrate_dataset  # noqa: E402
from calibrate.simulation.settings import SimulationSettings, default_camera  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=100)
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--robot", default="kidsize")
    parser.add_argument("--config", default=None, help="robot config (several cameras)")
    parser.add_argument("--latency", type=float, default=None, help="a continuous 30 Hz sweep")
    args = parser.parse_args()
    robot = RobotModel.load(args.robot, args.config)
    cameras = None
    if robot.config.multi_camera:
        cameras = {name: default_camera() for name in robot.camera_names}
    joined = alarms = 0
    start = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        settings = SimulationSettings(n_frames=args.frames, seed=seed)
        if args.latency is not None:
            settings = SimulationSettings(
                n_frames=args.frames, seed=seed, frame_interval=1 / 30, latency=args.latency
            )
        sim = simulate(
            robot, paper_truth(robot.offsets), settings, cameras=cameras,
            robot_reference=args.robot, robot_config_reference=args.config,
        )  # fmt: skip
        run = calibrate_dataset(sim.dataset)
        added = [] if run.model_choice is None else [c.label for c in run.model_choice.added]
        adequacy = run.selfcheck.adequacy
        joined += bool(added)
        alarms += adequacy is not None and not adequacy.adequate
        print(f"seed {seed}: added {added or 'nothing'}; {adequacy.message if adequacy else '-'}")
    n = args.seeds
    print(
        f"{args.robot}: {joined} of {n} sessions gained a candidate, the adequacy check fired "
        f"on {alarms} of {n} ({time.perf_counter() - start:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
