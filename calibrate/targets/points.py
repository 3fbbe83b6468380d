"""The base of every point target: points with ids at known ground positions (the
carpet's markers, or any layout of points), calibrated by the point pipeline.

:class:`PointTarget` gives a target of points everything but what makes it its
own (its name, its layout's file, its detector and its simulator): loading a
dataset, the point pipeline's ``ipmcal calibrate`` options (shared by every point
target), the calibration (:mod:`calibrate.pipeline`), writing calibration.yaml,
the calibrated URDF and the report, and rebuilding the report of a saved
calibration.
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from calibrate.solve.candidates import MODELS
from calibrate.targets.base import Calibrated, Outcome

log = logging.getLogger(__name__)

#: What ``ipmcal report`` writes into its folder: replaced together on a rerun.
REPORT_OUTPUTS = ("report.md", "figures")


def in_degrees(offsets: dict[str, float]) -> dict[str, float]:
    """Offsets [rad] -> {name: degrees} for JSON."""
    return {name: math.degrees(float(value)) for name, value in offsets.items()}


@dataclass(frozen=True)
class PointSession:
    """A point target's dataset (:class:`~calibrate.targets.base.Session`): its detections
    are part of the dataset."""

    dataset: Any  # calibrate.session.dataset.Dataset


class PointTarget:
    """The point pipeline's part of a :class:`~calibrate.targets.base.Target`; a point
    target adds its name, its layout's part of a dataset, detection, simulation, demo."""

    #: the ``ipmcal calibrate`` options every point target shares (one group of them)
    calibrate_options = "point targets"
    #: the camera_info files of refined cameras: camera.yaml, camera_<name>.yaml (a pattern)
    calibration_outputs = (
        "calibration.yaml", "calibrated.urdf", "camera.yaml", "camera_*.yaml", "report.md",
        "figures",
    )  # fmt: skip

    def add_calibrate_arguments(self, group: argparse._ArgumentGroup) -> None:
        """The point pipeline's options (:class:`calibrate.pipeline.CalibrationSettings`)."""
        group.add_argument(
            "--paper",
            action="store_true",
            help="exactly the paper's procedure: one 2-sigma outlier pass at x = 0, linear loss, "
            "Nelder-Mead from x = 0, no refinement (conflicting options are an error)",
        )
        group.add_argument(
            "--residual",
            choices=("ground", "image"),
            default="ground",
            help="fit ground errors [m] (the paper) or reprojection errors [px]",
        )
        group.add_argument(
            "--f-scale",
            type=float,
            default=None,
            help="the robust loss's scale, [m] (ground residuals) or [px] (image residuals) "
            "(default: from the residuals, re-estimated until stable)",
        )
        group.add_argument(
            "--outlier-passes",
            type=int,
            default=None,
            help="2-sigma passes (1 = the paper's single pass; default: until stable, 1 with "
            "--paper)",
        )
        group.add_argument(
            "--outlier-sigmas", type=float, default=None, help="k of the k-sigma rule (default 2)"
        )
        group.add_argument(
            "--global-start",
            action=argparse.BooleanOptionalAction,
            default=None,
            help="start the local solver from the best of a coarse global stage (robust LM from "
            "the start and from zero on a subsample of the frames; default on, off with --paper)",
        )
        group.add_argument(
            "--refine",
            action=argparse.BooleanOptionalAction,
            default=None,
            help="redo the outlier removal near the solution and solve again "
            "(default on; --no-refine: the paper's procedure)",
        )
        group.add_argument(
            "--model",
            choices=MODELS,
            default=None,
            help="auto (default): add the candidates beyond the offset set (the camera's mount "
            "yaw and pitch, ...) that the data determines and needs; paper: the offset set as "
            "it is (--paper implies it)",
        )
        group.add_argument(
            "--rule-in-fit",
            action="store_true",
            default=None,
            help="fit the robust loss on the outlier rule's inliers only (default: every "
            "detection with a ground point, the rule for the paper's numbers and figures; "
            "least squares and --paper always use the rule)",
        )

    def load(self, dataset_dir: Path) -> PointSession:
        from calibrate.session.reader import load_dataset

        start = time.perf_counter()
        dataset = load_dataset(dataset_dir)
        log.info(
            "dataset %s: %d frames, %d detections, orientation %s (%.1f s)",
            dataset_dir, len(dataset.frames), len(dataset.detections), dataset.orientation,
            time.perf_counter() - start,
        )  # fmt: skip
        return PointSession(dataset)

    def calibrate(self, session: Any, options: argparse.Namespace) -> Calibrated:
        from calibrate.pipeline import CalibrationSettings, calibrate_dataset
        from calibrate.solve.outliers import OutlierRule

        dataset = session.dataset
        passes = 1 if options.paper and options.outlier_passes is None else options.outlier_passes
        sigmas = 2.0 if options.outlier_sigmas is None else options.outlier_sigmas
        settings = CalibrationSettings(
            method=options.method,
            offsets=options.offsets,
            rule=OutlierRule(sigmas=sigmas, passes=passes),
            residual=options.residual,
            loss=options.loss,
            robot=options.robot,
            config=options.config,
            plausibility_limit_deg=options.plausibility_deg,
            refine=options.refine,
            f_scale=options.f_scale,
            global_stage=options.global_start,
            paper=options.paper,
            time_offset=options.time_offset,
            fixed=options.held,
            rule_in_fit=options.rule_in_fit,
            model=options.model,
        )
        run = calibrate_dataset(dataset, settings)
        _log_run(run, len(dataset.detections))
        dataset_path = str(Path(options.dataset).resolve())
        return Calibrated(
            run,
            dataset_path,
            report=functools.partial(_write_report, run, source=dataset_path),
            summary=functools.partial(summary_table, run),
        )

    def report(
        self, calibration_dir: Path, mapping: dict[str, Any], options: argparse.Namespace
    ) -> Outcome:
        from calibrate.output.report import write_report
        from calibrate.pipeline import rebuild_run
        from calibrate.results import CALIBRATION_FILE
        from calibrate.simulation.truth import read_truth
        from robot_description.plumbing.files import output_folder

        start = time.perf_counter()
        run, dataset_path = rebuild_run(calibration_dir)
        log.info(
            "rebuilt the calibration of %s: %d detections used (%.1f s)",
            calibration_dir, run.problem.n_detections, time.perf_counter() - start,
        )  # fmt: skip
        out = Path(options.out) if options.out else Path(calibration_dir)
        # the report and its figures go to a fresh folder that replaces them at the end: an
        # interrupted or failed rerun leaves the previous report whole (calibration.yaml and
        # the other files in the folder are kept)
        with output_folder(out, REPORT_OUTPUTS) as folder:
            written = write_report(
                run,
                folder,
                holdout=None if options.holdout == "none" else options.holdout,
                fraction=options.holdout_fraction,
                truth=read_truth(run.bound.dataset.root),
                source=f"dataset {dataset_path}, calibration {calibration_dir}",
            ).markdown
        markdown = out / written.relative_to(folder)
        log.info("wrote %s (%.1f s in all)", markdown, time.perf_counter() - start)
        return Outcome(
            (f"wrote {markdown} and {out / 'figures'}/",),
            {
                "report": str(markdown),
                "figures": str(out / "figures"),
                "calibration": str(Path(calibration_dir) / CALIBRATION_FILE),
                "dataset": str(dataset_path),
                "detections_used": run.problem.n_detections,
                "offsets_deg": in_degrees(run.result.offsets),
            },
        )


def _log_run(run: Any, total: int) -> None:
    result = run.result
    log.info(
        "outliers: %d of %d detections removed, %d used; %d fitted",
        run.problem.n_removed, total, run.problem.n_detections, run.fitted.n_detections,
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


def _write_report(run: Any, folder: Path, *, source: str) -> Path:
    """report.md and figures/ of a point target's run (with a simulation's truth beside)."""
    from calibrate.output.report import write_report
    from calibrate.simulation.truth import read_truth

    truth = read_truth(run.bound.dataset.root)
    return write_report(run, folder, truth=truth, source=source).markdown


def summary_table(run: Any) -> str:
    """The summary of a point target's run (:func:`calibrate.output.summary.summary_table`)."""
    from calibrate.output.summary import summary_table as table

    return table(run)
