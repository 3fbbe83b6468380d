"""Benchmark the calibration-data path: render + detect 640x480 frames, load a big dataset.

Prints a table and writes the ``data`` section of docs/benchmarks.md (atomically,
other sections kept). Target: 300 rendered + detected frames at 640x480 in
< 60 s with 2 workers.

    python tools/bench_data.py [--frames 300] [--workers 2]
"""

from __future__ import annotations

import argparse
import datetime
import math
import multiprocessing
import platform
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchlib import write_section  # noqa: E402

from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement  # noqa: E402
from calibrate.session.reader import load_dataset  # noqa: E402
from calibrate.session.writer import write_dataset  # noqa: E402
from calibrate.simulation.imaging import ray_grid  # noqa: E402
from calibrate.targets.carpet.detect import detect_markers  # noqa: E402
from calibrate.targets.carpet.layout import default_carpet  # noqa: E402
from calibrate.targets.carpet.render import look_pose, render_frame  # noqa: E402
from ipm.camera import CameraModel  # noqa: E402

SECTION = "data"
CAMERA = CameraModel(
    640,
    480,
    np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]),
    "plumb_bob",
    np.array([-0.25, 0.07, 0.0005, -0.0005, -0.01]),
)


def poses(count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Realistic head poses: 0.45 m high, pitch 20-60 deg down, yaw +-60 deg."""
    rng = np.random.default_rng(seed)
    return [
        look_pose(
            rng.uniform(0.42, 0.48),
            math.radians(rng.uniform(20, 60)),
            math.radians(rng.uniform(-60, 60)),
            roll=rng.normal(0, 0.03),
        )
        for _ in range(count)
    ]


def _work(job: tuple[int, np.ndarray, np.ndarray]) -> int:
    index, R_world_camera, t_world_camera = job
    carpet = default_carpet()
    image = render_frame(
        carpet, CAMERA, R_world_camera, t_world_camera, np.random.default_rng(index)
    )
    return len(detect_markers(image, carpet))


def _init() -> None:
    cv2.setNumThreads(1)


def bench_single(count: int) -> dict[str, float]:
    """Per-frame render and detect times [s] in this process (after the one-time setup)."""
    carpet = default_carpet()
    cv2.setNumThreads(1)
    start = time.perf_counter()
    ray_grid(CAMERA, 2)
    grid = time.perf_counter() - start
    render_frame(carpet, CAMERA, *poses(1)[0], np.random.default_rng(0))  # builds the texture
    render_times, detect_times, found = [], [], 0
    for index, pose in enumerate(poses(count, seed=1)):
        t0 = time.perf_counter()
        image = render_frame(carpet, CAMERA, *pose, np.random.default_rng(index))
        t1 = time.perf_counter()
        found += len(detect_markers(image, carpet))
        t2 = time.perf_counter()
        render_times.append(t1 - t0)
        detect_times.append(t2 - t1)
    return {
        "grid": grid,
        "render": float(np.median(render_times)),
        "detect": float(np.median(detect_times)),
        "markers": found / count,
    }


def bench_pool(count: int, workers: int) -> tuple[float, int]:
    """Wall time [s] for ``count`` render + detect jobs on ``workers`` processes, from cold."""
    jobs = [(i, R, t) for i, (R, t) in enumerate(poses(count, seed=2))]
    start = time.perf_counter()
    context = multiprocessing.get_context("spawn")  # cold workers: setup is included
    with context.Pool(workers, initializer=_init) as pool:
        found = sum(pool.imap_unordered(_work, jobs, chunksize=8))
    return time.perf_counter() - start, found


def bench_load(frames: int, detections: int) -> float:
    """load_dataset time [s] for a dataset of that size."""
    rng = np.random.default_rng(0)
    carpet = default_carpet()
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (frames, 1))
    table = FrameTable(
        np.arange(frames),
        np.arange(frames) * 0.1,
        {f"joint_{i}": rng.normal(size=frames) for i in range(20)},
        quaternions,
    )
    dataset = Dataset(
        None,
        "kidsize",
        None,
        CAMERA,
        carpet,
        Placement(),
        "frames",
        table,
        Detections(
            rng.integers(0, frames, detections),
            rng.choice(carpet.ids, detections),
            rng.uniform(0, 640, (detections, 2)),
            rng.uniform(0, 640, (detections, 4, 2)),
        ),
    )
    with tempfile.TemporaryDirectory() as tmp:
        write_dataset(dataset, tmp)
        start = time.perf_counter()
        load_dataset(tmp)
        return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "benchmarks.md")
    args = parser.parse_args(argv)

    single = bench_single(40)
    wall, found = bench_pool(args.frames, args.workers)
    load = bench_load(3000, 60000)
    rows = [
        ("ray grid (once per camera, 1280x960 sub-pixels)", f"{single['grid'] * 1000:.0f} ms"),
        ("render 640x480, supersample 2 (median)", f"{single['render'] * 1000:.1f} ms"),
        ("detect 640x480 (median)", f"{single['detect'] * 1000:.1f} ms"),
        ("markers detected per frame (mean)", f"{single['markers']:.1f}"),
        (
            f"{args.frames} frames render + detect, {args.workers} workers (cold start)",
            f"{wall:.1f} s ({wall / args.frames * 1000:.0f} ms/frame; target < 60 s)",
        ),
        ("load_dataset, 3000 frames x 20 joints, 60k detections", f"{load * 1000:.0f} ms"),
    ]
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value}")
    print(f"({found} markers detected in the {args.frames} frames)")
    command = "python tools/bench_data.py" + (
        f" --frames {args.frames} --workers {args.workers}"
        if (args.frames, args.workers) != (300, 2)
        else ""
    )
    table = "\n".join(f"| {name} | {value} |" for name, value in rows)
    markdown = (
        "## Calibration data: render + detect, dataset loading\n\n"
        f"`{command}` on {datetime.date.today().isoformat()}, "
        f"{platform.machine()}, {multiprocessing.cpu_count()} cores, OpenCV {cv2.__version__}\n\n"
        "| step | time |\n| --- | --- |\n" + table + "\n"
    )
    write_section(SECTION, markdown, args.out)
    print(f"wrote the '{SECTION}' section of {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
