"""Benchmark the calibration: lm vs nelder-mead vs cma-es, scaling, peak memory.

On one simulated kidsize dataset with ~60k detections (0.5 px noise), in one
run: seconds, evaluations and final J of each method; then lm on 6k / 60k /
600k detections with the peak memory of building + solving (tracemalloc,
which numpy reports its buffers to). Single core. Prints the table and writes
the ``calibrate`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import pin_to_one_core, single_thread_environment, write_section  # noqa: E402

single_thread_environment()

import argparse  # noqa: E402
import datetime  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

from calibrate.binding import bind  # noqa: E402
from calibrate.problem import CalibrationProblem  # noqa: E402
from calibrate.run import calibrate_dataset  # noqa: E402
from calibrate.simulate import SimulationSettings, paper_truth, simulate  # noqa: E402
from calibrate.solvers import solve  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

FRAMES_PER_10K = 10_000 / 37.7  # the kidsize sweep sees ~37.7 markers per frame


def dataset(robot: RobotModel, detections: int, seed: int):  # noqa: ANN201
    frames = int(round(detections / 10_000 * FRAMES_PER_10K))
    settings = SimulationSettings(n_frames=frames, seed=seed)
    return simulate(robot, paper_truth(robot.offsets), settings).dataset


def methods(
    robot: RobotModel, repeat: int
) -> tuple[list[tuple[str, float, int, float, float]], int]:
    problem = CalibrationProblem.build(bind(dataset(robot, 60_000, 1), robot))
    truth = paper_truth(robot.offsets)
    x_true = np.array([truth[n] for n in robot.offsets])
    rows = []
    for method in ("lm", "nelder-mead", "cma-es"):
        best = None
        for _ in range(repeat if method == "lm" else 1):
            result = solve(problem, method)
            best = result if best is None or result.seconds < best.seconds else best
        error = float(np.max(np.abs(np.degrees(best.x - x_true))))
        rows.append((method, best.seconds, best.evaluations, best.J_after, error))
    return rows, problem.n_detections


def scaling(robot: RobotModel) -> list[tuple[int, int, float, float, float]]:
    rows = []
    for target in (6_000, 60_000, 600_000):
        data = dataset(robot, target, 2)
        start = time.perf_counter()
        problem = CalibrationProblem.build(bind(data, robot))
        built = time.perf_counter()
        solve(problem, "lm")
        solved = time.perf_counter()
        del problem
        # memory in a second pass: tracemalloc slows allocation-heavy code several times
        tracemalloc.start()
        solve(CalibrationProblem.build(bind(data, robot)), "lm")
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        rows.append(
            (len(data.detections), len(data.frames), built - start, solved - built, peak / 2**20)
        )
    return rows


def pipeline(robot: RobotModel) -> tuple[float, float, int]:
    """``ipmcal calibrate``'s work on the 60k dataset: bind, build, solve, refine, solve."""
    data = dataset(robot, 60_000, 1)
    start = time.perf_counter()
    run = calibrate_dataset(data)
    seconds = time.perf_counter() - start
    truth = paper_truth(robot.offsets)
    error = max(abs(math.degrees(v - truth[k])) for k, v in run.result.offsets.items())
    return seconds, error, run.problem.n_detections


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N for lm (default 3)")
    parser.add_argument("--no-write", action="store_true", help="do not update docs/benchmarks.md")
    args = parser.parse_args(argv)
    pin_to_one_core()
    robot = RobotModel.load("kidsize")
    method_rows, n60 = methods(robot, args.repeat)
    lm_seconds = method_rows[0][1]
    lines = [
        f"Methods on one dataset of {n60} inlier detections (kidsize, paper-like truth, 0.5 px):",
        "",
        "| method | seconds | evaluations | final J [m^2] | max offset error [deg] | time / lm |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for method, seconds, evaluations, cost, error in method_rows:
        lines.append(
            f"| {method} | {seconds:.3f} | {evaluations} | {cost:.6f} | {error:.4f} | {seconds / lm_seconds:.1f}x |"
        )
    pipe_seconds, pipe_error, pipe_n = pipeline(robot)
    lines += [
        "",
        f"`ipmcal calibrate`'s full work on that dataset (EKF-free: orientation per frame; outlier "
        f"removal at x = 0, lm, removal again at the solution, lm): {pipe_seconds:.2f} s, "
        f"{pipe_n} detections used, max offset error {pipe_error:.4f} deg.",
    ]
    scale_rows = scaling(robot)
    lines += [
        "",
        "Scaling of lm (build = undistortion, outlier removal; solve = LM):",
        "",
        "| detections | frames | build [s] | solve [s] | total [s] | total / 60k | peak memory [MiB] |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    reference = scale_rows[1][2] + scale_rows[1][3]
    for n, frames, build, solve_s, peak in scale_rows:
        total = build + solve_s
        lines.append(
            f"| {n} | {frames} | {build:.3f} | {solve_s:.3f} | {total:.3f} | {total / reference:.2f}x | {peak:.0f} |"
        )
    nm_ratio = method_rows[1][1] / lm_seconds
    scale_ratio = (scale_rows[2][2] + scale_rows[2][3]) / reference
    verdict = [
        "",
        f"Targets: lm >= 20x faster than nelder-mead at equal or lower J: {nm_ratio:.1f}x, "
        f"J lm {method_rows[0][3]:.6f} vs nm {method_rows[1][3]:.6f} "
        f"({'PASS' if nm_ratio >= 20 and method_rows[0][3] <= method_rows[1][3] * (1 + 1e-9) else 'FAIL'}); "
        f"600k <= 12x the 60k time: {scale_ratio:.2f}x ({'PASS' if scale_ratio <= 12 else 'FAIL'}).",
    ]
    table = "\n".join(lines + verdict)
    print(table)
    body = (
        "## Calibration (calibrate)\n\n"
        f"Command: `python tools/bench_calibrate.py`; date: {datetime.date.today().isoformat()}; "
        f"one core, single-threaded BLAS; Python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.machine()}. Times are wall-clock on a shared machine: compare the ratios.\n\n"
        + table
    )
    if not args.no_write:
        write_section("calibrate", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
