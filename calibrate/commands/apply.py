"""``ipmcal apply``: write the calibrated URDF for an offsets file."""

from __future__ import annotations

import argparse

from calibrate.commands._common import add_robot_arguments
from robot_description.export import export_calibrated_urdf
from robot_description.model import RobotModel
from robot_description.offsets import read_offsets

HELP = "fold an offsets file (offsets.yaml or calibration.yaml) into a calibrated URDF"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("offsets", help="offsets.yaml or calibration.yaml")
    add_robot_arguments(parser)
    parser.add_argument("--out", required=True, help="calibrated URDF to write")


def run(args: argparse.Namespace) -> int:
    offsets = read_offsets(args.offsets)
    model = RobotModel.load(args.robot, args.config, offsets=list(offsets))
    export_calibrated_urdf(model, offsets, args.out)
    print(f"wrote {args.out} ({', '.join(f'{k} {v:.6g} rad' for k, v in offsets.items())})")
    return 0
