"""Measure the field self-check (calibrate/targets/field/selfcheck.py) on projected kidsize sessions.

Leaning sessions (the default lean, a 3 cm / -2 cm / 2.5 deg placement error), clean
and with false line points at random pixels: per session the check's line, the largest
|z| of the linear and held-out fits, the linear fit's difference in the robust fit's
s.e. (the carpet's yardstick, for comparison), the robust fit's largest offset error
and the seconds of the run and of the check. docs/field.md ("Self-check") quotes it.

    python tools/field_selfcheck.py --frames 100 --seeds 1-9
    python tools/field_selfcheck.py --frames 900 --seeds 1-2
    python tools/field_selfcheck.py --frames 60 --seeds 1-3 --false 0.3
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.targets.field.defaults import FIELD_LEAN_DEG  # noqa: E402
from calibrate.targets.field.model import load_field  # noqa: E402
from calibrate.targets.field.run import calibrate_field  # noqa: E402
from calibrate.targets.field.selfcheck import field_self_check  # noqa: E402
from calibrate.targets.field.session import FieldSession, LinePoints  # noqa: E402
from calibrate.targets.field.simulate import FieldSimulationOptions, simulate_field
from robot_description.model import RobotModel  # noqa: E402


def seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--seeds", default="1-3")
    parser.add_argument("--false", type=float, default=0.0, help="false line points per point")
    args = parser.parse_args()
    robot, field = RobotModel.load("kidsize"), load_field("kidsize")
    truth = paper_truth(robot.offsets)
    for seed in seeds(args.seeds):
        settings = SimulationSettings(n_frames=args.frames, seed=seed, lean_sweep_deg=FIELD_LEAN_DEG)
        sim = simulate_field(
            robot, truth, field, settings,
            FieldSimulationOptions(placement_error=(0.03, -0.02, math.radians(2.5))),
        )  # fmt: skip
        points = sim.points
        if args.false:
            rng = np.random.default_rng(seed)
            n = int(args.false * len(points))
            camera = sim.dataset.camera
            points = LinePoints(
                np.r_[points.frame_ids, points.frame_ids[rng.choice(len(points), n)]],
                np.r_[points.pixels, rng.uniform((0, 0), (camera.width - 1, camera.height - 1), (n, 2))],
                np.r_[points.kinds, np.full(n, "line")].astype("<U4"),
            )
        begin = time.perf_counter()
        run = calibrate_field(FieldSession(sim.dataset, field, points))
        middle = time.perf_counter()
        check = field_self_check(run)
        end = time.perf_counter()
        error = max(abs(math.degrees(run.offsets[n] - truth[n])) for n in truth)
        in_robust_se = np.abs((check.x_linear - check.x) / check.standard_errors).max()
        print(
            f"frames {args.frames} seed {seed} false {args.false:g}: run {middle - begin:.1f} s, "
            f"check {end - middle:.2f} s; max |z| linear {np.abs(check.z_linear).max():.1f} "
            f"(in robust s.e. {in_robust_se:.1f}), held-out {np.abs(check.z_held_out).max():.1f}; "
            f"largest offset error {error:.3f} deg\n  {check.message}",
            flush=True,
        )


if __name__ == "__main__":
    main()
