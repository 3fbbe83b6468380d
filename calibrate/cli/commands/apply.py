"""``ipmcal apply``: write the calibrated URDF for an offsets file, and beside it the
camera_info file of each camera whose intrinsics a calibration.yaml refined."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from calibrate.cli.options import add_json_argument, offsets_json, print_json

if TYPE_CHECKING:
    from ipm.camera import CameraModel

HELP = (
    "fold an offsets file (offsets.yaml or calibration.yaml) into a calibrated URDF (and "
    "write a calibration's refined intrinsics beside it)"
)

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("offsets", help="offsets.yaml or calibration.yaml")
    parser.add_argument(
        "--robot",
        default=None,
        help="URDF path or bundled robot name (default: the robot of calibration.yaml)",
    )
    parser.add_argument(
        "--config",
        default=None,
        help="robot config YAML (robot-config v1; default: the one of calibration.yaml)",
    )
    parser.add_argument(
        "--out",
        required=True,
        help="calibrated URDF to write (a calibration.yaml's refined intrinsics go beside it: "
        "camera.yaml, or camera_<name>.yaml with several cameras)",
    )
    parser.add_argument(
        "--plausibility-deg",
        type=float,
        default=None,
        help="largest plausible |offset| [deg] (default: as ipmcal calibrate's, "
        "the DEFAULT_PLAUSIBILITY_DEG of calibrate/results.py)",
    )
    parser.add_argument(
        "--accept-implausible",
        action="store_true",
        help="write the URDF even with offsets beyond the plausibility limit",
    )
    add_json_argument(parser, "the URDF (and camera files) written and the offsets [deg, m]")


def _model(args: argparse.Namespace, offsets: dict[str, float]):  # noqa: ANN202
    """The robot of ``--robot``/``--config``, else the ``robot_config`` of a calibration.yaml."""
    from robot_description.config import config_from_mapping
    from robot_description.exceptions import OffsetError
    from robot_description.model import RobotModel
    from robot_description.plumbing.safe_yaml import read_yaml

    if args.robot is not None or args.config is not None:
        return RobotModel.load(args.robot, args.config, offsets=list(offsets))
    path = Path(args.offsets)
    mapping = read_yaml(path, OffsetError)
    robot_config = mapping.get("robot_config") if isinstance(mapping, dict) else None
    if robot_config is None:
        raise OffsetError(
            f"{path}: no 'robot_config' (an offsets file, not a calibration.yaml): "
            "give the robot with --robot URDF|NAME (and --config FILE)"
        )
    config = config_from_mapping(robot_config, f"{path}: key 'robot_config'", path.parent)
    log.info("robot from %s: %s", path, config.urdf)
    return RobotModel(config, offsets=list(offsets))


def check_plausible(offsets: dict[str, float], args: argparse.Namespace) -> None:
    """The plausibility limit of ``ipmcal calibrate``: refuse beyond it unless
    ``--accept-implausible`` (a typo of 1e9 deg must not become a URDF)."""
    from calibrate.exceptions import ImplausibleResultError
    from calibrate.results import DEFAULT_PLAUSIBILITY_DEG, implausible_offsets, implausible_text

    limit = DEFAULT_PLAUSIBILITY_DEG if args.plausibility_deg is None else args.plausibility_deg
    bad = implausible_offsets(offsets, limit)
    if bad and not args.accept_implausible:
        raise ImplausibleResultError(
            f"{args.offsets}: implausible offsets ({implausible_text(bad, limit)}): no URDF "
            "written; check the file or pass --accept-implausible"
        )
    if bad:
        log.warning("implausible offsets written (--accept-implausible): %s", ", ".join(bad))


def _camera_files(
    args: argparse.Namespace, inputs: list[str | Path | None]
) -> dict[str, tuple[Path, CameraModel]]:
    """{camera: (path, CameraModel)} of the refined intrinsics of ``args.offsets`` (a
    calibration.yaml), beside ``--out``; a file that is an input is refused."""
    from ipm.refined_intrinsics import camera_info_files, read_refined_intrinsics
    from robot_description.plumbing.files import refuse_inputs

    refined = read_refined_intrinsics(args.offsets)
    names = camera_info_files(refined)
    files = {name: (Path(args.out).parent / names[name], model) for name, model in refined.items()}
    for path, _ in files.values():
        refuse_inputs(path, [*inputs, args.out], what="camera file")
    return files


def run(args: argparse.Namespace) -> int:
    from ipm.camera_files import write_camera_info
    from robot_description.export import export_calibrated_urdf
    from robot_description.offsets import read_offsets, shown_offset
    from robot_description.plumbing.files import refuse_inputs

    refuse_inputs(args.out, [args.offsets, args.robot, args.config])
    offsets = read_offsets(args.offsets)
    log.info("offsets from %s: %s", args.offsets, ", ".join(offsets))
    check_plausible(offsets, args)
    model = _model(args, offsets)
    refuse_inputs(args.out, [model.config.urdf])
    cameras = _camera_files(args, [args.offsets, args.robot, args.config, model.config.urdf])
    export_calibrated_urdf(model, offsets, args.out)
    log.info("wrote %s", args.out)
    # the URDF carries the extrinsics, the camera files the refined intrinsics
    for name, (path, camera) in cameras.items():
        write_camera_info(path, camera, name)
        log.info("wrote %s (the refined intrinsics of camera %r)", path, name)
    if args.json:
        print_json(
            {
                "urdf": str(args.out),
                "robot": str(model.config.urdf),
                **offsets_json(offsets),
                # the camera files of the refined intrinsics (absent: none refined)
                **(
                    {"camera_info": {name: str(path) for name, (path, _) in cameras.items()}}
                    if cameras
                    else {}
                ),
            }
        )
        return 0
    shown = ", ".join(f"{name} {shown_offset(name, value)}" for name, value in offsets.items())
    print(f"wrote {args.out} ({shown})")
    if cameras:
        paths = ", ".join(str(path) for path, _ in cameras.values())
        print(f"wrote {paths} (the refined intrinsics of {args.offsets})")
    return 0
