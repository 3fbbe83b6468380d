"""``ipmcal report CALIBRATION_DIR``: rebuild the report from a saved calibration.

Reads ``CALIBRATION_DIR/calibration.yaml`` (written by ``ipmcal calibrate``),
loads the dataset it names, rebuilds the calibration problem exactly (same
robot config, outlier rule and outlier selection point) at the saved offsets
(:func:`calibrate.pipeline.rebuild_run`; the cameras with the refined intrinsics
the calibration wrote, said in one line) and writes ``report.md`` and
``figures/`` (to ``--out``, default the same directory). Nothing is re-solved
except the self-check's fits.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from calibrate.cli.options import add_json_argument, show

if TYPE_CHECKING:
    pass

HELP = "rebuild report.md and its figures from a calibration directory (ipmcal calibrate --out)"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("calibration_dir", help="directory with calibration.yaml")
    parser.add_argument("--out", default=None, help="output directory (default: CALIBRATION_DIR)")
    add_report_options(parser)
    add_json_argument(parser, "the files written and the calibration it rebuilt")


def add_report_options(parser: argparse.ArgumentParser) -> None:
    """``--holdout`` and ``--holdout-fraction`` (shared with ``ipmcal calibrate``)."""
    from calibrate.assess.validation import SPLITS

    parser.add_argument(
        "--holdout",
        choices=(*SPLITS, "none"),
        default="markers",
        help="held-out validation: leave out markers (default), neck poses, or none",
    )
    parser.add_argument(
        "--holdout-fraction",
        type=float,
        default=0.2,
        help="share held out, in (0, 0.5] (default 0.2: every 5th)",
    )


def run(args: argparse.Namespace) -> int:
    from calibrate import registry
    from calibrate.results import read_mapping, refined_from_mapping, saved_target
    from calibrate.targets.base import Outcome

    mapping, path = read_mapping(args.calibration_dir)
    target = registry.get(saved_target(mapping))
    refined = [camera.name for camera in refined_from_mapping(mapping, str(path))]
    outcome = target.report(Path(args.calibration_dir), mapping, args)
    if refined:  # the rebuilt problem's cameras have the refined intrinsics
        outcome = Outcome(
            (*outcome.lines, f"intrinsics: the refined ones of {path} ({', '.join(refined)})"),
            {**outcome.mapping, "refined_intrinsics": refined},
        )
    show(outcome, args.json)
    return 0
