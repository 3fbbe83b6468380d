"""Benchmark the calibration: the default estimator vs --paper, the methods, scaling, memory.

On simulated kidsize datasets with ~60k detections (0.5 px noise), in one
run: the default estimator (robust loss with its scale from the data, global
stage) against ``--paper`` (one 2-sigma pass, least squares, Nelder-Mead),
solve time and the whole ``calibrate_dataset`` and ``ipmcal calibrate``;
seconds, evaluations and final J of each method on one least-squares
problem; then lm on 6k / 60k / 600k detections with the peak memory of
building + solving (tracemalloc, which numpy reports its buffers to). Single
core. Prints the tables and writes the ``calibrate`` section of
docs/benchmarks.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import pin_to_one_core, single_thread_environment, write_section  # noqa: E402

single_thread_environment()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import datetime  # noqa: E402
import io  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

from calibrate.cli.program import main as ipmcal  # noqa: E402
from calibrate.pipeline import CalibrationSettings, calibrate_dataset  # noqa: E402
from calibrate.session.binding import bind  # noqa: E402
from calibrate.simulation.settings import SimulationSettings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.simulation.writer import write_simulation  # noqa: E402
from calibrate.solve.points import CalibrationProblem  # noqa: E402
from calibrate.solve.solvers import solve  # noqa: E402
from calibrate.targets.carpet.simulator import simulate  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

FRAMES_PER_10K = 10_000 / 37.7  # the kidsize sweep sees ~37.7 markers per frame


def dataset(robot: RobotModel, detections: int, seed: int, kind: str = "random", rate: float = 0.0):  # noqa: ANN201
    frames = int(round(detections / 10_000 * FRAMES_PER_10K))
    settings = SimulationSettings(
        n_frames=frames, seed=seed, false_kind=kind, false_positive_rate=rate
    )
    return simulate(robot, paper_truth(robot.offsets), settings).dataset


#: Sessions of the estimator comparison: (label, false kind, rate).
SESSIONS = (("clean", "random", 0.0), ("mix 20 %", "mix", 0.2))


def estimators(robot: RobotModel, repeat: int) -> list[tuple[str, str, float, float, float, int]]:
    """(session, estimator, solve [s], calibrate_dataset [s], max offset error [deg], evaluations).

    solve: the solver stages of ``calibrate_dataset`` (for the default: the global
    stage and the robust LM; for --paper: Nelder-Mead), without building the
    problem and the outlier rule; best of ``repeat`` for the default, one run of
    --paper.
    """
    truth = paper_truth(robot.offsets)
    rows = []
    for label, kind, rate in SESSIONS:
        data = dataset(robot, 60_000, 1, kind, rate)
        for name, options, runs in (("default", {}, repeat), ("--paper", {"paper": True}, 1)):
            best = None
            for _ in range(runs):
                start = time.perf_counter()
                run = calibrate_dataset(data, CalibrationSettings(**options))
                wall = time.perf_counter() - start
                if best is None or run.result.seconds < best[0].result.seconds:
                    best = (run, wall)
            run, wall = best
            error = max(abs(math.degrees(v - truth[k])) for k, v in run.result.offsets.items())
            rows.append((label, name, run.result.seconds, wall, error, run.result.evaluations))
    return rows


def command(robot: RobotModel, repeat: int, rounds: int) -> list[float]:
    """Best wall time of ``ipmcal calibrate DATASET --out DIR --no-report`` on the clean 60k
    dataset in each of ``rounds``, in this process (loading the dataset, calibrating, the
    self-check, writing the results)."""
    with tempfile.TemporaryDirectory() as tmp:
        sim = simulate(
            robot,
            paper_truth(robot.offsets),
            SimulationSettings(n_frames=int(round(6 * FRAMES_PER_10K)), seed=1),
        )
        data = write_simulation(sim, Path(tmp) / "data")
        args = ["calibrate", str(data), "--out", str(Path(tmp) / "out"), "--no-report"]
        seconds = []
        for _ in range(rounds):
            best = math.inf
            for _ in range(repeat):
                start = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()):
                    code = ipmcal(args)
                best = min(best, time.perf_counter() - start)
                assert code == 0
            seconds.append(best)
    return seconds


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N for lm (default 3)")
    parser.add_argument(
        "--runs",
        type=int,
        default=3,
        help="rounds of the default-vs---paper comparison; the range is reported (default 3)",
    )
    parser.add_argument("--no-write", action="store_true", help="do not update docs/benchmarks.md")
    args = parser.parse_args(argv)
    pin_to_one_core()
    robot = RobotModel.load("kidsize")
    rounds = [estimators(robot, args.repeat) for _ in range(max(1, args.runs))]
    commands = command(robot, args.repeat, max(1, args.runs))
    estimator_rows, command_seconds = rounds[-1], max(commands)
    lines = [
        "The default estimator against `--paper` on 60k-detection sessions (kidsize, paper-like "
        "truth, 0.5 px). solve = the solver stages of `calibrate_dataset` (default: global stage "
        "on 160 frames + robust LM; --paper: Nelder-Mead), without building the problem; "
        "calibrate_dataset = all of it (binding, undistortion, outlier rule, solve, the "
        "least-squares fit for the self-check):",
        "",
        "| session | estimator | solve [s] | calibrate_dataset [s] | evaluations | max offset error [deg] | --paper solve / default solve |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    ratios = []
    for i in range(0, len(estimator_rows), 2):
        default, paper = estimator_rows[i], estimator_rows[i + 1]
        ratio = paper[2] / default[2]
        ratios.append(ratio)
        for row, shown in ((default, f"{ratio:.1f}x"), (paper, "")):
            label, name, solve_s, wall, error, evaluations = row
            lines.append(
                f"| {label} | {name} | {solve_s:.3f} | {wall:.2f} | {evaluations} | {error:.4f} | {shown} |"
            )
    # the range over the rounds (each round: best of --repeat for the default, one --paper)
    all_ratios = [[r[i + 1][2] / r[i][2] for r in rounds] for i in range(0, len(estimator_rows), 2)]
    ratios = [float(np.median(values)) for values in all_ratios]
    pipeline_worst = max(row[3] for r in rounds for row in r if row[1] == "default")
    lines += [
        "",
        f"Over {len(rounds)} rounds of this comparison in this run, --paper solve / default solve: "
        + "; ".join(
            f"{estimator_rows[2 * i][0]} {min(v):.1f}x-{max(v):.1f}x"
            for i, v in enumerate(all_ratios)
        )
        + f"; calibrate_dataset (default) at most {pipeline_worst:.2f} s.",
        "",
        f"`ipmcal calibrate DATASET --out DIR --no-report` on the clean session (load, calibrate, "
        f"self-check, write): {min(commands):.2f}-{max(commands):.2f} s over {len(commands)} rounds "
        f"(best of {args.repeat} each).",
        "",
    ]
    method_rows, n60 = methods(robot, args.repeat)
    lm_seconds = method_rows[0][1]
    lines += [
        f"Methods on one least-squares problem of {n60} inlier detections (outlier rule at x = 0, "
        "linear loss, from x = 0):",
        "",
        "| method | seconds | evaluations | final J [m^2] | max offset error [deg] | time / lm |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for method, seconds, evaluations, cost, error in method_rows:
        lines.append(
            f"| {method} | {seconds:.3f} | {evaluations} | {cost:.6f} | {error:.4f} | {seconds / lm_seconds:.1f}x |"
        )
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
        f"Targets: the default solve >= 20x faster than --paper's Nelder-Mead (median of the "
        f"rounds): "
        f"{' and '.join(f'{r:.1f}x' for r in ratios)} "
        f"({'PASS' if min(ratios) >= 20 else 'FAIL'}); calibrate_dataset < 2 s: "
        f"{pipeline_worst:.2f} s ({'PASS' if pipeline_worst < 2 else 'FAIL'}); "
        f"the command < 2 s: {command_seconds:.2f} s ({'PASS' if command_seconds < 2 else 'FAIL'}); "
        f"lm >= 20x faster than nelder-mead at equal or lower J: {nm_ratio:.1f}x, "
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
