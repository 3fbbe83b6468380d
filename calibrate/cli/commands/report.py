"""``ipmcal report CALIBRATION_DIR``: rebuild the report from a saved calibration.

Reads ``CALIBRATION_DIR/calibration.yaml`` (written by ``ipmcal calibrate``),
loads the dataset it names, rebuilds the calibration problem exactly (same
robot config, outlier rule and outlier selection point) at the saved offsets
and writes ``report.md`` and ``figures/`` (to ``--out``, default the same
directory). Nothing is re-solved except the held-out fit.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from calibrate.cli.options import add_json_argument, degrees, print_json
from calibrate.exceptions import CalibrationError
from robot_description.plumbing.errors import IpmcalError

if TYPE_CHECKING:
    import numpy as np

    from calibrate.pipeline import CalibrationRun
    from calibrate.session.dataset import Dataset

HELP = "rebuild report.md and its figures from a calibration directory (ipmcal calibrate --out)"
CALIBRATION_FILE = "calibration.yaml"
TRUTH_FILE = "truth.yaml"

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


def _key(mapping: dict[str, Any], key: str, path: Path, kind: type | tuple[type, ...]) -> Any:
    if key not in mapping:
        raise CalibrationError(
            f"{path}: missing key '{key}' (written by an older ipmcal? rerun ipmcal calibrate)"
        )
    value = mapping[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise CalibrationError(f"{path}: key '{key}' has the wrong type: {value!r}")
    return value


def _angles(mapping: dict[str, Any], key: str, path: Path, names: tuple[str, ...]) -> np.ndarray:
    import numpy as np

    values = _key(mapping, key, path, dict)
    if list(values) != list(names):
        raise CalibrationError(f"{path}: key '{key}' must name the offsets {list(names)}")
    out = []
    for name in names:
        v = values[name]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise CalibrationError(f"{path}: key '{key}.{name}' must be a finite number [deg]")
        out.append(math.radians(float(v)))
    return np.array(out)


def simulation_truth(dataset: Dataset) -> dict[str, float] | None:
    """The simulation truth [rad] from ``truth.yaml`` beside a simulated dataset, if present."""
    from robot_description.offsets import read_offsets

    if dataset.root is None or not (Path(dataset.root) / TRUTH_FILE).is_file():
        return None
    try:
        return read_offsets(Path(dataset.root) / TRUTH_FILE)
    except IpmcalError as error:  # optional and not part of the dataset contract
        log.warning("ignoring %s: %s", TRUTH_FILE, error)
    return None


def load_calibration(calibration_dir: str | Path) -> tuple[CalibrationRun, Path]:
    """Rebuild the :class:`CalibrationRun` saved in ``calibration_dir``; also the dataset path."""
    import numpy as np

    from calibrate.assess.uncertainty import untrimmed
    from calibrate.pipeline import DEFAULT_PLAUSIBILITY_DEG, CalibrationRun
    from calibrate.session.binding import bind
    from calibrate.session.reader import load_dataset
    from calibrate.solve.outliers import OutlierRule
    from calibrate.solve.points import CalibrationProblem
    from calibrate.solve.solvers import LOSSES, SolverResult, robust_sum
    from robot_description.config import config_from_mapping
    from robot_description.model import RobotModel
    from robot_description.offsets import offsets_from_mapping
    from robot_description.plumbing.safe_yaml import read_yaml

    path = Path(calibration_dir) / CALIBRATION_FILE
    if not path.is_file():
        raise CalibrationError(f"{path}: not found; pass the --out directory of ipmcal calibrate")
    mapping = read_yaml(path, CalibrationError)
    if isinstance(mapping, dict) and mapping.get("target") == "field":
        raise CalibrationError(
            f"{path}: a field calibration (target: field): its report.md and figures/ are "
            "written by ipmcal calibrate; ipmcal report rebuilds carpet calibrations only"
        )
    offsets = offsets_from_mapping(mapping, path)  # validates format, version, offsets_deg
    names = tuple(offsets)
    dataset_path = Path(_key(mapping, "dataset", path, str))
    dataset = load_dataset(dataset_path)
    log.info(
        "dataset %s: %d frames, %d detections",
        dataset_path, len(dataset.frames), len(dataset.detections),
    )  # fmt: skip
    config = config_from_mapping(
        _key(mapping, "robot_config", path, dict), f"{path}: key 'robot_config'", path.parent
    )
    robot = RobotModel(config, offsets=names)
    # camera-only mode: the held offsets (in offsets_deg too) were not estimated
    held_deg = mapping.get("fixed_offsets_deg") or {}
    if not isinstance(held_deg, dict) or not set(held_deg) <= set(names):
        raise CalibrationError(
            f"{path}: key 'fixed_offsets_deg' must map offsets of 'offsets_deg' to degrees"
        )
    held = {k: offsets[k] for k in held_deg}
    names = tuple(n for n in names if n not in held)
    rule_map = _key(mapping, "outlier_rule", path, dict)
    passes = rule_map.get("passes")
    if passes == "until stable":
        passes = None
    elif isinstance(passes, bool) or not isinstance(passes, int):
        raise CalibrationError(
            f"{path}: key 'outlier_rule.passes' must be an integer or 'until stable', got {passes!r}"
        )
    sigmas = rule_map.get("sigmas")
    if isinstance(sigmas, bool) or not isinstance(sigmas, int | float):
        raise CalibrationError(
            f"{path}: key 'outlier_rule.sigmas' must be a number, got {sigmas!r}"
        )
    rule = OutlierRule(sigmas=float(sigmas), passes=passes)
    residual = _key(mapping, "residual", path, str)
    loss = mapping.get("loss", "linear")
    if loss not in LOSSES:
        raise CalibrationError(f"{path}: key 'loss' must be one of {LOSSES}, got {loss!r}")
    outlier_x = _angles(mapping, "outlier_x_deg", path, names)
    x = np.array([offsets[n] for n in names])
    total = _key(mapping, "detections_total", path, int)
    if total != len(dataset.detections):
        raise CalibrationError(
            f"{path}: the calibration used {total} detections but {dataset_path} has "
            f"{len(dataset.detections)}: the dataset changed since; rerun ipmcal calibrate"
        )
    time_offset = mapping.get("time_offset_s", 0.0)  # older files: no time offset
    if isinstance(time_offset, bool) or not isinstance(time_offset, int | float):
        raise CalibrationError(f"{path}: key 'time_offset_s' must be a number [s]")
    if time_offset and dataset.joint_stream is None:
        raise CalibrationError(
            f"{path}: time_offset_s {time_offset} needs the dataset's joints.csv, which "
            f"{dataset_path} does not have: the dataset changed since; rerun ipmcal calibrate"
        )
    bound = bind(dataset, robot, float(time_offset), held=held)
    problem = CalibrationProblem.build(bound, rule=rule, residual=residual, outlier_x=outlier_x)
    used = mapping.get("detections_used")
    if used != problem.n_detections:
        log.warning(
            "%s: %s detections used in the calibration, %d in the rebuilt problem",
            path, used, problem.n_detections,
        )  # fmt: skip
    zero = np.zeros(len(names))
    f_scale = 0.05 if residual == "ground" else 2.0
    result = SolverResult(
        method=str(mapping.get("method", "?")),
        x=x,
        offsets={n: offsets[n] for n in names},
        J_before=problem.cost(zero),
        J_after=problem.cost(x),
        objective_before=robust_sum(problem.residuals(zero), loss, f_scale),
        objective_after=robust_sum(problem.residuals(x), loss, f_scale),
        iterations=int(mapping.get("iterations", 0)),
        evaluations=int(mapping.get("evaluations", 0)),
        seconds=float(mapping.get("seconds", 0.0)),
        success=bool(mapping.get("converged", True)),
        message=f"loaded from {path}",
        # the fit's robust scale as it ended (the uncertainty's weights use it)
        f_scale=_scale(mapping.get("loss_scale")) if loss != "linear" else None,
    )
    run = CalibrationRun(
        bound=bound,
        problem=problem,
        result=result,
        before=problem.statistics(zero),
        after=problem.statistics(x),
        plausibility_limit_deg=float(
            mapping.get("plausibility_limit_deg", DEFAULT_PLAUSIBILITY_DEG)
        ),
        loss=loss,
        time_offset=_time_offset(mapping, path, problem, x),
        # a robust fit over every detection (older files: on the rule's inliers)
        fit_problem=None if rule_map.get("in_fit", True) else untrimmed(problem, x),
    )
    return run, dataset_path


def _scale(value: Any) -> float | None:
    """calibration.yaml's ``loss_scale``: a positive number, else None (from the residuals)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) and value > 0 else None


def _time_offset(mapping, path, problem, x):  # noqa: ANN001, ANN202
    """The run's :class:`~calibrate.solve.latency.TimeOffset` from calibration.yaml's ``latency``,
    with the residuals against the sweep velocity before and after rebuilt."""
    from calibrate.pipeline import shown_sweeps
    from calibrate.solve.latency import TimeOffset

    block = mapping.get("latency")
    if block is None:
        return None
    if not isinstance(block, dict):
        raise CalibrationError(f"{path}: key 'latency' must be a mapping")
    start = block.get("start_s", 0.0)
    at_start = block.get("offsets_at_start_deg")
    estimated = bool(block.get("estimated", False))
    offsets_at_start = None
    if estimated and isinstance(at_start, dict) and list(at_start) == list(problem.offsets):
        offsets_at_start = {k: math.radians(float(v)) for k, v in at_start.items()}
    se = mapping.get("time_offset_se_s")
    latency = TimeOffset(
        problem.bound.time_offset,
        estimated,
        str(block.get("message", "")),
        standard_error=None if se is None else float(se),
        start=float(start),
        offsets_at_start=offsets_at_start,
        iterations=int(block.get("iterations", 0)),
    )
    before, after = shown_sweeps(problem, x, latency)
    return dataclasses.replace(latency, before=before, after=after)


def report_for(run: CalibrationRun, out: str | Path, args: argparse.Namespace, source: str) -> Path:
    """Write the report of ``run`` into ``out`` with the command-line report options."""
    from calibrate.output.report import write_report

    holdout = None if args.holdout == "none" else args.holdout
    report = write_report(
        run,
        out,
        holdout=holdout,
        fraction=args.holdout_fraction,
        truth=simulation_truth(run.bound.dataset),
        source=source,
    )
    return report.markdown


#: What ``ipmcal report`` writes into its folder: replaced together on a rerun.
REPORT_OUTPUTS = ("report.md", "figures")


def run(args: argparse.Namespace) -> int:
    from robot_description.plumbing.files import output_folder

    start = time.perf_counter()
    calibration_run, dataset_path = load_calibration(args.calibration_dir)
    log.info(
        "rebuilt the calibration of %s: %d detections used (%.1f s)",
        args.calibration_dir, calibration_run.problem.n_detections, time.perf_counter() - start,
    )  # fmt: skip
    out = Path(args.out) if args.out else Path(args.calibration_dir)
    # the report and its figures go to a fresh folder that replaces them at the end: an
    # interrupted or failed rerun leaves the previous report whole (calibration.yaml and
    # the other files in the folder are kept)
    with output_folder(out, REPORT_OUTPUTS) as folder:
        written = report_for(
            calibration_run,
            folder,
            args,
            f"dataset {dataset_path}, calibration {args.calibration_dir}",
        )
    markdown = out / written.relative_to(folder)
    log.info("wrote %s (%.1f s in all)", markdown, time.perf_counter() - start)
    if args.json:
        print_json(
            {
                "report": str(markdown),
                "figures": str(out / "figures"),
                "calibration": str(Path(args.calibration_dir) / CALIBRATION_FILE),
                "dataset": str(dataset_path),
                "detections_used": calibration_run.problem.n_detections,
                "offsets_deg": degrees(calibration_run.result.offsets),
            }
        )
        return 0
    print(f"wrote {markdown} and {out / 'figures'}/")
    return 0
