"""Benchmark of the orientation EKF (and the IMU log I/O) on one core.

Usage: python tools/bench_ekf.py [--repeat 3] [--no-write]

Prints a table and replaces the ``ekf`` section of docs/benchmarks.md.
Target: 60 s of 200 Hz IMU in < 2 s.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_name] = "1"  # single-threaded BLAS: set before numpy is imported

import argparse  # noqa: E402
import datetime  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from benchlib import pin_to_one_core, write_section  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from estimation import (  # noqa: E402
    ImuSpec,
    estimate_orientation,
    mounted,
    pivot_acceleration,
    read_imu_csv,
    simulate_imu,
    standing_sway,
    write_imu_csv,
)

SECTION = "ekf"
TARGET_S = 2.0


def _best_of(repeat: int, fn: Callable[[], object]) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _samples(rate: float, duration: float, seed: int = 0):
    torso = standing_sway(duration, 0.5, seed=seed, bumps=int(duration / 10))
    imu = mounted(torso, Rotation.from_euler("xyz", [2.0, -3.0, 90.0], degrees=True))
    t = np.arange(0.0, duration, 1.0 / rate)
    accel = pivot_acceleration(torso, (0.02, 0.0, 0.4))
    return simulate_imu(imu, t, ImuSpec(), np.random.default_rng(seed), accel)


def run(repeat: int) -> list[tuple[str, int, float, str]]:
    """Rows (case, samples, best time [s], note)."""
    rows = []
    for rate, duration in ((200.0, 60.0), (1000.0, 60.0)):
        samples = _samples(rate, duration)
        best = _best_of(repeat, lambda s=samples: estimate_orientation(s))
        note = ""
        if rate == 200.0:
            note = f"target < {TARGET_S} s: " + ("PASS" if best < TARGET_S else "FAIL")
        rows.append(
            (f"estimate_orientation {duration:.0f} s @ {rate:.0f} Hz", len(samples), best, note)
        )
    sim_best = _best_of(repeat, lambda: _samples(200.0, 60.0))
    rows.append(("simulate_imu 60 s @ 200 Hz (sway, bumps, lever arm)", 12000, sim_best, ""))
    big = _samples(1000.0, 100.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "imu.csv"
        write_best = _best_of(repeat, lambda: write_imu_csv(path, big))
        read_best = _best_of(repeat, lambda: read_imu_csv(path))
    rows.append(("write_imu_csv 1e5 rows (repr)", len(big), write_best, ""))
    rows.append(("read_imu_csv 1e5 rows", len(big), read_best, ""))
    return rows


def table(rows: list[tuple[str, int, float, str]]) -> str:
    lines = [
        "| case | samples | best [s] | per sample [us] | note |",
        "| --- | ---: | ---: | ---: | --- |",
    ]
    for case, n, best, note in rows:
        lines.append(f"| {case} | {n} | {best:.3f} | {best / n * 1e6:.1f} | {note} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    parser.add_argument("--no-write", action="store_true", help="do not update docs/benchmarks.md")
    args = parser.parse_args(argv)
    pin_to_one_core()
    rows = run(args.repeat)
    result = table(rows)
    print(result)
    command = "python tools/bench_ekf.py" + (f" --repeat {args.repeat}" if args.repeat != 3 else "")
    body = (
        "## Orientation EKF (estimation)\n\n"
        f"Command: `{command}`; date: {datetime.date.today().isoformat()}; "
        f"best of {args.repeat}, one core, single-threaded BLAS; "
        f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}.\n\n"
        + result
    )
    if not args.no_write:
        write_section(SECTION, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
