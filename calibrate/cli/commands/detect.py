"""``ipmcal detect``: detect a dataset's target in its images (the carpet's markers ->
detections.csv; a field's white lines -> line_points.csv)."""

from __future__ import annotations

import argparse
from pathlib import Path

from calibrate.cli.options import add_json_argument, show

HELP = (
    "detect ArUco markers in DATASET_DIR/images and write DATASET_DIR/detections.csv "
    "(a field dataset: the white lines -> line_points.csv)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET_DIR", help="dataset directory")
    parser.add_argument(
        "--workers", type=int, default=1, metavar="N", help="detection processes (default 1)"
    )
    add_json_argument(parser, "the counts and the file written")


def run(args: argparse.Namespace) -> int:
    from calibrate import registry
    from calibrate.session.target import dataset_target

    target = registry.get(dataset_target(args.dataset))
    show(target.detect(args.dataset, args), args.json)
    return 0
