"""``ipmcal compare OLD NEW [MORE...]``: did an offset change by more than noise?

Exit codes: 0 (compared; with ``--fail-on-change``: nothing changed), 1 with
``--fail-on-change`` when an offset changed by more than ``--limit`` combined
standard errors, 2 on bad input (one line naming the file and key).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from calibrate.cli.options import add_json_argument, print_json

HELP = "compare calibrations of one robot: each offset's change in degrees and standard errors"

#: ``--fail-on-change``: the exit code when an offset changed (2 is bad input).
CHANGED_EXIT = 1

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate.output.compare import LIMIT_SE

    parser.add_argument(
        "calibrations",
        nargs="+",
        metavar="CALIBRATION",
        help="calibration directories (written by ipmcal calibrate) or calibration.yaml files, "
        "two or more; put in time order by their calibrated_at",
    )
    parser.add_argument(
        "--limit",
        type=float,
        default=LIMIT_SE,
        help="flag a change at this many combined standard errors: the joint test's level is "
        f"the two-sided normal tail there (default {LIMIT_SE:g}: p = 0.27 %%)",
    )
    parser.add_argument(
        "--baseline",
        action="store_true",
        help="compare every calibration with the first (oldest) instead of the one before it",
    )
    parser.add_argument(
        "--plot", default=None, metavar="PNG", help="write the drift plot (offsets over time) here"
    )
    parser.add_argument(
        "--fail-on-change",
        action="store_true",
        help=f"exit {CHANGED_EXIT} when an offset changed beyond --limit (for CI on a fleet)",
    )
    add_json_argument(parser, "the calibrations, every offset's change and the verdict")


def run(args: argparse.Namespace) -> int:
    from calibrate.output.compare import compare_calibrations, drift_figure, history_table
    from calibrate.results import read_calibration
    from robot_description.plumbing.files import OutputError, atomic_path, refuse_inputs

    calibrations = [read_calibration(path) for path in args.calibrations]
    history = compare_calibrations(calibrations, limit=args.limit, baseline=args.baseline)
    plot = None
    if args.plot is not None:
        plot = Path(args.plot)
        refuse_inputs(plot, [c.source for c in calibrations], "--plot")
        if plot.is_dir():
            raise OutputError(f"--plot {plot}: is a directory; give a .png file name")
        figure = drift_figure(history)
        with atomic_path(plot) as tmp:
            figure.savefig(tmp, dpi=100, format="png")
        log.info("wrote %s", plot)
    if args.json:
        print_json({**history.to_mapping(), "plot": None if plot is None else str(plot)})
    else:
        print(history_table(history))
        if plot is not None:
            print(f"\nwrote {plot}")
    return CHANGED_EXIT if args.fail_on_change and history.changed else 0
