"""False inclusions of the model choice: clean sessions (the paper's five only, the
dataset's intrinsics exact), calibrated with the defaults; which candidates joined.

Per robot: the sessions of ``tools/real_errors.py`` (scenario ``paper``), N seeds;
prints, per candidate kind (mount yaw, mount pitch, focal length, principal point,
camera position, radial distortion), in how many sessions it joined and the smallest
p-value it was given, and the seconds per calibration.

    python tools/model_choice_false.py --robots kidsize,"two cameras" --seeds 20 --frames 150
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from real_errors import SCENARIOS, Settings, simulate_session  # noqa: E402


def _kind(label: str) -> str:
    """'the mount's yaw (top/camera_yaw)' -> 'the mount's yaw'."""
    return label.split(" (")[0]


def one(robot: str, seed: int, frames: int) -> tuple[str, int, list[tuple[str, bool, float]], float]:
    """One clean session's decisions: (kind, added, p-value) per candidate, and seconds."""
    from calibrate.pipeline import calibrate_dataset

    sim = simulate_session(robot, SCENARIOS["paper"], seed, Settings(frames=frames))
    start = time.perf_counter()
    run = calibrate_dataset(sim.dataset)
    seconds = time.perf_counter() - start
    decisions = [
        (_kind(d.candidate.label), d.added, d.p_value if d.p_value is not None else float("nan"))
        for d in (run.model_choice.decisions if run.model_choice else ())
    ]
    return robot, seed, decisions, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default="kidsize,two cameras")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    robots = [r.strip() for r in args.robots.split(",")]
    jobs = [(r, s) for r in robots for s in range(args.first_seed, args.first_seed + args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(one, *zip(*jobs, strict=True), [args.frames] * len(jobs)))
    for robot in robots:
        mine = [r for r in results if r[0] == robot]
        added: Counter[str] = Counter()
        tried: Counter[str] = Counter()
        smallest: dict[str, float] = {}
        for _, seed, decisions, _ in mine:
            for kind, joined, p in decisions:
                tried[kind] += 1
                added[kind] += joined
                if p == p:
                    smallest[kind] = min(smallest.get(kind, 1.0), p)
                if joined:
                    print(f"{robot} seed {seed}: {kind} joined (p {p:.2g})")
        seconds = sum(r[3] for r in mine) / len(mine)
        print(f"\n{robot}: {len(mine)} clean sessions of {args.frames} frames, "
              f"{seconds:.1f} s per calibration")  # fmt: skip
        print("| candidate | decisions | joined | smallest p |")
        print("|---|---|---|---|")
        for kind in tried:
            p = smallest.get(kind)
            print(f"| {kind} | {tried[kind]} | {added[kind]} | {'-' if p is None else f'{p:.2g}'} |")
        sessions = sum(any(j for _, j, _ in d) for _, _, d, _ in mine)
        print(f"sessions with any candidate joined: {sessions} of {len(mine)}\n")


if __name__ == "__main__":
    main()
