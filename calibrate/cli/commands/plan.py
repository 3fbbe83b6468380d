"""``ipmcal plan``: a head (or waist) trajectory to record, and what it will determine.

Writes ``--out/waypoints.csv`` (time [s], joint angles [rad]),
``--out/trajectory.yaml`` (a ROS 2 trajectory_msgs/msg/JointTrajectory) and
``--out/plan.yaml`` (the rows, speeds and the predicted standard error of
every offset). See docs/plan.md.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from calibrate.cli.options import add_json_argument, add_robot_arguments, print_json

HELP = "plan a head sweep over the carpet and predict each offset's standard error"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate.output.plan import DEFAULT_FRAME_RATE, DEFAULT_ROWS, MIN_MARKERS

    add_robot_arguments(parser, required=False)
    parser.add_argument("--carpet", default=None, help="carpet.yaml (default: the paper's carpet)")
    parser.add_argument(
        "--camera",
        default=None,
        help="the camera's intrinsics: a ROS camera_info / camera_calibration YAML or an OpenCV "
        "file (default: the simulator's 640x480, 67 deg camera)",
    )
    parser.add_argument("--out", required=True, help="output directory (the plan's three files)")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="SECONDS",
        help="length of the recording; longer is more accurate (s.e. ~ 1/sqrt(duration)); "
        "default: the shortest predicted to bring every offset to 0.02 deg (3 s.e.), 20..40 s "
        "(40 s: the demo's sweep)",
    )
    parser.add_argument(
        "--frame-rate",
        type=float,
        default=DEFAULT_FRAME_RATE,
        metavar="HZ",
        help=f"images per second the recording keeps (default {DEFAULT_FRAME_RATE:g}); "
        "the prediction counts these frames and assumes their errors independent",
    )
    parser.add_argument(
        "--per-frame-joints",
        action="store_true",
        help="predict for one joint reading per frame (dataset version 1) instead of a joint "
        "stream (JointState in the bag, dataset version 2 joints.csv)",
    )
    parser.add_argument(
        "--rows", type=int, default=DEFAULT_ROWS, help=f"rows of the sweep (default {DEFAULT_ROWS})"
    )
    parser.add_argument(
        "--min-markers",
        type=int,
        default=MIN_MARKERS,
        help=f"a row's yaw range ends where fewer markers are seen (default {MIN_MARKERS})",
    )
    parser.add_argument(
        "--sessions",
        type=int,
        default=2,
        help="simulated sessions the prediction averages (default 2)",
    )
    add_json_argument(parser, "plan.yaml's content and the files written")


def run(args: argparse.Namespace) -> int:
    from calibrate.output.plan import (
        PLAN_FILES,
        PlanError,
        PlanSettings,
        PredictionSettings,
        make_plan,
        write_plan,
    )
    from calibrate.targets.carpet.layout import load_carpet
    from ipm.camera import CameraModel
    from robot_description.model import RobotModel
    from robot_description.plumbing.files import refuse_inputs

    start = time.perf_counter()
    if args.sessions < 1:
        raise PlanError(f"plan: --sessions must be >= 1, got {args.sessions}")
    for name in PLAN_FILES:
        refuse_inputs(Path(args.out) / name, [args.robot, args.config, args.carpet, args.camera])
    robot = RobotModel.load(args.robot, args.config)
    carpet = load_carpet(args.carpet) if args.carpet else None
    camera = CameraModel.from_file(args.camera) if args.camera else None
    prediction = PredictionSettings(
        frame_rate=args.frame_rate,
        joint_stream=not args.per_frame_joints,
        carpet=carpet,
        camera=camera,
        seeds=tuple(range(args.sessions)),
        robot_reference=str(args.robot),
        config_reference=args.config,
    )
    plan = make_plan(
        robot,
        PlanSettings(
            duration=args.duration,
            rows=args.rows,
            min_markers=args.min_markers,
            prediction=prediction,
        ),
    )
    written = write_plan(plan, args.out)
    log.info("planned and predicted in %.1f s", time.perf_counter() - start)
    if args.json:
        print_json({"files": {k: str(v) for k, v in written.items()}, **plan.to_mapping()})
        return 0
    print(plan.summary())
    print(f"\nwrote {', '.join(str(p) for p in written.values())}")
    return 0
