"""Intrinsics off the dataset's: are fx, fy, cx, cy recovered within their standard errors?

Each seed simulates a kidsize carpet session whose markers are projected through a
camera with focal lengths +1.5 % and principal point +6 / -4 px while the dataset
says the default camera (pixel noise 0.5 px, paper-like offsets, every detection
with a ground point). It is calibrated twice with robust LM (Cauchy, the scale from
the data): the paper's five offsets, and from there the five plus fx, fy, cx, cy
(``CalibrationProblem.with_intrinsics``). Reported per seed and over the seeds: the
intrinsics' errors [px], their standard errors as calibrate reports them
(:func:`calibrate.assess.uncertainty.reported_uncertainty`), z = error / s.e., the
coverage of +-3 s.e. (offsets too), the correlations of cx with neck_yaw / neck_roll
and of cy with neck_pitch, the five-offset fit's neck errors, and the time of the two
solves (in the same process, each from where the calibration would start it).

    python tools/intrinsics_recovery.py --seeds 20 --frames 300
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.assess.uncertainty import reported_uncertainty  # noqa: E402
from calibrate.session.binding import bind  # noqa: E402
from calibrate.simulation.assembly import simulated_dataset  # noqa: E402
from calibrate.simulation.projection import (  # noqa: E402
    project_known_points,
    sightings_of,
    with_pixel_noise,
)
from calibrate.simulation.recording import record_session  # noqa: E402
from calibrate.simulation.settings import SimulationSettings, default_camera  # noqa: E402
from calibrate.simulation.sightings import detections_of, merge_sightings  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from calibrate.solve.outliers import OutlierRule  # noqa: E402
from calibrate.solve.points import CalibrationProblem  # noqa: E402
from calibrate.solve.solvers import solve  # noqa: E402
from calibrate.targets.carpet.layout import default_carpet  # noqa: E402
from calibrate.targets.carpet.simulator import carpet_points  # noqa: E402
from ipm.camera import CameraModel  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402

FOUR = ("fx", "fy", "cx", "cy")


def off_camera(nominal: CameraModel, focal: float, dcx: float, dcy: float) -> CameraModel:
    matrix = nominal.camera_matrix.copy()
    matrix[0, 0] *= 1 + focal
    matrix[1, 1] *= 1 + focal
    matrix[0, 2] += dcx
    matrix[1, 2] += dcy
    return CameraModel(
        nominal.width, nominal.height, matrix, nominal.distortion_model, nominal.distortion
    )


def session(robot: RobotModel, true_camera: CameraModel, settings: SimulationSettings):  # noqa: ANN201
    """The dataset (default camera) of markers projected through ``true_camera``."""
    rng = np.random.default_rng(settings.seed)
    carpet = default_carpet()
    points = carpet_points(carpet)
    recording = record_session(
        robot, paper_truth(robot.offsets), settings, rng, camera=default_camera()
    )
    parts = []
    for _, rows, poses in recording.camera_views():
        pixels, seen = project_known_points(points, true_camera, poses)
        sightings = sightings_of(points.ids, pixels[:, :, :1], seen)
        parts.append(with_pixel_noise(sightings, settings.noise_px, rng).in_rows(rows))
    seen = merge_sightings(parts)
    return simulated_dataset(
        recording,
        carpet=carpet,
        placement=settings.placement,
        detections=detections_of(seen, recording.frame_ids),
        metadata={},
        robot_reference="kidsize",
        robot_config_reference=None,
    )


def one_seed(robot: RobotModel, true_camera: CameraModel, frames: int, seed: int) -> dict:
    dataset = session(robot, true_camera, SimulationSettings(n_frames=frames, seed=seed))
    five = CalibrationProblem.build(bind(dataset, robot), rule=OutlierRule(passes=0))
    start = time.perf_counter()
    first = solve(five, "lm", loss="auto")
    seconds_five = time.perf_counter() - start
    problem = five.with_intrinsics([f"camera/{k}" for k in FOUR])
    start = time.perf_counter()
    result = solve(problem, "lm", x0=np.r_[first.x, np.zeros(4)], loss="auto")
    seconds_nine = time.perf_counter() - start
    # the same two solves from the same start (zero, no global stage): the cost per solve
    start = time.perf_counter()
    solve(five, "lm", x0=np.zeros(5), loss="auto")
    zero_five = time.perf_counter() - start
    start = time.perf_counter()
    solve(problem, "lm", x0=np.zeros(9), loss="auto")
    zero_nine = time.perf_counter() - start
    u = reported_uncertainty(problem, result.x, loss=result.loss, scale=result.f_scale)
    k = len(five.offsets)
    truth = np.array([paper_truth(robot.offsets)[n] for n in five.offsets])
    values = problem.intrinsic_values(result.x)
    true_values = np.array([true_camera.fx, true_camera.fy, true_camera.cx, true_camera.cy])
    index = {n: i for i, n in enumerate(problem.offsets)}
    corr = u.correlation
    return {
        "detections": problem.n_detections,
        "error_px": np.array([values[f"camera/{n}"] for n in FOUR]) - true_values,
        "se_px": u.standard_errors[k:] * problem.intrinsics.scales,
        "offset_z": (result.x[:k] - truth) / u.standard_errors[:k],
        "five_error_deg": np.degrees(first.x - truth),
        "nine_error_deg": np.degrees(result.x[:k] - truth),
        "corr": {
            pair: corr[index[pair[0]], index[pair[1]]]
            for pair in (
                ("camera/cx", "neck_yaw"),
                ("camera/cx", "neck_roll"),
                ("camera/cy", "neck_pitch"),
                ("camera/cy", "torso_pitch"),
                ("camera/fx", "camera/fy"),
            )
        },
        "seconds": (seconds_five, seconds_nine, zero_five, zero_nine),
        "iterations": (first.iterations, result.iterations),
        "offsets": five.offsets,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--focal", type=float, default=0.015, help="relative focal error")
    parser.add_argument("--cx", type=float, default=6.0, help="principal point u error [px]")
    parser.add_argument("--cy", type=float, default=-4.0, help="principal point v error [px]")
    args = parser.parse_args()
    robot = RobotModel.load("kidsize")
    true_camera = off_camera(default_camera(), args.focal, args.cx, args.cy)
    rows = [one_seed(robot, true_camera, args.frames, seed) for seed in range(args.seeds)]
    print(
        f"{args.seeds} seeds, {args.frames} frames, {rows[0]['detections']} detections (seed 0)\n"
    )
    print(
        "| parameter | mean error [px] | rms error [px] | mean s.e. [px] | std z | within 3 s.e. |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    errors = np.array([r["error_px"] for r in rows])
    se = np.array([r["se_px"] for r in rows])
    z = errors / se
    for j, name in enumerate(FOUR):
        print(
            f"| {name} | {errors[:, j].mean():+.3f} | {np.sqrt(np.mean(errors[:, j] ** 2)):.3f} "
            f"| {se[:, j].mean():.3f} | {z[:, j].std():.2f} "
            f"| {int(np.sum(np.abs(z[:, j]) <= 3))}/{len(rows)} |"
        )
    offset_z = np.array([r["offset_z"] for r in rows])
    for j, name in enumerate(rows[0]["offsets"]):
        print(
            f"| {name} (offset) | | | | {offset_z[:, j].std():.2f} "
            f"| {int(np.sum(np.abs(offset_z[:, j]) <= 3))}/{len(rows)} |"
        )
    print("\ncorrelations (mean, min, max over seeds):")
    for pair in rows[0]["corr"]:
        values = np.array([r["corr"][pair] for r in rows])
        print(
            f"  {pair[0]} ~ {pair[1]}: {values.mean():+.3f} ({values.min():+.3f} .. {values.max():+.3f})"
        )
    five = np.array([r["five_error_deg"] for r in rows])
    nine = np.array([r["nine_error_deg"] for r in rows])
    print("\nworst offset error [deg] (mean over seeds): five alone", end=" ")
    print(
        f"{np.abs(five).max(axis=1).mean():.3f}, with the four {np.abs(nine).max(axis=1).mean():.4f}"
    )
    for j, name in enumerate(rows[0]["offsets"]):
        print(
            f"  {name}: five alone {five[:, j].mean():+.3f}, with the four {nine[:, j].mean():+.4f}"
        )
    seconds = np.array([r["seconds"] for r in rows])
    iterations = np.array([r["iterations"] for r in rows])
    print(
        f"\nseconds (median): five from zero with the global stage {np.median(seconds[:, 0]):.2f}, "
        f"nine from the five's fit {np.median(seconds[:, 1]):.2f}; "
        f"from x = 0 without the global stage: five {np.median(seconds[:, 2]):.2f}, "
        f"nine {np.median(seconds[:, 3]):.2f} (ratio {np.median(seconds[:, 3] / seconds[:, 2]):.2f})"
    )
    print(
        f"LM iterations (median): five {np.median(iterations[:, 0]):.0f}, nine {np.median(iterations[:, 1]):.0f}"
    )
    print(
        f"coverage of every one of the {errors.shape[1] + offset_z.shape[1]} parameters within 3 s.e.: "
        f"{int(np.sum(np.all(np.abs(np.c_[z, offset_z]) <= 3, axis=1)))}/{len(rows)} seeds"
    )


if __name__ == "__main__":
    main()
