"""``ipmcal detect``: detect the carpet's markers in a dataset's images -> detections.csv."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from calibrate.detect import detect_dataset

HELP = "detect ArUco markers in DATASET_DIR/images and write DATASET_DIR/detections.csv"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET_DIR", help="dataset directory")
    parser.add_argument(
        "--workers", type=int, default=1, metavar="N", help="detection processes (default 1)"
    )


def run(args: argparse.Namespace) -> int:
    progress = sys.stderr.isatty() or getattr(args, "verbose", 0) > 0
    _, report = detect_dataset(args.dataset, workers=args.workers, progress=progress)
    print(report.summary())
    print(f"wrote {args.dataset / 'detections.csv'}")
    return 0
