"""``ipmcal from-bag``: a dataset (images, frames.csv, joints.csv, imu.csv, detections.csv)
from a ROS 2 bag."""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from calibrate.cli.options import add_json_argument, print_json
from calibrate.exceptions import DatasetError

if TYPE_CHECKING:
    from calibrate.session.dataset import Placement
    from calibrate.session.rosbag.importer import BagImportSettings
    from calibrate.session.rosbag.report import BagImport
    from calibrate.targets.carpet.detect import DetectionReport

HELP = "read a ROS 2 bag (sqlite3 or MCAP) into a dataset, then detect the markers"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate.session.rosbag.importer import DEFAULT_MAX_PAIRING_GAP
    from calibrate.session.rosbag.series import ORIENTATION_MODES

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
        "--camera",
        action="append",
        default=None,
        metavar="FILE | NAME:IMAGE_TOPIC:INFO_TOPIC",
        help="camera_info YAML instead of a CameraInfo topic; or, repeated, one camera of a "
        "robot with several (its name in the robot config, its image and CameraInfo topics, "
        "e.g. top:/top/image_raw:/top/camera_info; INFO_TOPIC may be a camera_info file): a "
        "dataset v2 with images/<camera>/",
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
        "--joint-stream",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write the JointState samples as joints.csv (dataset v2; calibrate then "
        "estimates the camera's latency); default on",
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
    add_json_argument(parser, "what was read, paired, written and detected")


def parse_placement(text: str) -> Placement:
    """``x,y,yaw`` [m, m, rad] -> Placement; DatasetError on anything else."""
    from calibrate.session.dataset import Placement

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


def _mapping(result: BagImport, detection: DetectionReport | None) -> dict[str, Any]:
    """``--json``: the import as plain types."""
    import numpy as np

    def gaps(values: np.ndarray) -> dict[str, float] | None:
        if len(values) == 0:
            return None
        return {"median_s": float(np.median(values)), "max_s": float(np.max(values))}

    pairing = result.pairing
    return {
        "dataset": str(result.dataset_dir),
        "bag": str(result.bag),
        "topics": dict(result.topics),
        "image_type": result.image_type,
        "orientation": result.orientation,
        "images": result.images,
        "frames": result.frames,
        "pairing": {
            "joint_gap": gaps(pairing.joint_gap),
            "imu_gap": gaps(pairing.imu_gap),
            "max_gap_s": float(pairing.max_gap),
            "left_out": dict(pairing.left_out),
        },
        "dropped_samples": dict(result.dropped_samples),
        "ignored_joints": list(result.ignored_joints),
        "joint_samples": result.joint_samples,
        "detection": None if detection is None else detection.to_mapping(),
    }


#: What ``ipmcal from-bag`` writes into DATASET_DIR: replaced together on a rerun (--force).
BAG_OUTPUTS = (
    "dataset.yaml", "carpet.yaml", "frames.csv", "detections.csv", "imu.csv", "joints.csv",
    "images", "robot.urdf",
)  # fmt: skip


def _import_settings(
    args: argparse.Namespace, placement: Placement | None, progress: bool
) -> BagImportSettings:
    """The import's settings from the command line, into a fresh output folder."""
    from calibrate.session.rosbag.importer import BagImportSettings
    from calibrate.session.rosbag.topics import BagTopics, parse_bag_camera

    camera_file, cameras = None, None
    given = args.camera or []
    if len(given) == 1 and given[0].count(":") != 2:
        camera_file = given[0]  # one camera: its intrinsics file
    elif given:
        cameras = [parse_bag_camera(text) for text in given]
    return BagImportSettings(
        topics=BagTopics(
            image=args.image_topic,
            camera_info=args.camera_info_topic,
            joints=args.joint_topic,
            imu=args.imu_topic,
        ),
        robot=args.robot,
        config=args.config,
        camera=camera_file,
        cameras=tuple(cameras or ()),
        orientation=args.orientation,
        max_pairing_gap=args.max_pairing_gap,
        placement=placement,
        skip_unpaired=args.skip_unpaired,
        ignore_unknown_joints=args.ignore_unknown_joints,
        overwrite=True,  # the fresh folder is empty; --force was checked on DATASET_DIR
        progress=progress,
        joint_stream=args.joint_stream,
    )


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from calibrate.session.rosbag.importer import check_out_dir, check_settings, import_bag
    from calibrate.targets.carpet.detect import detect_dataset
    from calibrate.targets.carpet.layout import default_carpet, load_carpet
    from robot_description.plumbing.files import output_folder

    start = time.perf_counter()
    placement = parse_placement(args.placement) if args.placement is not None else None
    # a progress line on a terminal only; -v logs the counts and timings instead
    progress = sys.stderr.isatty()
    check_out_dir(Path(args.out), args.force)  # a non-empty DATASET_DIR needs --force
    settings = _import_settings(args, placement, progress)
    detection = None
    # the dataset (and its detections) go to a fresh folder that replaces DATASET_DIR at the
    # end: a failed or interrupted import leaves the previous dataset whole, a rerun leaves
    # no image of the previous one (the folder is a sibling: relative paths stay right)
    with output_folder(args.out, BAG_OUTPUTS) as folder:
        check_settings(settings)  # contradicting options are refused before the carpet is read
        layout = default_carpet() if args.carpet is None else load_carpet(args.carpet)
        result = import_bag(args.bag, folder, layout, settings)
        if args.detect:
            _, detection = detect_dataset(folder, workers=args.workers, progress=progress)
    result = dataclasses.replace(result, dataset_dir=Path(args.out))
    log.info(
        "%s: %d frames from %d images (%.1f s)",
        args.out, result.frames, result.images, time.perf_counter() - start,
    )  # fmt: skip
    if args.json:
        print_json(_mapping(result, detection))
        return 0
    print(result.summary())
    if detection is not None:
        print(detection.summary())
    print(f"wrote {args.out}; next: ipmcal calibrate {args.out} --out CALIBRATION_DIR")
    return 0
