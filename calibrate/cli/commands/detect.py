"""``ipmcal detect``: detect the carpet's markers in a dataset's images -> detections.csv."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from calibrate.cli.options import add_json_argument, print_json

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
    from calibrate.targets.carpet.detect import detect_dataset
    from calibrate.targets.field.session import is_field_dataset

    if is_field_dataset(args.dataset):
        from calibrate.targets.field import cli as _field

        return _field.detect(args)

    # a progress line on a terminal only; -v logs the counts and timings instead
    progress = sys.stderr.isatty()
    _, report = detect_dataset(args.dataset, workers=args.workers, progress=progress)
    out = args.dataset / "detections.csv"
    if args.json:
        print_json({"detections_file": str(out), **report.to_mapping()})
        return 0
    print(report.summary())
    print(f"wrote {out}")
    return 0
