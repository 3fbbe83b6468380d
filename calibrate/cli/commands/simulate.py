"""``ipmcal simulate``: write a simulated calibration dataset (and its truth)."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

from calibrate.cli.options import add_json_argument, add_robot_arguments, show

HELP = (
    "simulate a robot on the carpet (or the field: --target field) sweeping its neck; "
    "write a dataset and truth.yaml"
)

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate import registry

    targets = [registry.get(name) for name in registry.names()]
    _robot_and_truth(parser)
    _sweep(parser, targets)
    _images(parser)
    _streams(parser, targets)
    _target(parser, targets)
    _output(parser)
    _target_groups(parser, targets)


def _robot_and_truth(parser: argparse.ArgumentParser) -> None:
    """The robot, the output folder, the true offsets and the offset set."""
    from robot_description.offsets import parse_offset_list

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


def _sweep(parser: argparse.ArgumentParser, targets: list) -> None:  # noqa: ANN001
    """How many images, how fast, along which head trajectory."""
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        help=f"number of images (default {_per_target(targets, 'default_frames')}; with --plan: "
        "the plan's length at --frame-rate)",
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


def _images(parser: argparse.ArgumentParser) -> None:
    """Rendered or projected detections, their noise and the false ones."""
    from calibrate.simulation.false_detections import FALSE_KINDS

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
        "--camera-error",
        action="append",
        default=None,
        metavar="[CAMERA:]KEY=VALUE,...",
        help="the true intrinsics differ from the dataset's by this (truth.yaml records them): "
        "fx, fy in %% or px (fx=1.5%%, fy=7px), cx, cy [px], k1, k2 added to the distortion; "
        "e.g. fx=1.5%%,fy=1.5%%,cx=6,cy=-4; without CAMERA: every camera; repeat with "
        "CAMERA: per camera (top:fx=1%%,cx=6)",
    )


def _streams(parser: argparse.ArgumentParser, targets: list) -> None:  # noqa: ANN001
    """The orientation, the joint stream, latency and rolling shutter, the cameras, the lean,
    the seed."""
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
        "--rolling-shutter",
        type=float,
        default=None,
        metavar="SECONDS",
        help="a rolling-shutter camera reading its rows out over SECONDS (e.g. 0.03): each "
        "detection is seen from the pose at its own row's time (with --latency: a continuous "
        "sweep; projected detections, not --render)",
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
        "the hips (or waist), feet flat, while the neck sweeps; 0 for none (default: "
        + ", ".join(f"{_lean_text(t.default_lean_deg)} on the {t.name}" for t in targets)
        + "; on the field it tells neck_yaw from the placement's yaw)",
    )
    parser.add_argument("--seed", type=int, default=0)


def _target(parser: argparse.ArgumentParser, targets: list) -> None:  # noqa: ANN001
    from calibrate import registry

    parser.add_argument(
        "--target",
        choices=[t.name for t in targets],
        default=registry.DEFAULT_TARGET,
        help="what the robot sees: "
        + ", ".join(f"{t.summary} ({t.name})" for t in targets)
        + "; --render renders it",
    )


def _output(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the dataset already in --out (its files and images; others are kept)",
    )
    add_json_argument(parser, "the dataset written, its counts and the truth [deg]")


def _target_groups(parser: argparse.ArgumentParser, targets: list) -> None:  # noqa: ANN001
    """Each target's own options, in a group of their own."""
    for target in targets:
        target.add_simulate_arguments(
            parser.add_argument_group(f"{target.name} sessions (--target {target.name})")
        )


def _per_target(targets: list, attribute: str) -> str:  # noqa: ANN001
    """'600, --target field: 900': the first target's value, then the others'."""
    first, *others = targets
    return ", ".join(
        [str(getattr(first, attribute))]
        + [f"--target {t.name}: {getattr(t, attribute)}" for t in others]
    )


def _lean_text(lean: tuple[float, float] | None) -> str:
    return "none" if lean is None else ",".join(f"{v:g}" for v in lean)


def lean_setting(
    text: str | None, default: tuple[float, float] | None
) -> tuple[float, float] | None:
    """``--lean BOW,SIDE`` [deg] (or ``0``: none) -> SimulationSettings.lean_sweep_deg;
    None: the target's ``default``."""
    from calibrate.exceptions import CalibrationError

    if text is None:
        return default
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


def check_out(args: argparse.Namespace, files: tuple[str, ...]) -> None:
    """Refuse to replace an existing dataset without ``--force``, or any input file (the
    target writes ``files``)."""
    from robot_description.plumbing.files import OutputError, refuse_inputs

    out = Path(args.out)
    if (out / "dataset.yaml").exists() and not args.force:
        raise OutputError(
            f"--out {out}: holds a dataset already; pass --force to replace it, or choose "
            "another folder"
        )
    inputs = [args.truth, args.robot, args.config, args.plan]
    for name in files:
        refuse_inputs(out / name, inputs)


def _cameras(text: str | None, robot):  # noqa: ANN001, ANN202
    """``--cameras top,bottom`` -> {name: intrinsics} (None: a one-camera robot's v1 dataset)."""
    from calibrate.exceptions import CalibrationError
    from calibrate.simulation.settings import default_camera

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

    from calibrate import registry
    from calibrate.exceptions import CalibrationError
    from calibrate.simulation.camera_error import parse_camera_error
    from calibrate.simulation.settings import SimulationSettings
    from calibrate.simulation.truth import paper_truth, random_truth
    from calibrate.targets.base import SimulationRequest
    from robot_description.model import RobotModel
    from robot_description.offsets import read_offsets

    target = registry.get(args.target)
    check_out(args, target.simulation_files)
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
    trajectory, frames = _trajectory(args, robot, interval, target.default_frames)
    settings = SimulationSettings(
        n_frames=frames,
        frame_interval=interval,
        render=args.render,
        camera_error=parse_camera_error(args.camera_error),
        noise_px=args.noise_px,
        false_positive_rate=args.false_frac,
        false_kind=args.false_kind,
        orientation=args.orientation,
        seed=args.seed,
        latency=args.latency,
        rolling_shutter=args.rolling_shutter,
        joint_rate=args.joint_rate,
        lean_sweep_deg=lean_setting(args.lean, target.default_lean_deg),
    )
    outcome = target.simulate(
        SimulationRequest(
            robot=robot,
            truth=truth,
            settings=settings,
            out=Path(args.out),
            trajectory=trajectory,
            cameras=_cameras(args.cameras, robot),
            robot_reference=str(args.robot),
            config_reference=args.config,
            options=args,
        )
    )
    show(outcome, args.json)
    return 0


def _trajectory(args: argparse.Namespace, robot, interval: float, default_frames: int):  # noqa: ANN001, ANN202
    """``--plan``'s trajectory (None: the built-in sweep) and the number of frames."""
    frames = default_frames if args.frames is None else args.frames
    if args.plan is None:
        return None, frames
    from calibrate.output.plan import PlanError, frames_of, read_waypoints

    trajectory = read_waypoints(args.plan, robot)
    most = frames_of(trajectory.duration, 1.0 / interval)
    frames = most if args.frames is None else args.frames
    if frames > most:
        raise PlanError(
            f"--frames {frames}: the plan {args.plan} lasts {trajectory.duration:g} s, "
            f"{most} frames at {1.0 / interval:g} Hz"
        )
    return trajectory, frames
