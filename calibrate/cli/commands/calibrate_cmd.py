"""``ipmcal calibrate``: find the offsets of a dataset; write calibration.yaml + calibrated.urdf."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from calibrate.cli.options import fixed_offsets, print_json, refuse_foreign_options

if TYPE_CHECKING:
    from calibrate.session.dataset import Dataset

HELP = "calibrate the IPM offsets from a dataset; writes calibration.yaml and calibrated.urdf"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate import registry
    from calibrate.results import DEFAULT_PLAUSIBILITY_DEG
    from calibrate.solve.solvers import LOSSES, METHODS, ROBUST_LOSS
    from robot_description.offsets import parse_offset_list

    parser.add_argument("dataset", help="dataset directory (dataset v1 or v2)")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument(
        "--method", choices=METHODS, default=None, help="solver (default lm; --paper: nelder-mead)"
    )
    parser.add_argument(
        "--offsets",
        type=parse_offset_list,
        default=None,
        help="comma-separated offset set (default: the robot config's)",
    )
    parser.add_argument(
        "--fix",
        default=None,
        metavar="NAME[=DEG],...",
        help="camera-only mode: hold these offsets at the given degrees (default: the "
        "--fix-from file's value, else 0: the URDF already carries them), not estimated",
    )
    parser.add_argument(
        "--fix-from",
        default=None,
        metavar="CALIBRATION_YAML",
        help="hold the offsets of an earlier calibration.yaml (or offsets.yaml) at its values "
        "(with --fix: only those named), e.g. a new camera against known torso offsets",
    )
    parser.add_argument(
        "--loss",
        choices=("auto", *LOSSES),
        default=None,
        help=f"loss of the fit (default auto: {ROBUST_LOSS} with its scale from the residuals; "
        "linear: least squares, the paper's J; the others are scaled from the residuals too "
        "unless --f-scale)",
    )
    parser.add_argument(
        "--robot", default=None, help="override the dataset's robot (URDF or bundled name)"
    )
    parser.add_argument("--config", default=None, help="override the dataset's robot config")
    parser.add_argument(
        "--time-offset",
        type=float,
        default=None,
        metavar="SECONDS",
        help="fix the camera's time offset (image exposure = stamp + SECONDS; negative when "
        "image stamps are late; needs joints.csv); default: estimated with the offsets when "
        "the dataset has joints.csv, else 0",
    )
    parser.add_argument("--plausibility-deg", type=float, default=DEFAULT_PLAUSIBILITY_DEG)
    parser.add_argument(
        "--accept-implausible",
        action="store_true",
        help="write the URDF even with implausible offsets",
    )
    parser.add_argument(
        "--json", action="store_true", help="print calibration.yaml's content as JSON"
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit 2 when the self-check fails (robust, linear and held-out fits disagree "
        "by more than 3 s.e.), after writing the results",
    )
    parser.add_argument(
        "--report",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write report.md and figures/ (default on; --no-report to skip)",
    )
    users: dict[str, list[str]] = {}  # group -> the targets that take its options
    for name in registry.names():
        users.setdefault(registry.get(name).calibrate_options, []).append(name)
    for key, names in users.items():
        group = parser.add_argument_group(
            f"{' and '.join(names)} datasets (target: {', '.join(names)})"
        )
        registry.get(names[0]).add_calibrate_arguments(group)
        _GROUPS[key] = (tuple(names), list(group._group_actions))


#: Each group of target options: the targets that take them, and their argparse actions.
_GROUPS: dict[str, tuple[tuple[str, ...], list[argparse.Action]]] = {}


def check_out(
    out: str | Path,
    dataset: Dataset,
    robot: str | None,
    config: str | None,
    outputs: tuple[str, ...],
) -> None:
    """Refuse an ``--out`` that is the dataset's folder or whose ``outputs`` (what the
    command writes there) would replace a robot file read."""
    from robot_description.plumbing.files import OutputError, refuse_inputs, same_file

    if dataset.root is not None and same_file(out, dataset.root):
        raise OutputError(f"--out {out}: is the dataset's directory; choose another folder")
    files = [robot, config]
    if dataset.root is not None:
        files += [dataset.resolve(p) for p in (dataset.robot_urdf, dataset.robot_config) if p]
    for name in outputs:
        # a pattern (camera_*.yaml) replaces the entries of --out it matches
        for path in sorted(Path(out).glob(name)) if "*" in name else [Path(out) / name]:
            refuse_inputs(path, files)


def run(args: argparse.Namespace) -> int:
    from calibrate import registry
    from calibrate.session.target import dataset_target
    from robot_description.plumbing.files import output_folder

    target = registry.get(dataset_target(args.dataset))
    refuse_foreign_options(args, target.name, _GROUPS)
    session = target.load(args.dataset)
    check_out(args.out, session.dataset, args.robot, args.config, target.calibration_outputs)
    args.held = fixed_offsets(args.fix, args.fix_from)  # camera-only mode
    calibrated = target.calibrate(session, args)
    out = Path(args.out)
    written: dict[str, Path] = {}
    try:
        # everything goes to a fresh folder that replaces --out at the end (old and new
        # never mix; an interrupted run leaves the previous result)
        with output_folder(out, target.calibration_outputs) as folder:
            written, implausible = calibrated.write(
                folder, accept_implausible=args.accept_implausible, shown_dir=out,
                report=args.report,
            )  # fmt: skip
            written = {key: out / path.relative_to(folder) for key, path in written.items()}
        log.info("wrote %s", ", ".join(str(p) for p in written.values()))
        if implausible is not None:
            raise implausible
    finally:
        if args.json:
            print_json(calibrated.mapping)
        else:
            print(calibrated.summary())
    if not args.json:
        print(f"\nwrote {', '.join(str(p) for p in written.values())}")
    if args.strict and not calibrated.selfcheck_passed:
        print(f"ipmcal calibrate: error: {calibrated.selfcheck_message} (--strict)", file=sys.stderr)
        return 2
    return 0
