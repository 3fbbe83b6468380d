"""``ipmcal demo``: the whole job on the bundled robot with simulated data.

Simulate the bundled kid-size robot on the paper's carpet with a paper-like
truth (torso roll 7 deg, camera yaw 1.4 deg, small others), render the
images, detect the markers, run the EKF on the raw IMU, calibrate, export the
calibrated URDF and print the summary. ``--fast`` skips rendering (detections
are projected marker centres plus noise): about 11 s of CPU against 27 s
(README.md, "Try it", has the measured wall times).
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys

from calibrate.cli.options import add_json_argument, show

HELP = "simulate, render, detect, EKF, calibrate and export on the bundled robot"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate import registry

    parser.add_argument(
        "--out", default="ipmcal-demo", help="output directory (default ./ipmcal-demo)"
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="no rendering: projected detections (under half the time)",
    )
    parser.add_argument(
        "--frames", type=int, default=None, help="images to simulate (default 400, --fast 1600)"
    )
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--target",
        choices=registry.names(),
        default=registry.DEFAULT_TARGET,
        help="what the robot sees (default carpet)",
    )
    parser.add_argument(
        "--field",
        action="store_true",
        help="--target field: on the kidsize field from its white lines instead of the carpet "
        "(render, detect the lines, calibrate offsets and placement; --fast: projected line "
        "points)",
    )
    add_json_argument(
        parser, "the files written and calibration.yaml's content (the steps go to stderr)"
    )


def run(args: argparse.Namespace) -> int:
    from calibrate import registry

    target = registry.get("field" if args.field else args.target)
    # with --json, stdout is the JSON object only: the step lines go to stderr
    say = functools.partial(print, file=sys.stderr if args.json else sys.stdout)
    show(target.demo(args, say), args.json)
    return 0
