"""Benchmark pixels -> ground on one core against cv2.undistortPoints + numpy.

Usage: python tools/bench_ipm.py [--pixels N] [--poses F] [--repeats R] [--no-write]

1 M random pixels over a 640x480 image, many camera poses (0.3-0.6 m high, looking
down 10-70 deg), single-threaded. Prints a table and writes the ``ipm`` section of
docs/benchmarks.md (between ``<!-- bench:ipm -->`` and ``<!-- /bench:ipm -->``).
"""

from __future__ import annotations

import os

# single core: must be set before numpy / OpenCV start their thread pools
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import datetime  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from benchlib import BENCH_FILE, write_section  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from ipm.camera import CameraModel  # noqa: E402
from ipm.ground import ground_to_pixels, pixels_to_ground  # noqa: E402

SECTION = "ipm"
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)

CAMERAS = {
    "k1=-0.3, f=600 px": ([600.0, 0, 320.0, 0, 600.0, 240.0, 0, 0, 1], [-0.3, 0.0, 0.0, 0.0, 0.0]),
    "k1=-0.3 k2=0.1 p=(1e-3,-5e-4), f=500 px": (
        [500.0, 0, 319.5, 0, 500.0, 239.5, 0, 0, 1],
        [-0.3, 0.1, 1e-3, -5e-4, 0.0],
    ),
}


def random_poses(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 3) R_world_camera and (F, 3) t_world_camera: 0.3-0.6 m high, 10-70 deg down."""
    # optical camera looking along world +x: z_cam = x_world, x_cam = -y_world, y_cam = -z_world
    R_world_optical = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    pitch = np.radians(rng.uniform(10.0, 70.0, n))
    yaw = rng.uniform(-np.pi, np.pi, n)
    roll = np.radians(rng.uniform(-5.0, 5.0, n))
    R_world_body = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_matrix()
    t = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(0.3, 0.6, n)])
    return R_world_body @ R_world_optical, t


def baseline(
    camera: CameraModel, R: np.ndarray, t: np.ndarray, pixels: np.ndarray, idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """cv2.undistortPoints with tight criteria + plain numpy ray-plane intersection."""
    xy = cv2.undistortPoints(
        pixels.reshape(-1, 1, 2), camera.camera_matrix, camera.distortion, criteria=CRITERIA
    ).reshape(-1, 2)
    rays = np.column_stack([xy, np.ones(len(xy))])
    d = np.einsum("nij,nj->ni", R[idx], rays)
    c = t[idx]
    s = -c[:, 2] / d[:, 2]
    valid = s > 0
    points = c + s[:, None] * d
    points[~valid] = np.nan
    return points, valid


def best_time(fn: Callable[[], object], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run(n_pixels: int, n_poses: int, repeats: int) -> tuple[list[list[str]], list[str]]:
    cv2.setNumThreads(1)
    rng = np.random.default_rng(1)
    pixels = np.column_stack(
        [rng.uniform(-0.5, 639.5, n_pixels), rng.uniform(-0.5, 479.5, n_pixels)]
    )
    R, t = random_poses(n_poses, rng)
    idx = rng.integers(0, n_poses, n_pixels)
    rows = []
    notes = []
    for name, (k, d) in CAMERAS.items():
        camera = CameraModel(640, 480, k, "plumb_bob", d)
        start = time.perf_counter()
        pixels_to_ground(camera, R, t, pixels[:1], idx[:1])  # builds the lookup table
        build = time.perf_counter() - start
        ours_t = best_time(lambda cam=camera: pixels_to_ground(cam, R, t, pixels, idx), repeats)
        base_t = best_time(lambda cam=camera: baseline(cam, R, t, pixels, idx), repeats)
        points, valid = pixels_to_ground(camera, R, t, pixels, idx)
        base_points, base_valid = baseline(camera, R, t, pixels, idx)
        back, back_ok = ground_to_pixels(camera, R, t, points[valid], idx[valid])
        ground_err = np.linalg.norm(back[back_ok] - pixels[valid][back_ok], axis=1).max()
        undist_err = np.linalg.norm(camera.distort(camera.undistort(pixels)) - pixels, axis=1)
        xy_base = cv2.undistortPoints(
            pixels.reshape(-1, 1, 2), camera.camera_matrix, camera.distortion, criteria=CRITERIA
        ).reshape(-1, 2)
        base_err = np.linalg.norm(camera.distort(xy_base) - pixels, axis=1)
        both = valid & base_valid
        rows.append(
            [
                name,
                f"{n_pixels / ours_t / 1e6:.2f}",
                f"{n_pixels / base_t / 1e6:.2f}",
                f"{base_t / ours_t:.1f}x",
                f"{build * 1e3:.0f}",
                f"{camera._undistorter.plumb_bob_table.step:g} px, {camera._undistorter.plumb_bob_table.newton_steps}",
                f"{np.nanmax(undist_err):.1e}",
                f"{ground_err:.1e}",
                f"{np.nanmax(base_err):.1e}",
            ]
        )
        near = both & (np.linalg.norm(points[:, :2] - t[idx, :2], axis=1) < 10.0)
        near_diff = np.abs(points[near] - base_points[near]).max()
        notes.append(
            f"{name}: {valid.mean() * 100:.1f}% of rays hit the ground; ground points within "
            f"10 m of the camera differ from the baseline by at most {near_diff:.1e} m; "
            f"valid masks differ on {int((valid != base_valid).sum())} pixels"
        )
    return rows, notes


def table(rows: list[list[str]]) -> str:
    head = [
        "camera (640x480 plumb_bob)",
        "ipm [M px/s]",
        "baseline [M px/s]",
        "speed-up",
        "table build [ms]",
        "table cell, Newton steps",
        "max undistort round trip [px]",
        "max ground round trip [px]",
        "baseline undistort round trip [px]",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pixels", type=int, default=1_000_000)
    parser.add_argument("--poses", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    rows, notes = run(args.pixels, args.poses, args.repeats)
    command = "python tools/bench_ipm.py" + "".join(
        f" {a}" for a in (argv if argv is not None else sys.argv[1:])
    )
    cpu = platform.processor() or platform.machine()
    body = "\n".join(
        [
            "## ipm: pixels -> ground",
            "",
            f"`{command}` on {datetime.date.today().isoformat()}, {cpu}, "
            f"Python {platform.python_version()}, numpy {np.__version__}, "
            f"OpenCV {cv2.__version__}; one thread (OMP/OPENBLAS/MKL = 1, "
            "cv2.setNumThreads(1)), best of "
            f"{args.repeats}.",
            "",
            f"{args.pixels} random pixels over the image, {args.poses} random camera poses "
            "(0.3-0.6 m high, 10-70 deg down). ipm = `ipm.ground.pixels_to_ground`: "
            "bilinear lookup table (cell size and one or two Newton steps chosen per camera "
            "when the table is built, once per camera, not in the timing) and a fused "
            "ray-plane intersection; baseline = "
            f"`cv2.undistortPoints(criteria={CRITERIA})` + numpy intersection. Target: "
            ">= 5 M px/s/core and faster than the baseline.",
            "",
            table(rows),
            "",
            *[f"- {n}" for n in notes],
        ]
    )
    print(body)
    if not args.no_write:
        write_section(SECTION, body)
        print(f"\nwrote section '{SECTION}' of {BENCH_FILE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
