"""``ipmcal robot``: show the frames, neck joints and offsets found for a robot."""

from __future__ import annotations

import argparse
import logging
import time

from calibrate.cli.options import print_json

HELP = "show the camera, IMU and sole frames, neck joints and offsets of a robot"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "robot",
        nargs="?",
        default=None,
        help="URDF path or bundled name (default: the --config's own urdf, else kidsize)",
    )
    parser.add_argument("--config", default=None, help="robot config YAML (robot-config v1)")
    parser.add_argument("--json", action="store_true", help="print the resolved config as JSON")


def run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    from robot_description.config import resolve_config
    from robot_description.model import RobotModel

    log.debug("imports: %.2f s", time.perf_counter() - start)
    # no URDF given: a config names its own (checking it against kidsize would be wrong)
    robot = "kidsize" if args.robot is None and args.config is None else args.robot
    config = resolve_config(robot, args.config)
    log.info("robot config: %s (URDF %s)", config.source, config.urdf)
    model = RobotModel(config)
    log.info(
        "model: %d moving joints, offsets %s (%.2f s)",
        len(model.joint_names), ", ".join(model.offsets), time.perf_counter() - start,
    )  # fmt: skip
    if args.json:
        print_json(config.to_mapping())
        return 0
    rows = [
        ("URDF", str(config.urdf)),
        ("config", config.source),
        ("torso frame", config.torso_frame),
        (
            "IMU frame",
            config.imu + (" (the torso: no IMU link)" if config.imu == config.torso_frame else ""),
        ),
        *(
            [("camera frame", f"{config.camera_frame} ({config.camera_convention})")]
            if not config.cameras
            else [
                (f"camera {c.name}", f"{c.frame} ({c.convention})") for c in config.camera_specs
            ]
        ),
        (
            "sole frames",
            ", ".join(config.sole_frames)
            + f"  offset [{', '.join(f'{v:.4g}' for v in config.sole_offset)}] m",
        ),
        ("neck yaw joint", config.neck_yaw_joint or "none"),
        ("neck pitch joint", config.neck_pitch_joint or "none"),
        (
            "offsets",
            ", ".join(config.offsets)
            + (
                "  (candidates: calibration keeps those the data can tell apart)"
                if config.offsets_auto
                else ""
            ),
        ),
        ("moving joints", f"{len(model.joint_names)} (Pinocchio nq {model.plain_model.nq})"),
        ("fixed joints", ", ".join(f"{k}={v}" for k, v in config.fixed_joints.items()) or "none"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    for note in config.notes:
        print(f"guessed: {note}")
    return 0
