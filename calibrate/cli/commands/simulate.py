"""``ipmcal simulate``: write a simulated calibration dataset (and its truth)."""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

from calibrate.cli.options import add_json_argument, add_robot_arguments, degrees, print_json

HELP = (
    "simulate a robot on the carpet (or the field: --target field) sweeping its neck; "
    "write a dataset and truth.yaml"
)

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate.simulation.simulate import FALSE_KINDS
    from calibrate.targets.field.simulate import FIELD_FRAMES, FIELD_LEAN_DEG
    from robot_description.offsets import parse_offset_list

    field_lean = ",".join(f"{v:g}" for v in FIELD_LEAN_DEG)

    add_robot_arguments(parser, required=False)
    parser.add_argument("--out", required=True, help="dataset directory to write")
    truth = parser.add_mutually_exclusive_group()
    truth.add_argument("--truth", help="true offsets (offsets.yaml); default: the paper's")
    truth.add_argument(
        "--random-truth", type=float, metavar="DEG", help="random true offsets within +-DEG"
    )
    parser.add_argument(
        "--offsets",
        type=parse_offset_list,
        default=None,
        help="offset set (default: the robot config's)",
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        help="number of images (default 600, --target field: "
        f"{FIELD_FRAMES}; with --plan: the plan's length at --frame-rate)",
    )
    parser.add_argument(
        "--frame-rate",
        type=float,
        default=None,
        metavar="HZ",
        help="images per second (default 10; ipmcal plan predicts for 30)",
    )
    parser.add_argument(
        "--plan",
        default=None,
        metavar="WAYPOINTS_CSV",
        help="follow a plan's waypoints.csv (ipmcal plan) instead of the built-in neck sweep",
    )
    parser.add_argument(
        "--render",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="render images and detect markers in them (default: project marker centres)",
    )
    parser.add_argument(
        "--noise-px", type=float, default=0.5, help="pixel noise without --render [px]"
    )
    parser.add_argument(
        "--false-frac",
        "--false-positives",  # the old name, kept as an alias
        dest="false_frac",
        type=float,
        default=0.0,
        metavar="F",
        help="fraction of all detections that are false, 0 <= F < 1 (default 0)",
    )
    parser.add_argument(
        "--false-kind",
        default="random",
        metavar="KIND",
        # no argparse choices: a bad kind is one CalibrationError line, exit 2
        help=f"kind of false detection: {'|'.join(FALSE_KINDS)} (default random)",
    )
    parser.add_argument(
        "--orientation",
        choices=("frames", "imu"),
        default="frames",
        help="per-frame IMU quaternions, or raw imu.csv for the EKF",
    )
    parser.add_argument(
        "--latency",
        type=float,
        default=None,
        metavar="SECONDS",
        help="record a continuous back-and-forth sweep with a joint stream (joints.csv, "
        "dataset v2) and image stamps late by SECONDS (e.g. 0.025; 0: a stream, no latency)",
    )
    parser.add_argument(
        "--joint-rate",
        type=float,
        default=200.0,
        metavar="HZ",
        help="rate of joints.csv with --latency (default 200 Hz)",
    )
    parser.add_argument(
        "--cameras",
        default=None,
        metavar="NAME,NAME",
        help="the cameras that record, from the robot config's cameras (default: all of a "
        "robot with several cameras: a version-2 dataset with images/<camera>/ per camera)",
    )
    parser.add_argument(
        "--lean",
        default=None,
        metavar="BOW_DEG,SIDE_DEG",
        help="the lean protocol: the torso bows forward 0..BOW and leans +-SIDE sideways at "
        "the hips (or waist), feet flat, while the neck sweeps; 0 for none (default: none on "
        f"the carpet, {field_lean} on the field, where it tells neck_yaw from the "
        "placement's yaw)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--target",
        choices=("carpet", "field"),
        default="carpet",
        help="what the robot sees: the marker carpet (default) or a soccer field's lines "
        "(a target: field dataset with line_points.csv; --render renders the field)",
    )
    parser.add_argument(
        "--field",
        default="kidsize",
        metavar="kidsize|adultsize|spl|FILE",
        help="--target field: the field (a bundled one or a field.yaml; default kidsize)",
    )
    parser.add_argument(
        "--placement",
        default="penalty_mark",
        metavar="penalty_mark|centre",
        help="--target field: where the feet centre stands, facing the +x goal",
    )
    parser.add_argument(
        "--placement-error",
        default=None,
        metavar="DX,DY,DYAW",
        help="--target field: the true placement's error [m, m, deg] (default: random within "
        "+-4 cm, +-4 cm, +-3 deg)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the dataset already in --out (its files and images; others are kept)",
    )
    add_json_argument(parser, "the dataset written, its counts and the truth [deg]")


def lean_setting(text: str | None, target: str) -> tuple[float, float] | None:
    """``--lean BOW,SIDE`` [deg] (or ``0``: none) -> SimulationSettings.lean_sweep_deg;
    None: the target's default (none on the carpet, FIELD_LEAN on the field)."""
    from calibrate.exceptions import CalibrationError
    from calibrate.targets.field.simulate import FIELD_LEAN_DEG

    if text is None:
        return FIELD_LEAN_DEG if target == "field" else None
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if values == [0.0]:
        return None
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise CalibrationError(
            f"--lean: expected BOW_DEG,SIDE_DEG [deg] (e.g. 45,10) or 0, got {text!r}"
        )
    return values[0], values[1]


def check_out(args: argparse.Namespace) -> None:
    """Refuse to replace an existing dataset without ``--force``, or any input file."""
    from calibrate.simulation.simulate import SIMULATION_FILES
    from calibrate.targets.field.simulate import FIELD_SIMULATION_FILES
    from robot_description.plumbing.files import OutputError, refuse_inputs

    out = Path(args.out)
    if (out / "dataset.yaml").exists() and not args.force:
        raise OutputError(
            f"--out {out}: holds a dataset already; pass --force to replace it, or choose "
            "another folder"
        )
    inputs = [args.truth, args.robot, args.config, args.plan]
    for name in (*SIMULATION_FILES, *FIELD_SIMULATION_FILES):
        refuse_inputs(out / name, inputs)


def _cameras(text: str | None, robot):  # noqa: ANN001, ANN202
    """``--cameras top,bottom`` -> {name: intrinsics} (None: a one-camera robot's v1 dataset)."""
    from calibrate.exceptions import CalibrationError
    from calibrate.simulation.simulate import default_camera

    if text is None:
        if not robot.config.multi_camera:
            return None
        names = list(robot.camera_names)
    else:
        names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in robot.camera_names]
    if unknown or not names or len(set(names)) != len(names):
        raise CalibrationError(
            f"--cameras {text}: give distinct cameras of the robot config "
            f"({', '.join(robot.camera_names)})"
            + (f"; unknown: {', '.join(unknown)}" if unknown else "")
        )
    return {name: default_camera() for name in names}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from calibrate.exceptions import CalibrationError
    from calibrate.simulation.simulate import (
        SimulationSettings,
        paper_truth,
        random_truth,
        simulate,
        write_simulation,
    )
    from robot_description.model import RobotModel
    from robot_description.offsets import read_offsets

    start = time.perf_counter()
    check_out(args)
    given = read_offsets(args.truth) if args.truth else None
    offsets = args.offsets or (tuple(given) if given else None)
    robot = RobotModel.load(args.robot, args.config, offsets=offsets)
    if given is not None:
        truth = given
    elif args.random_truth is not None:
        truth = random_truth(robot.offsets, args.random_truth, np.random.default_rng(args.seed + 1))
    else:
        truth = paper_truth(robot.offsets)
    interval = SimulationSettings.frame_interval
    if args.frame_rate is not None:
        if not (math.isfinite(args.frame_rate) and args.frame_rate > 0):
            raise CalibrationError(f"simulate: --frame-rate must be > 0 Hz, got {args.frame_rate}")
        interval = 1.0 / args.frame_rate
    from calibrate.targets.field.simulate import FIELD_FRAMES

    default_frames = FIELD_FRAMES if args.target == "field" else 600
    trajectory, frames = None, default_frames if args.frames is None else args.frames
    if args.plan is not None:
        from calibrate.output.plan import PlanError, frames_of, read_waypoints

        trajectory = read_waypoints(args.plan, robot)
        most = frames_of(trajectory.duration, 1.0 / interval)
        frames = most if args.frames is None else args.frames
        if frames > most:
            raise PlanError(
                f"--frames {frames}: the plan {args.plan} lasts {trajectory.duration:g} s, "
                f"{most} frames at {1.0 / interval:g} Hz"
            )
    settings = SimulationSettings(
        n_frames=frames,
        frame_interval=interval,
        render=args.render,
        noise_px=args.noise_px,
        false_positive_rate=args.false_frac,
        false_kind=args.false_kind,
        orientation=args.orientation,
        seed=args.seed,
        latency=args.latency,
        joint_rate=args.joint_rate,
        lean_sweep_deg=lean_setting(args.lean, args.target),
    )
    if args.target == "field":
        from calibrate.targets.field import cli as _field

        return _field.simulate(
            args, robot, truth, settings, trajectory, _cameras(args.cameras, robot)
        )
    simulation = simulate(
        robot,
        truth,
        settings,
        robot_reference=str(args.robot),
        robot_config_reference=args.config,
        trajectory=trajectory,
        cameras=_cameras(args.cameras, robot),
    )
    log.info(
        "simulated %d frames: %d detections (%d false) (%.1f s)",
        settings.n_frames, len(simulation.dataset.detections), simulation.n_false,
        time.perf_counter() - start,
    )  # fmt: skip
    written = write_simulation(simulation, args.out)
    log.info("wrote %s (%.1f s in all)", written, time.perf_counter() - start)
    if args.json:
        print_json(
            {
                "dataset": str(args.out),
                "truth_file": str(Path(args.out) / "truth.yaml"),
                "robot": str(robot.config.urdf),
                "frames": len(simulation.dataset.frames),
                "rendered": bool(args.render),
                "orientation": settings.orientation,
                "detections": len(simulation.dataset.detections),
                "false_detections": simulation.n_false,
                "false_kind": settings.false_kind,
                "seed": settings.seed,
                "latency_s": settings.latency,
                "joint_stream": simulation.dataset.joint_stream is not None,
                "truth_deg": degrees(simulation.truth),
                "cameras": list(simulation.dataset.camera_names),
            }
        )
        return 0
    print(
        f"wrote {args.out}: {len(simulation.dataset.frames)} frames"
        + (
            f" ({settings.n_frames} robot states x {len(simulation.dataset.camera_names)} cameras"
            f": {', '.join(simulation.dataset.camera_names)})"
            if simulation.dataset.cameras
            else ""
        )
        + f", {len(simulation.dataset.detections)} detections "
        f"({simulation.n_false} false, {settings.false_kind}); truth: "
        + ", ".join(f"{k} {math.degrees(v):+.3f} deg" for k, v in simulation.truth.items())
    )
    return 0
