"""``ipmcal from-bag``: a dataset (images, frames.csv, imu.csv, detections.csv) from a ROS 2 bag."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from calibrate.dataset import Placement
from calibrate.exceptions import DatasetError
from calibrate.rosbag import DEFAULT_MAX_PAIRING_GAP, ORIENTATION_MODES, BagTopics, import_bag

HELP = "read a ROS 2 bag (sqlite3 or MCAP) into a dataset, then detect the markers"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, metavar="BAG", help="rosbag2 directory, .db3 or .mcap")
    parser.add_argument("--out", required=True, type=Path, metavar="DATASET_DIR")
    topics = parser.add_argument_group(
        "topics", "default: the one topic of the message type in the bag"
    )
    topics.add_argument("--image-topic", help="sensor_msgs/Image or CompressedImage (raw image)")
    topics.add_argument("--camera-info-topic", help="sensor_msgs/CameraInfo")
    topics.add_argument("--joint-topic", help="sensor_msgs/JointState")
    topics.add_argument("--imu-topic", help="sensor_msgs/Imu")
    parser.add_argument(
        "--robot",
        default=None,
        help="URDF path or bundled robot name (default: the bag's /robot_description)",
    )
    parser.add_argument("--config", default=None, help="robot config YAML (robot-config v1)")
    parser.add_argument("--carpet", default=None, help="carpet.yaml (default: the paper's carpet)")
    parser.add_argument(
        "--camera", default=None, help="camera_info YAML instead of a CameraInfo topic"
    )
    parser.add_argument(
        "--orientation",
        choices=ORIENTATION_MODES,
        default="auto",
        help="IMU orientation field, raw gyro/accel through the EKF, or auto: the field when "
        "every Imu message has one (orientation_covariance[0] != -1, non-zero quaternion)",
    )
    parser.add_argument(
        "--max-pairing-gap",
        type=float,
        default=DEFAULT_MAX_PAIRING_GAP,
        metavar="SECONDS",
        help="an image needs a joint state and an IMU sample within this on both sides "
        f"(default {DEFAULT_MAX_PAIRING_GAP:g})",
    )
    parser.add_argument(
        "--placement",
        default=None,
        metavar="X,Y,YAW",
        help="feet centre on the carpet [m, m, rad] (default 0,0,0)",
    )
    parser.add_argument(
        "--skip-unpaired",
        action="store_true",
        help="leave images without samples in time out (counted) instead of failing",
    )
    parser.add_argument(
        "--ignore-unknown-joints",
        action="store_true",
        help="leave JointState names that the URDF lacks out (listed) instead of failing",
    )
    parser.add_argument(
        "--detect",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="detect the markers after writing (default on)",
    )
    parser.add_argument(
        "--workers", type=int, default=1, metavar="N", help="detection processes (default 1)"
    )
    parser.add_argument("--force", action="store_true", help="write into a non-empty DATASET_DIR")


def parse_placement(text: str) -> Placement:
    """``x,y,yaw`` [m, m, rad] -> Placement; DatasetError on anything else."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise DatasetError(
            f"--placement: expected X,Y,YAW (three finite numbers, m, m, rad), got {text!r}"
        )
    return Placement(*values)


def run(args: argparse.Namespace) -> int:
    placement = parse_placement(args.placement) if args.placement is not None else None
    progress = sys.stderr.isatty() or getattr(args, "verbose", 0) > 0
    result = import_bag(
        args.bag,
        args.out,
        topics=BagTopics(
            image=args.image_topic,
            camera_info=args.camera_info_topic,
            joints=args.joint_topic,
            imu=args.imu_topic,
        ),
        robot=args.robot,
        config=args.config,
        carpet=args.carpet,
        camera=args.camera,
        orientation=args.orientation,
        max_pairing_gap=args.max_pairing_gap,
        placement=placement,
        skip_unpaired=args.skip_unpaired,
        ignore_unknown_joints=args.ignore_unknown_joints,
        detect=args.detect,
        workers=args.workers,
        overwrite=args.force,
        progress=progress,
    )
    print(result.summary())
    print(f"wrote {args.out}; next: ipmcal calibrate {args.out} --out CALIBRATION_DIR")
    return 0
