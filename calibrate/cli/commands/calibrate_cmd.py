"""``ipmcal calibrate``: find the offsets of a dataset; write calibration.yaml + calibrated.urdf."""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from calibrate.cli.options import print_json
from calibrate.exceptions import ImplausibleResultError

if TYPE_CHECKING:
    from calibrate.session.dataset import Dataset

HELP = "calibrate the IPM offsets from a dataset; writes calibration.yaml and calibrated.urdf"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate.pipeline import DEFAULT_PLAUSIBILITY_DEG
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
        "--residual",
        choices=("ground", "image"),
        default="ground",
        help="fit ground errors [m] (the paper) or reprojection errors [px]",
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
        "--f-scale",
        type=float,
        default=None,
        help="the robust loss's scale, [m] (ground residuals) or [px] (image residuals) "
        "(default: from the residuals, re-estimated until stable)",
    )
    parser.add_argument(
        "--global-start",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="start the local solver from the best of a coarse global stage (robust LM from "
        "the start and from zero on a subsample of the frames; default on, off with --paper)",
    )
    parser.add_argument(
        "--paper",
        action="store_true",
        help="exactly the paper's procedure: one 2-sigma outlier pass at x = 0, linear loss, "
        "Nelder-Mead from x = 0, no refinement (conflicting options are an error)",
    )
    parser.add_argument(
        "--outlier-passes",
        type=int,
        default=None,
        help="2-sigma passes (1 = the paper's single pass; default: until stable, 1 with --paper)",
    )
    parser.add_argument(
        "--outlier-sigmas", type=float, default=None, help="k of the k-sigma rule (default 2)"
    )
    parser.add_argument(
        "--rule-in-fit",
        action="store_true",
        default=None,
        help="fit the robust loss on the outlier rule's inliers only (the default before "
        "2026-12-15; default: every detection with a ground point, the rule for the paper's "
        "numbers and figures; least squares and --paper always use the rule)",
    )
    parser.add_argument(
        "--refine",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="redo the outlier removal near the solution and solve again "
        "(default on; --no-refine: the paper's procedure)",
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
    field = parser.add_argument_group("field datasets (target: field)")
    field.add_argument(
        "--estimate-placement",
        choices=("auto", "xyz", "xy", "none"),
        default="auto",
        help="placement errors to estimate: auto (x, y, and yaw where the data tell it apart "
        "from the robot's yaw offset), xyz, xy or none",
    )
    field.add_argument(
        "--fix-offsets",
        default=None,
        metavar="FILE",
        help="hold offsets at the values of an offsets file / calibration.yaml (e.g. neck_yaw "
        "from a carpet calibration) instead of estimating them",
    )
    field.add_argument(
        "--fix-only",
        type=parse_offset_list,
        default=None,
        metavar="NAMES",
        help="with --fix-offsets: hold only these (comma-separated) of the file's offsets",
    )


#: What ``ipmcal calibrate`` writes into its ``--out`` folder: the run owns these and
#: replaces them all at once; anything else in the folder is kept.
OUTPUTS = ("calibration.yaml", "calibrated.urdf", "report.md", "figures")


def check_out(out: str | Path, dataset: Dataset, robot: str | None, config: str | None) -> None:
    """Refuse an ``--out`` that is the dataset's folder or would replace a robot file read."""
    from robot_description.plumbing.files import OutputError, refuse_inputs, same_file

    if dataset.root is not None and same_file(out, dataset.root):
        raise OutputError(f"--out {out}: is the dataset's directory; choose another folder")
    files = [robot, config]
    if dataset.root is not None:
        files += [dataset.resolve(p) for p in (dataset.robot_urdf, dataset.robot_config) if p]
    for name in OUTPUTS:
        refuse_inputs(Path(out) / name, files)


def fixed_offsets(text: str | None, path: str | None) -> dict[str, float] | None:
    """``--fix`` / ``--fix-from`` -> offset name -> held value [rad] (None: none held)."""
    from robot_description.exceptions import OffsetError
    from robot_description.offsets import check_offset_names, read_offsets

    if text is None and path is None:
        return None
    known = read_offsets(path) if path is not None else {}
    if text is None:
        return known
    fixed: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        name, _, value = part.partition("=")
        name = name.strip()
        if value.strip():
            try:
                degrees = float(value)
            except ValueError:
                degrees = math.nan
            if not math.isfinite(degrees):
                raise OffsetError(f"--fix {part}: expected NAME=DEGREES, got {value.strip()!r}")
            fixed[name] = math.radians(degrees)
        elif path is not None:
            if name not in known:
                raise OffsetError(
                    f"--fix {name}: not in --fix-from {path} (it has {', '.join(known)})"
                )
            fixed[name] = known[name]
        else:
            fixed[name] = 0.0
    check_offset_names(fixed, "--fix")
    if not fixed:
        raise OffsetError("--fix: no offset named")
    return fixed


def run(args: argparse.Namespace) -> int:
    from calibrate.cli.commands.report import simulation_truth
    from calibrate.output.report import write_report
    from calibrate.pipeline import calibrate_dataset, summary_table, write_results
    from calibrate.session.reader import load_dataset
    from calibrate.solve.outliers import OutlierRule
    from calibrate.targets.field.session import is_field_dataset
    from robot_description.plumbing.files import output_folder

    if is_field_dataset(args.dataset):
        from calibrate.targets.field import cli as _field

        return _field.calibrate(args)
    start = time.perf_counter()
    dataset = load_dataset(args.dataset)
    log.info(
        "dataset %s: %d frames, %d detections, orientation %s (%.1f s)",
        args.dataset, len(dataset.frames), len(dataset.detections), dataset.orientation,
        time.perf_counter() - start,
    )  # fmt: skip
    check_out(args.out, dataset, args.robot, args.config)
    passes = 1 if args.paper and args.outlier_passes is None else args.outlier_passes
    sigmas = 2.0 if args.outlier_sigmas is None else args.outlier_sigmas
    run_ = calibrate_dataset(
        dataset,
        method=args.method,
        offsets=args.offsets,
        rule=OutlierRule(sigmas=sigmas, passes=passes),
        residual=args.residual,
        loss=args.loss,
        robot=args.robot,
        config=args.config,
        plausibility_limit_deg=args.plausibility_deg,
        refine=args.refine,
        f_scale=args.f_scale,
        global_stage=args.global_start,
        paper=args.paper,
        time_offset=args.time_offset,
        fixed=fixed_offsets(args.fix, args.fix_from),
        rule_in_fit=args.rule_in_fit,
    )
    result = run_.result
    log.info(
        "outliers: %d of %d detections removed, %d used; %d fitted",
        run_.problem.n_removed, len(dataset.detections), run_.problem.n_detections,
        run_.fitted.n_detections,
    )  # fmt: skip
    log.info(
        "solve: %s, loss %s, %d iterations, %d evaluations, %.2f s, %s",
        result.method, result.loss, result.iterations, result.evaluations, result.seconds,
        "converged" if result.success else f"not converged ({result.message})",
    )  # fmt: skip
    log.info(
        "offsets [deg]: %s",
        ", ".join(f"{k} {math.degrees(v):+.4f}" for k, v in result.offsets.items()),
    )
    dataset_path = str(Path(args.dataset).resolve())
    out = Path(args.out)

    def report(folder: Path) -> Path:
        truth = simulation_truth(dataset)
        return write_report(run_, folder, truth=truth, source=dataset_path).markdown

    try:
        implausible: ImplausibleResultError | None = None
        # everything goes to a fresh folder that replaces --out at the end (old and new
        # never mix; an interrupted run leaves the previous result)
        with output_folder(out, OUTPUTS) as folder:
            try:
                written = write_results(
                    run_,
                    folder,
                    accept_implausible=args.accept_implausible,
                    dataset_path=dataset_path,
                    shown_dir=out,
                )
            except ImplausibleResultError as error:
                implausible, written = error, {}
            if args.report:  # an implausible result is when the report is most needed
                written["report"] = report(folder)
        paths = {key: out / path.relative_to(folder) for key, path in written.items()}
        log.info(
            "wrote %s (%.1f s in all)",
            ", ".join(str(p) for p in paths.values()), time.perf_counter() - start,
        )  # fmt: skip
        if implausible is not None:
            raise implausible
    finally:
        if args.json:
            print_json(run_.to_mapping(dataset_path))
        else:
            print(summary_table(run_))
    if not args.json:
        print(f"\nwrote {', '.join(str(p) for p in paths.values())}")
    if args.strict and not run_.selfcheck.passed:
        print(f"ipmcal calibrate: error: {run_.selfcheck.message} (--strict)", file=sys.stderr)
        return 2
    return 0
