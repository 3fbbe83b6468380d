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
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from calibrate.exceptions import ImplausibleResultError
from calibrate.targets.base import Outcome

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


@dataclass(frozen=True)
class PointCalibration:
    """A point target's calibration (:class:`~calibrate.targets.base.Calibrated`)."""

    run: Any  # calibrate.results.CalibrationRun
    dataset_path: str
    started: float

    @property
    def mapping(self) -> dict[str, Any]:
        return self.run.to_mapping(self.dataset_path)

    @property
    def selfcheck_passed(self) -> bool:
        return self.run.selfcheck.passed

    @property
    def selfcheck_message(self) -> str:
        return self.run.selfcheck.message

    def write(
        self, folder: Path, *, accept_implausible: bool, shown_dir: Path, report: bool
    ) -> tuple[dict[str, Path], ImplausibleResultError | None]:
        from calibrate.output.report import write_report
        from calibrate.results import write_results
        from calibrate.simulation.truth import read_truth

        implausible: ImplausibleResultError | None = None
        try:
            written = write_results(
                self.run,
                folder,
                accept_implausible=accept_implausible,
                dataset_path=self.dataset_path,
                shown_dir=shown_dir,
            )
        except ImplausibleResultError as error:
            implausible, written = error, {}
        if report:  # an implausible result is when the report is most needed
            truth = read_truth(self.run.bound.dataset.root)
            written["report"] = write_report(
                self.run, folder, truth=truth, source=self.dataset_path
            ).markdown
        log.info(
            "wrote %s (%.1f s in all)",
            ", ".join(str(shown_dir / p.relative_to(folder)) for p in written.values()),
            time.perf_counter() - self.started,
        )  # fmt: skip
        return written, implausible

    def summary(self) -> str:
        from calibrate.output.summary import summary_table

        return summary_table(self.run)


class PointTarget:
    """The point pipeline's part of a :class:`~calibrate.targets.base.Target`; a point
    target adds its name, its layout's part of a dataset, detection, simulation, demo."""

    #: the ``ipmcal calibrate`` options every point target shares (one group of them)
    calibrate_options = "point targets"
    calibration_outputs = ("calibration.yaml", "calibrated.urdf", "report.md", "figures")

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

    def calibrate(self, session: Any, options: argparse.Namespace) -> PointCalibration:
        from calibrate.pipeline import CalibrationSettings, calibrate_dataset
        from calibrate.solve.outliers import OutlierRule

        start = time.perf_counter()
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
        )
        run = calibrate_dataset(dataset, settings)
        _log_run(run, len(dataset.detections))
        return PointCalibration(run, str(Path(options.dataset).resolve()), start)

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
