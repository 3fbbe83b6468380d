"""The robot's real errors: how close a calibration comes to the true model on held-out frames.

For each robot and scenario (errors beyond the paper's five: a camera mount yaw,
intrinsics off as a checkerboard calibration leaves them, both; and the paper's
five alone), N seeds are simulated (the library's simulator, the settings
``ipmcal simulate`` uses: 600 frames, every camera of a robot with several) and
calibrated with the given ``ipmcal calibrate`` options (default: none), parsed by
the command's own parser and run by the carpet target's ``calibrate`` step, as
the command does, on the session without its held-out frames.

Held-out frames: the robot states in stamp order cut into ``POSE_BLOCKS`` (20)
blocks of consecutive states; every 5th block (the 3rd, 8th, ...) is held out of
the fit, as the report's ``--holdout poses`` split. The ratio is the RMS ground
error [m] of their real detections with what the calibration found (the
offsets of its calibration.yaml, its time offset, and its refined intrinsics
when it has ``intrinsics:``) over the RMS of the same detections with the true
model (the true offsets, the true intrinsics, the true time offset): 1.00 is
as good as knowing the truth. Both use the recorded joints and IMU; the true
model's RMS is what the noise leaves.

Prints a markdown table per option set: robot, scenario, options, the ratio
min..max over the seeds, the worst offset error [deg] over the seeds (over the
offsets the calibration estimated, missing true ones as 0), the true offsets the
calibration did not estimate, and how many seeds refined the intrinsics.

    python tools/real_errors.py --seeds 5
    python tools/real_errors.py --seeds 5 --options "" \\
        --options "--offsets torso_roll,torso_pitch,neck_roll,neck_pitch,neck_yaw,camera_yaw"
    python tools/real_errors.py --robots kidsize --scenarios yaw,intrinsics --seeds 20 --workers 2

The robust refinement of the held-out split is not the report's: this is the
done-when's yardstick, with the simulator's knowledge of which detections are
real and what the truth is. Angle offsets only in the worst error (a length
offset's error is not in degrees).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import multiprocessing
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchlib import ROBOT_FILES, single_thread_environment  # noqa: E402

single_thread_environment()  # before numpy: the workers share the cores

import numpy as np  # noqa: E402

from calibrate.assess.validation import POSE_BLOCKS  # noqa: E402
from calibrate.cli.program import build_parser  # noqa: E402
from calibrate.session.binding import bind  # noqa: E402
from calibrate.session.dataset import Dataset  # noqa: E402
from calibrate.simulation.camera_error import CameraError  # noqa: E402
from calibrate.simulation.session import Simulation  # noqa: E402
from calibrate.simulation.settings import SimulationSettings, default_camera  # noqa: E402
from calibrate.simulation.truth import paper_truth  # noqa: E402
from ipm.camera import CameraModel  # noqa: E402
from ipm.ground import pixels_to_ground  # noqa: E402
from robot_description.model import RobotModel  # noqa: E402
from robot_description.offsets import canonical, offsets_from_mapping, split_camera  # noqa: E402

#: robot key -> (URDF or bundled name, robot config); the G1 from ../shared/urdf
ROBOTS = {
    "kidsize": ROBOT_FILES["kidsize"],
    "two cameras": ROBOT_FILES["two cameras"],
    "g1": ROBOT_FILES["g1"],
}
#: the held-out share: every HOLDOUT_STEP-th block of robot states
HOLDOUT_STEP = 5
#: the issue's mount yaw [deg] and checkerboard-like intrinsics error
MOUNT_YAW_DEG = 0.4
CHECKERBOARD = CameraError(fx_rel=0.015, fy_rel=0.015, cx=6.0, cy=-4.0)


@dataclass(frozen=True)
class Scenario:
    """What the session's truth has beyond the paper-like offsets of the robot's set."""

    key: str
    title: str
    mount_yaw: bool = False
    camera_error: CameraError | None = None


SCENARIOS = {
    s.key: s
    for s in (
        Scenario("yaw", f"mount yaw {MOUNT_YAW_DEG:g} deg", mount_yaw=True),
        Scenario("intrinsics", "f +1.5 %, pp +6/-4 px", camera_error=CHECKERBOARD),
        Scenario("both", "mount yaw + intrinsics", mount_yaw=True, camera_error=CHECKERBOARD),
        Scenario("paper", "the paper's five only"),
    )
}


@dataclass(frozen=True)
class Settings:
    """One run of the tool: the sessions and the calibrations compared."""

    robots: tuple[str, ...] = tuple(ROBOTS)
    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    seeds: tuple[int, ...] = tuple(range(1, 6))
    #: each an ``ipmcal calibrate`` option string ("" is the default)
    options: tuple[str, ...] = ("",)
    frames: int = 600
    latency: float | None = None
    frame_rate: float | None = None
    false_frac: float = 0.0
    false_kind: str = "random"
    orientation: str = "frames"
    workers: int = 1


@dataclass(frozen=True)
class SeedResult:
    """One calibration of one session."""

    robot: str
    scenario: str
    options: str
    seed: int
    ratio: float
    found_rms_m: float
    true_rms_m: float
    held_detections: int
    missed: int
    worst_deg: float
    worst_name: str
    not_estimated: tuple[str, ...]
    refined_intrinsics: bool
    seconds: float
    error: str | None = None


# -- the session -------------------------------------------------------------------------------


@functools.cache
def load_robot(key: str) -> RobotModel:
    urdf, config = ROBOTS[key]
    return RobotModel.load(urdf, config)


def mount_yaw_name(robot: RobotModel) -> str:
    """The first camera's mount yaw: ``camera_yaw``, or ``<camera>/camera_yaw`` with several."""
    if robot.config.multi_camera:
        return f"{robot.camera_names[0]}/camera_yaw"
    return "camera_yaw"


def scenario_truth(robot: RobotModel, scenario: Scenario) -> dict[str, float]:
    """The truth [rad]: ``ipmcal simulate``'s default (the paper-like values of the robot's
    offset set) and the scenario's mount yaw (replacing a mount yaw the set already has)."""
    truth = paper_truth(robot.offsets)
    if scenario.mount_yaw:
        name = mount_yaw_name(robot)
        truth = {k: v for k, v in truth.items() if canonical(k) != canonical(name)}
        truth[name] = math.radians(MOUNT_YAW_DEG)
    return truth


def simulate_session(
    robot_key: str, scenario: Scenario, seed: int, settings: Settings
) -> Simulation:
    """The session ``ipmcal simulate --seed SEED`` (with the scenario's truth and camera
    error) writes, in memory."""
    from calibrate.targets.carpet.simulator import simulate

    robot = load_robot(robot_key)
    urdf, config = ROBOTS[robot_key]
    interval = SimulationSettings.frame_interval
    if settings.frame_rate is not None:
        interval = 1.0 / settings.frame_rate
    sim_settings = SimulationSettings(
        n_frames=settings.frames,
        frame_interval=interval,
        seed=seed,
        camera_error=scenario.camera_error,
        false_positive_rate=settings.false_frac,
        false_kind=settings.false_kind,
        orientation=settings.orientation,
        latency=settings.latency,
    )
    cameras = None
    if robot.config.multi_camera:  # the command's default: every camera records
        cameras = {name: default_camera() for name in robot.camera_names}
    return simulate(
        robot, scenario_truth(robot, scenario), sim_settings, cameras=cameras,
        robot_reference=urdf, robot_config_reference=config,
    )  # fmt: skip


def held_out_frames(dataset: Dataset) -> np.ndarray:
    """(F,) bool: the frames of every HOLDOUT_STEP-th block of robot states (stamp order)."""
    stamps = np.unique(dataset.frames.stamps)
    blocks = np.array_split(stamps, min(POSE_BLOCKS, len(stamps)))
    held = np.concatenate(
        [b for i, b in enumerate(blocks) if i % HOLDOUT_STEP == HOLDOUT_STEP // 2]
    )
    return np.isin(dataset.frames.stamps, held)


def with_detections(dataset: Dataset, keep: np.ndarray) -> Dataset:
    """``dataset`` with only the detections ``keep`` (N,) (every frame kept)."""
    d = dataset.detections
    detections = dataclasses.replace(
        d,
        frame_ids=d.frame_ids[keep],
        marker_ids=d.marker_ids[keep],
        pixels=d.pixels[keep],
        corners=None if d.corners is None else d.corners[keep],
    )
    return dataclasses.replace(dataset, detections=detections)


def with_cameras(dataset: Dataset, cameras: Mapping[str, CameraModel]) -> Dataset:
    """``dataset`` with these intrinsics (by the dataset's camera names)."""
    if dataset.cameras is None:
        return dataclasses.replace(dataset, camera=cameras[dataset.camera_names[0]])
    models = {name: cameras[name] for name in dataset.cameras}
    return dataclasses.replace(dataset, camera=next(iter(models.values())), cameras=models)


# -- the calibration, as the command runs it ----------------------------------------------------


def calibrate_like_the_command(dataset: Dataset, options: str) -> dict:
    """calibration.yaml's content of ``ipmcal calibrate DATASET OPTIONS`` on ``dataset``: the
    command's parser and its steps before the target's calibrate (the foreign-option
    check, the held offsets), then the carpet target's calibrate."""
    from calibrate import registry
    from calibrate.cli.commands.calibrate_cmd import _GROUPS
    from calibrate.cli.options import fixed_offsets, refuse_foreign_options
    from calibrate.targets.points import PointSession

    args = command_arguments(options)
    target = registry.get("carpet")
    refuse_foreign_options(args, target.name, _GROUPS)
    args.held = fixed_offsets(args.fix, args.fix_from)
    return target.calibrate(PointSession(dataset), args).mapping


@functools.cache
def _calibrate_parser() -> argparse.ArgumentParser:
    return build_parser(("calibrate",))


def command_arguments(options: str) -> argparse.Namespace:
    """The parsed ``ipmcal calibrate (simulated) --out (unused) OPTIONS``."""
    return _calibrate_parser().parse_args(
        ["calibrate", "(simulated)", "--out", "(unused)", *shlex.split(options)]
    )


def found_model(mapping: dict) -> tuple[dict[str, float], dict[str, CameraModel] | None, float]:
    """What calibration.yaml gives the robot: the offsets [rad or m], the refined intrinsics
    by camera (None: none refined), the time offset [s]."""
    offsets = offsets_from_mapping(mapping, "calibration.yaml")
    refined = mapping.get("intrinsics")
    cameras = None
    if refined:
        cameras = {
            str(name): CameraModel.from_mapping(entry, f"calibration.yaml: intrinsics.{name}")
            for name, entry in refined.items()
        }
    return offsets, cameras, float(mapping.get("time_offset_s") or 0.0)


# -- the held-out errors -------------------------------------------------------------------------


def ground_errors(
    dataset: Dataset,
    robot: RobotModel,
    offsets: Mapping[str, float],
    cameras: Mapping[str, CameraModel],
    time_offset: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) ground error [m] of every detection of ``dataset`` (its pixel mapped to the
    ground with ``offsets`` [rad or m] on ``robot``'s config, the intrinsics ``cameras`` by
    name, joints and EKF at stamp + ``time_offset`` [s]) and (N,) whether its ray hits."""
    model = RobotModel(dataclasses.replace(robot.config, offsets_auto=False), tuple(offsets))
    dataset = with_cameras(dataset, cameras)
    bound = bind(dataset, model, time_offset)
    poses = bound.poses(np.array([offsets[n] for n in model.offsets]))
    rows = bound.detection_frames
    names = dataset.detection_cameras()
    pixels = dataset.detections.pixels
    ground = np.full((len(pixels), 3), np.nan)
    valid = np.zeros(len(pixels), dtype=bool)
    for name in np.unique(names):
        mine = np.flatnonzero(names == name)
        ground[mine], valid[mine] = pixels_to_ground(
            cameras[name], poses.R_world_camera, poses.t_world_camera, pixels[mine], rows[mine]
        )
    carpet = dataset.carpet
    targets = carpet.positions[carpet.index_of(dataset.detections.marker_ids)]
    return ground[:, :2] - targets, valid


def worst_offset_error(
    found: Mapping[str, float], truth: Mapping[str, float]
) -> tuple[float, str, tuple[str, ...]]:
    """The largest |found - true| [deg] over the estimated angle offsets (a true offset the
    calibration does not have counts as 0 there), its name, and the nonzero true offsets
    the calibration did not estimate."""
    true_by_name = {canonical(k): v for k, v in truth.items()}
    worst, name = 0.0, "-"
    for key, value in found.items():
        if split_camera(key)[1].startswith(("camera_x", "camera_y", "camera_z")):
            continue  # a length [m]
        error = abs(math.degrees(value - true_by_name.get(canonical(key), 0.0)))
        if error >= worst:
            worst, name = error, key
    estimated = {canonical(k) for k in found}
    missing = tuple(k for k, v in truth.items() if v != 0.0 and canonical(k) not in estimated)
    return worst, name, missing


def run_job(job: tuple[str, str, int, Settings]) -> list[SeedResult]:
    """One session (robot, scenario, seed) calibrated with every option set of the settings."""
    robot_key, scenario_key, seed, settings = job
    scenario = SCENARIOS[scenario_key]
    robot = load_robot(robot_key)
    sim = simulate_session(robot_key, scenario, seed, settings)
    dataset = sim.dataset
    held_frames = held_out_frames(dataset)
    held = held_frames[dataset.detection_frame_index()]
    fit_data = with_detections(dataset, ~held)
    evaluated = with_detections(dataset, held & ~sim.false_mask)
    true_cameras = sim.true_cameras or dataset.camera_models
    true_time = 0.0 if settings.latency is None else -settings.latency
    true_errors, true_valid = ground_errors(evaluated, robot, sim.truth, true_cameras, true_time)
    results = []
    for options in settings.options:
        start = time.perf_counter()
        try:
            mapping = calibrate_like_the_command(fit_data, options)
        except Exception as error:  # noqa: BLE001 - a refused calibration is a table entry
            results.append(
                SeedResult(robot_key, scenario_key, options, seed, math.nan, math.nan, math.nan,
                           0, 0, math.nan, "-", (), False, time.perf_counter() - start,
                           error=" ".join(str(error).split()))
            )  # fmt: skip
            continue
        offsets, refined, time_offset = found_model(mapping)
        cameras = dict(dataset.camera_models) | (refined or {})
        errors, valid = ground_errors(evaluated, robot, offsets, cameras, time_offset)
        both = valid & true_valid

        def rms(e: np.ndarray, mask: np.ndarray = both) -> float:
            return float(np.sqrt(np.mean(np.sum(e[mask] ** 2, axis=1))))

        worst, name, missing = worst_offset_error(offsets, sim.truth)
        results.append(
            SeedResult(
                robot_key, scenario_key, options, seed, rms(errors) / rms(true_errors),
                rms(errors), rms(true_errors), int(both.sum()), int((~both).sum()), worst, name,
                missing, refined is not None, time.perf_counter() - start,
            )
        )  # fmt: skip
    return results


# -- the table ----------------------------------------------------------------------------------


def table(results: Sequence[SeedResult], settings: Settings) -> list[str]:
    lines = [
        "| robot | scenario | options | held-out RMS / true model's, min..max | "
        "worst offset error [deg] | true offsets not estimated | intrinsics refined |",
        "| --- | --- | --- | ---: | ---: | --- | ---: |",
    ]
    for options in settings.options:
        for robot_key in settings.robots:
            for scenario_key in settings.scenarios:
                rows = [
                    r for r in results
                    if (r.robot, r.scenario, r.options) == (robot_key, scenario_key, options)
                ]  # fmt: skip
                if not rows:
                    continue
                shown = f"`{options}`" if options else "(none)"
                title = SCENARIOS[scenario_key].title
                failed = [r for r in rows if r.error is not None]
                good = [r for r in rows if r.error is None]
                if not good:
                    lines.append(
                        f"| {robot_key} | {title} | {shown} | error: {failed[0].error} | | | |"
                    )
                    continue
                ratios = [r.ratio for r in good]
                worst = max(good, key=lambda r: r.worst_deg)
                missing = sorted({name for r in good for name in r.not_estimated})
                note = (
                    f" ({len(failed)} of {len(rows)} seeds refused: {failed[0].error})"
                    if failed
                    else ""
                )
                lines.append(
                    f"| {robot_key} | {title} | {shown} | {min(ratios):.4f}..{max(ratios):.4f}"
                    f"{note} | {worst.worst_deg:.4f} ({worst.worst_name}) | "
                    f"{', '.join(missing) or '-'} | "
                    f"{sum(r.refined_intrinsics for r in good)}/{len(good)} |"
                )
    return lines


def command_line(settings: Settings) -> str:
    """The command that reproduces the table."""
    default = Settings()
    parts = ["python tools/real_errors.py"]
    if settings.robots != default.robots:
        parts.append(f"--robots {shlex.quote(','.join(settings.robots))}")
    if settings.scenarios != default.scenarios:
        parts.append(f"--scenarios {','.join(settings.scenarios)}")
    parts.append(f"--seeds {len(settings.seeds)}")
    if settings.seeds[0] != 1:
        parts.append(f"--first-seed {settings.seeds[0]}")
    for name in ("frames", "latency", "frame_rate", "false_frac", "false_kind", "orientation"):
        if getattr(settings, name) != getattr(default, name):
            parts.append(f"--{name.replace('_', '-')} {getattr(settings, name)}")
    if settings.options != default.options:
        parts += [f"--options {shlex.quote(o)}" for o in settings.options]
    return " ".join(parts)


def run(settings: Settings, log=print) -> list[SeedResult]:  # noqa: ANN001
    """Every job (robot, scenario, seed), in worker processes when ``settings.workers`` > 1."""
    jobs = [
        (robot, scenario, seed, settings)
        for robot in settings.robots
        for scenario in settings.scenarios
        for seed in settings.seeds
    ]
    results: list[SeedResult] = []

    def done(part: list[SeedResult]) -> None:
        results.extend(part)
        for r in part:
            shown = f"error: {r.error}" if r.error else (
                f"ratio {r.ratio:.4f}, worst {r.worst_deg:.4f} deg ({r.worst_name}), {r.seconds:.1f} s"
            )  # fmt: skip
            log(f"{r.robot} / {r.scenario} / seed {r.seed} / {r.options or '(none)'}: {shown}")

    if settings.workers > 1 and len(jobs) > 1:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(settings.workers, mp_context=context) as pool:
            for part in pool.map(run_job, jobs):
                done(part)
    else:
        for job in jobs:
            done(run_job(job))
    return results


def parse_settings(argv: Sequence[str] | None) -> Settings:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS), help=f"of {', '.join(ROBOTS)}")
    parser.add_argument(
        "--scenarios", default=",".join(SCENARIOS), help=f"of {', '.join(SCENARIOS)}"
    )
    parser.add_argument("--seeds", type=int, default=5, help="sessions per robot and scenario")
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument(
        "--options", action="append", default=None, metavar="CALIBRATE_OPTIONS",
        help="ipmcal calibrate options, as one string (repeat to compare; default: none)",
    )  # fmt: skip
    parser.add_argument("--frames", type=int, default=Settings.frames)
    parser.add_argument("--latency", type=float, default=None, help="simulate --latency [s]")
    parser.add_argument("--frame-rate", type=float, default=None, help="simulate --frame-rate")
    parser.add_argument("--false-frac", type=float, default=0.0)
    parser.add_argument("--false-kind", default="random")
    parser.add_argument("--orientation", choices=("frames", "imu"), default="frames")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    args = parser.parse_args(argv)
    robots = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    scenarios = tuple(s.strip() for s in args.scenarios.split(",") if s.strip())
    for name, known in ((robots, ROBOTS), (scenarios, SCENARIOS)):
        unknown = [n for n in name if n not in known]
        if unknown:
            parser.error(f"unknown {unknown}; known: {', '.join(known)}")
    options = tuple(args.options) if args.options else ("",)
    for text in options:
        command_arguments(text)  # a bad option stops here, before any work
    return Settings(
        robots=robots,
        scenarios=scenarios,
        seeds=tuple(range(args.first_seed, args.first_seed + args.seeds)),
        options=options,
        frames=args.frames,
        latency=args.latency,
        frame_rate=args.frame_rate,
        false_frac=args.false_frac,
        false_kind=args.false_kind,
        orientation=args.orientation,
        workers=args.workers,
    )


def main(argv: Sequence[str] | None = None) -> int:
    settings = parse_settings(argv)
    absent = [r for r in settings.robots if r != "kidsize" and not Path(ROBOTS[r][0]).is_file()]
    for robot in absent:
        print(f"skipping {robot}: {ROBOTS[robot][0]} not found", file=sys.stderr)
    settings = dataclasses.replace(
        settings, robots=tuple(r for r in settings.robots if r not in absent)
    )
    start = time.perf_counter()
    results = run(settings, log=lambda text: print(text, file=sys.stderr))
    lines = [
        f"Measured with `{command_line(settings)}` ({settings.frames} frames, seeds "
        f"{settings.seeds[0]}..{settings.seeds[-1]}; held-out: every {HOLDOUT_STEP}th of "
        f"{POSE_BLOCKS} blocks of robot states; {time.perf_counter() - start:.0f} s):",
        "",
        *table(results, settings),
    ]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
