"""A calibration run: dataset -> problem -> solver -> results on disk.

Used by ``ipmcal calibrate`` and ``ipmcal demo``. Results go into one output
directory: ``calibration.yaml`` (the offsets file format plus the paper's
numbers; ``ipmcal apply`` reads it) and ``calibrated.urdf``.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from calibrate.exceptions import CalibrationError, ImplausibleResultError, ObservabilityError
from calibrate.session.binding import BoundDataset, bind
from calibrate.session.dataset import Dataset
from calibrate.solve.latency import (
    MAX_TIME_OFFSET_SE,
    MIN_PROFILE_RISE,
    SweepResiduals,
    TimeOffset,
    profile_rise,
    sweep_residuals,
    time_offset_problem,
)
from calibrate.solve.offset_selection import model_for_dataset, with_held, without_absent_cameras
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import SolverResult, global_start, resolve_loss, solve
from robot_description.export import export_calibrated_urdf
from robot_description.offsets import offsets_mapping
from robot_description.plumbing.files import atomic_write_text, output_error
from robot_description.plumbing.values import yaml_number

if TYPE_CHECKING:
    from calibrate.assess.cameras import CameraResult
    from calibrate.assess.selfcheck import SelfCheck

DEFAULT_PLAUSIBILITY_DEG = 15.0
#: Least share of a dataset's detections that a calibration must use (hit the ground
#: and pass the outlier rule at the solution); fewer: refused (docs/reliability.md).
MIN_USABLE_SHARE = 0.25
#: ``paper=True``: the paper's procedure (section 3.2): one 2-sigma pass of the
#: outlier rule at x = 0, least squares (J itself), Nelder-Mead from x = 0.
PAPER_METHOD, PAPER_RULE, PAPER_LOSS = "nelder-mead", OutlierRule(passes=1), "linear"
#: The local solver stops on a step below this [rad] (1.7e-4 deg, a fiftieth of
#: the statistical error at 60k detections; LM converges quadratically there,
#: so what is left is far smaller).
STEP_TOLERANCE = 1e-5
#: What ``estimator`` in calibration.yaml says.
ESTIMATORS = ("robust", "paper", "least-squares", "fixed-scale")
#: An image-residual fit and the ground-residual fit of the same inliers disagree
#: when an offset differs by more than this many standard errors (of the ground fit).
RESIDUAL_CHECK_SE = 3.0

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ResidualCheck:
    """An image-residual fit against the ground-residual fit of the same inliers.

    ``ground``: the ground-residual fit (same loss, scale from its own
    residuals), started from the image fit; ``z`` (K,): image minus ground
    offsets in standard errors of the ground fit (frame-clustered).
    """

    offsets: tuple[str, ...]
    ground: SolverResult
    difference: np.ndarray  # (K,) image - ground [rad]
    z: np.ndarray
    limit: float = RESIDUAL_CHECK_SE

    @property
    def agree(self) -> bool:
        return bool(np.all(np.abs(self.z) <= self.limit))

    @property
    def message(self) -> str:
        worst = int(np.argmax(np.abs(self.z)))
        if self.agree:
            return (
                f"image and ground residual fits agree (largest difference "
                f"{math.degrees(self.difference[worst]):+.4f} deg, {abs(self.z[worst]):.1f} s.e.)"
            )
        bad = [
            f"{name} {math.degrees(d):+.3f} deg ({abs(z):.0f} s.e.)"
            for name, d, z in zip(self.offsets, self.difference, self.z, strict=True)
            if abs(z) > self.limit
        ]
        return (
            f"WARNING: the image residual fit disagrees with the ground residual fit of the same "
            f"detections: {', '.join(bad)}; check the data or calibrate with --residual ground"
        )

    def to_mapping(self) -> dict[str, Any]:
        return {
            "agree": self.agree,
            "ground_offsets_deg": {
                k: float(math.degrees(v)) for k, v in self.ground.offsets.items()
            },
            "difference_se": {n: float(z) for n, z in zip(self.offsets, self.z, strict=True)},
            "limit_se": self.limit,
        }


def utc_now() -> str:
    """The current time, UTC, ISO 8601 with microseconds (``2026-12-15T12:00:00.123456Z``)."""
    now = datetime.datetime.now(datetime.UTC)
    return now.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def residual_check(
    problem: CalibrationProblem, result: SolverResult, limit: float = RESIDUAL_CHECK_SE
) -> ResidualCheck:
    """Fit ``problem``'s inliers with ground residuals from ``result`` (an image fit) and
    compare: an image fit is never silently worse than the ground one."""
    from calibrate.assess.uncertainty import offset_uncertainty

    ground_problem = problem.with_residual("ground")
    ground = solve(
        ground_problem,
        "lm",
        x0=result.x,
        loss=result.loss,
        xtol=STEP_TOLERANCE,
        warm_start=True,
    )
    se = offset_uncertainty(
        ground_problem, ground.x, loss=ground.loss, scale=ground.f_scale
    ).standard_errors
    difference = result.x - ground.x
    z = difference / np.where(se > 0, se, np.inf)
    return ResidualCheck(problem.offsets, ground, difference, z, limit)


@dataclass(frozen=True)
class CalibrationRun:
    """A solved calibration with its statistics before and after."""

    bound: BoundDataset
    problem: CalibrationProblem
    result: SolverResult
    before: dict[str, float]
    after: dict[str, float]
    plausibility_limit_deg: float
    loss: str = "linear"
    #: the least-squares LM fit on the same final inliers, started from ``result.x``
    #: (None when ``result`` is already least squares)
    linear_result: SolverResult | None = None
    estimator: str = "least-squares"
    #: image-residual runs: the check against the ground-residual fit (else None)
    residual_check: ResidualCheck | None = None
    #: when the calibration ran: UTC, ISO 8601 (``ipmcal compare`` orders a robot's history by it)
    calibrated_at: str = field(default_factory=lambda: utc_now())
    #: the camera's time offset (estimated with a joint stream; :mod:`calibrate.solve.latency`)
    time_offset: TimeOffset | None = None
    #: the detections the fit used when they are not ``problem``'s (the outlier rule's
    #: inliers): a robust fit over every detection with a ground point (the default)
    fit_problem: CalibrationProblem | None = None

    @property
    def fitted(self) -> CalibrationProblem:
        """The problem the offsets were fitted on: ``fit_problem``, else ``problem``."""
        return self.problem if self.fit_problem is None else self.fit_problem

    @property
    def detections_text(self) -> str:
        """Which detections the fit and the statistics used, in words (summary and report)."""
        p, fitted = self.problem, self.fitted
        removed = int((p.outliers.removed_in_pass > 0).sum())
        rule = f"{removed} outliers removed by the {p.rule.sigmas:g}-sigma rule"
        if fitted is p:
            return (
                f"{p.n_detections} used of {len(p.inlier)} ({int(p.no_ground.sum())} miss the "
                f"ground, {rule})"
            )
        return (
            f"{fitted.n_detections} fitted of {len(p.inlier)} (every one with a ground point, "
            f"{int(fitted.no_ground.sum())} miss it; the robust loss weighs the far ones "
            f"down); statistics over the rule's {p.n_detections} inliers ({rule})"
        )

    @property
    def rule_in_fit(self) -> bool:
        """Whether the fit used only the outlier rule's inliers."""
        return self.fit_problem is None and self.problem.rule.passes != 0

    @property
    def implausible(self) -> dict[str, float]:
        """Offsets beyond the plausibility limit [deg]."""
        return implausible_offsets(self.result.offsets, self.plausibility_limit_deg)

    @property
    def reduction_percent(self) -> float:
        return 100.0 * (1.0 - self.after["J"] / self.before["J"]) if self.before["J"] > 0 else 0.0

    @property
    def offsets(self) -> dict[str, float]:
        """Every offset of the model [rad]: the ones found and the held ones (``fixed``)."""
        return self.bound.full_offsets(self.result.offsets)

    @property
    def fixed(self) -> dict[str, float]:
        """The offsets held at given values, not estimated (camera-only mode) [rad]."""
        return dict(self.bound.held or {})

    @functools.cached_property
    def cameras(self) -> list[CameraResult]:
        """Per camera: its numbers at the joint solution and its fit alone
        (:mod:`calibrate.assess.cameras`); empty for one camera. Computed once."""
        from calibrate.assess.cameras import camera_results

        return camera_results(self)

    @functools.cached_property
    def selfcheck(self) -> SelfCheck:
        """Robust vs linear vs held-out fit (:mod:`calibrate.assess.selfcheck`), computed once."""
        from calibrate.assess.selfcheck import self_check

        return self_check(self)

    def to_mapping(self, dataset_path: str | None = None) -> dict[str, Any]:
        """calibration.yaml: the offsets file keys, then the results."""
        from calibrate.assess.uncertainty import covariance_deg2

        problem, result = self.problem, self.result
        removed = problem.outliers.removed_in_pass > 0
        se = dict(zip(problem.offsets, np.degrees(self.selfcheck.uncertainty.standard_errors), strict=False))
        extra: dict[str, Any] = {
            # what `ipmcal compare` needs: the s.e. of each offset, the robot, the time
            # (a held offset was not estimated: no uncertainty from this data)
            "standard_errors_deg": {
                name: yaml_number(se.get(name, 0.0))
                for name in self.offsets
            },
            # with their correlations, for compare's joint test (held offsets: not here)
            "covariance_deg2": covariance_deg2(
                problem.offsets, self.selfcheck.uncertainty.covariance
            ),
            # their sandwich's clusters: time blocks [s] (orientation: imu), 0: robot states
            "standard_errors_cluster_block_s": self.selfcheck.uncertainty.block_seconds,
            "robot": self.bound.robot.tree.name,
            "calibrated_at": self.calibrated_at,
            "J_before": self.before["J"],
            "J_after": self.after["J"],
            "reduction_percent": self.reduction_percent,
            "J_per_detection": self.after["J_per_detection"],
            "rms_m": self.after["rms_m"],
            "rms_before_m": self.before["rms_m"],
            "mean_error_m": self.after["mean_error_m"],
            "mean_error_before_m": self.before["mean_error_m"],
            "detections_total": len(problem.inlier),
            "detections_used": problem.n_detections,
            "detections_removed": problem.n_removed,
            "removed_no_ground": int(problem.no_ground.sum()),
            "removed_outliers": int(removed.sum()),
            "outlier_rule": {
                "sigmas": problem.rule.sigmas,
                "passes": problem.rule.passes
                if problem.rule.passes is not None
                else "until stable",
                "passes_run": problem.outliers.passes,
                # False: the fit used every detection with a ground point (robust default)
                "in_fit": self.rule_in_fit,
            },
            "detections_fitted": self.fitted.n_detections,
            "outliers_at_solution": bool(np.any(problem.outlier_x != 0)),
            "residual": problem.residual_kind,
            "estimator": self.estimator,
            "loss": self.loss,
            "loss_scale": result.f_scale,
            "loss_scale_unit": "m" if problem.residual_kind == "ground" else "px",
            "loss_scale_from_data": result.scale_from_data,
            "global_stage": None
            if result.global_stage is None
            else {
                "frames": result.global_stage.frames,
                "detections": result.global_stage.detections,
                "starts_deg": np.degrees(result.global_stage.starts).round(6).tolist(),
                "median_residuals": [float(v) for v in result.global_stage.scores],
                "chosen": result.global_stage.best,
            },
            "linear_offsets_deg": None
            if self.linear_result is None
            else {k: float(math.degrees(v)) for k, v in self.linear_result.offsets.items()},
            "residual_check": None
            if self.residual_check is None
            else self.residual_check.to_mapping(),
            # what `ipmcal report` needs to rebuild the same problem
            "outlier_x_deg": {
                name: float(math.degrees(v))
                for name, v in zip(problem.offsets, problem.outlier_x, strict=True)
            },
            "robot_config": self.bound.robot.config.to_mapping(),
            "method": result.method,
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "seconds": result.seconds,
            "converged": result.success,
            "plausible": not self.implausible,
            "plausibility_limit_deg": self.plausibility_limit_deg,
            "self_check": self.selfcheck.to_mapping(),
        }
        latency = self.time_offset
        extra["time_offset_s"] = self.bound.time_offset
        extra["time_offset_se_s"] = None if latency is None else latency.standard_error
        extra["latency"] = None if latency is None else latency.to_mapping()
        if self.fixed:  # camera-only mode: these were held, the rest estimated
            extra["fixed_offsets_deg"] = {k: float(math.degrees(v)) for k, v in self.fixed.items()}
        if self.cameras:  # several cameras: each camera's numbers and its fit alone
            extra["cameras"] = {r.name: r.to_mapping() for r in self.cameras}
        if dataset_path is not None:
            extra["dataset"] = dataset_path
        return offsets_mapping(self.offsets, **extra)


def calibrate_dataset(
    dataset: Dataset,
    *,
    method: str | None = None,
    offsets: tuple[str, ...] | None = None,
    rule: OutlierRule | None = None,
    residual: str = "ground",
    loss: str | None = None,
    robot: str | Path | None = None,
    config: str | Path | None = None,
    plausibility_limit_deg: float = DEFAULT_PLAUSIBILITY_DEG,
    x0: np.ndarray | None = None,
    refine: bool | None = None,
    f_scale: float | None = None,
    global_stage: bool | None = None,
    paper: bool = False,
    time_offset: float | None = None,
    fixed: Mapping[str, float] | None = None,
    rule_in_fit: bool | None = None,
) -> CalibrationRun:
    """Build the problem for ``dataset`` and solve it.

    The default (docs/calibration.md) is a robust estimator whose scale comes
    from the data: the coarse global stage (:func:`calibrate.solve.solvers.global_start`,
    from ``x0`` and zero on a subsample of the frames, without the outlier
    rule); with ``refine`` (default) the rule at its solution, where every
    marker's cluster is tight (at x = 0 it is smeared by the very offsets
    being calibrated), else at x = 0; then ``method`` (default ``lm``)
    with ``loss`` (default ``'auto'``: :data:`calibrate.solve.solvers.ROBUST_LOSS`)
    at the scale ``f_scale`` (default: from the residuals, re-estimated until
    stable). Without the global stage, ``refine`` applies the rule at the
    first solution and solves again from there. ``linear_result`` is the
    least-squares fit on the final inliers, from the robust solution.

    ``fixed``: offsets held at these values [rad], not estimated (camera-only
    mode: a new camera against torso offsets known from an earlier
    calibration); offsets not in the model's set are added to it. They enter
    the camera poses, calibration.yaml and the calibrated URDF.

    Which detections (docs/calibration.md, "Which detections"): a robust fit
    (the default) uses every detection with a ground point; the robust loss
    keeps false detections from mattering, and its standard errors
    (:func:`calibrate.assess.uncertainty.reported_uncertainty`) belong to exactly that
    estimator. ``rule`` (default :class:`OutlierRule`, the paper's 2-sigma
    rule until stable) is applied at the solution for what the paper reports
    (``problem``: its inliers; the statistics, Figs. 6-8) and for the
    least-squares cross-check ``linear_result``. A least-squares fit (``loss
    linear``, ``paper``) is fitted on the rule's inliers. ``rule_in_fit``:
    True fits a robust loss on the rule's inliers too (before 2026-12 the
    default; its fit scatters 5-10 % more and its reported standard errors
    are those of the fit over every detection); None: False for a robust
    loss, True for least squares.

    ``paper``: exactly the paper's procedure instead (:data:`PAPER_METHOD`,
    :data:`PAPER_RULE`, :data:`PAPER_LOSS`, no refinement, no global stage,
    from x = 0); conflicting arguments raise :class:`CalibrationError`.
    ``refine=False`` without the global stage is the paper's single solve.

    ``time_offset`` [s]: None (default) estimates the camera's time offset
    with the offsets when the dataset has a joint stream (joints.csv; not with
    ``paper``), else 0 (:func:`estimate_time_offset`); a number fixes it
    (joints and EKF orientation at ``stamp + time_offset``; needs a stream).
    """
    if time_offset is not None:
        if not math.isfinite(time_offset) or abs(time_offset) >= 1.0:
            raise CalibrationError(f"--time-offset: expected seconds within +-1, got {time_offset}")
        if dataset.joint_stream is None:
            raise CalibrationError(
                "--time-offset: this dataset has no joint stream (dataset v2 joints.csv); "
                "without one the frames' joints are those of frames.csv and cannot be shifted"
            )
    if paper:
        conflicts = [
            text
            for text, bad in (
                (f"method {method}", method not in (None, PAPER_METHOD)),
                (f"loss {loss}", loss not in (None, PAPER_LOSS)),
                ("refine", bool(refine)),
                ("the global stage", bool(global_stage)),
                (f"f_scale {f_scale}", f_scale is not None),
                (
                    "an outlier rule other than one 2-sigma pass",
                    rule is not None and (rule.passes, rule.sigmas) != (1, 2.0),
                ),
                (f"residual {residual}", residual != "ground"),
                ("a start other than x = 0", x0 is not None and bool(np.any(np.asarray(x0)))),
                ("a fit over every detection (rule_in_fit False)", rule_in_fit is False),
            )
            if bad
        ]
        if conflicts:
            raise CalibrationError(
                "--paper runs the paper's procedure (nelder-mead, one 2-sigma pass at x = 0, "
                f"linear loss, no refinement, from x = 0); it cannot be combined with "
                f"{', '.join(conflicts)}"
            )
        method, rule, loss = PAPER_METHOD, PAPER_RULE, PAPER_LOSS
        refine = global_stage = False
    method = "lm" if method is None else method
    loss = resolve_loss("auto" if loss is None else loss)
    refine = True if refine is None else refine
    global_stage = True if global_stage is None else global_stage
    if paper:
        estimator = "paper"
    elif loss == "linear":
        estimator = "least-squares"
    else:
        estimator = "robust" if f_scale is None else "fixed-scale"
    model, _ = model_for_dataset(dataset, offsets, robot, config, build=CalibrationProblem.build)
    if offsets is None:  # the default set: no mount offsets of a camera without frames
        model = without_absent_cameras(model, dataset)
    if fixed:
        model = with_held(model, fixed)
    start_offset = 0.0 if time_offset is None else float(time_offset)
    bound = bind(dataset, model, start_offset, held=fixed)
    rule = OutlierRule() if rule is None else rule
    if rule_in_fit is None:
        rule_in_fit = loss == "linear"
    # the fit's own rule: the outlier rule, or none (every detection with a ground point)
    fit_rule = rule if rule_in_fit else OutlierRule(passes=0)
    # with the global stage and the refinement the rule runs at the stage's solution
    # only (at x = 0 it would be undone there): build without it
    late_rule = global_stage and refine
    problem = CalibrationProblem.build(
        bound, rule=OutlierRule(passes=0) if late_rule else fit_rule, residual=residual
    )
    if not late_rule:
        problem.check_observable()
    start = np.zeros(len(problem.offsets)) if x0 is None else np.asarray(x0, dtype=float)
    options: dict[str, Any] = {"loss": loss, "f_scale": f_scale, "xtol": STEP_TOLERANCE}
    stage = None
    local_start = start
    if global_stage:
        stage = global_start(problem, start, loss=loss)
        local_start = stage.x
        if refine:  # the rule where the clusters are tight, not smeared by the offsets
            problem = problem.with_outliers_at(stage.x, fit_rule)
            problem.check_observable()
    results = [solve(problem, method, x0=local_start, warm_start=stage is not None, **options)]
    if refine and stage is None:
        problem = problem.with_outliers_at(results[-1].x)
        results.append(solve(problem, method, x0=results[-1].x, warm_start=True, **options))
    result = dataclasses.replace(
        results[-1],
        iterations=sum(r.iterations for r in results),
        evaluations=sum(r.evaluations for r in results) + (stage.evaluations if stage else 0),
        seconds=sum(r.seconds for r in results) + (stage.seconds if stage else 0.0),
        x0=start,
        global_stage=stage,
    )
    latency = None
    if time_offset is None and dataset.joint_stream is not None and not paper:
        problem, result, latency = estimate_time_offset(
            problem, result, rule=fit_rule, refine=refine, method=method, options=options
        )
        bound = problem.bound
    else:
        latency = _fixed_time_offset(problem, result, start_offset, paper)
    fit_problem = problem
    if not rule_in_fit:
        # what the paper reports: the rule's inliers, at the solution (refine) or where it was
        problem = fit_problem.with_outliers_at(
            result.x if refine else fit_problem.outlier_x, rule
        )
        if latency is not None:  # a least-squares projection: on the rule's inliers
            before, after = shown_sweeps(problem, result.x, latency)
            latency = dataclasses.replace(latency, before=before, after=after)
    linear = None
    if result.loss != "linear":
        linear = solve(problem, "lm", x0=result.x, loss="linear", xtol=STEP_TOLERANCE)
    check = None
    if problem.residual_kind == "image":
        check = residual_check(fit_problem, result)
        if not check.agree:
            log.warning("%s", check.message)
    check_usable(problem, len(dataset.detections))  # before anything is written
    zero = np.zeros(len(problem.offsets))
    return CalibrationRun(
        bound=bound,
        problem=problem,
        result=result,
        before=problem.statistics(zero),
        after=problem.statistics(result.x),
        plausibility_limit_deg=plausibility_limit_deg,
        loss=result.loss,
        linear_result=linear,
        estimator=estimator,
        residual_check=check,
        time_offset=latency,
        fit_problem=None if fit_problem is problem else fit_problem,
    )


def shown_sweeps(
    problem: CalibrationProblem, x: np.ndarray, latency: TimeOffset
) -> tuple[SweepResiduals | None, SweepResiduals | None]:
    """The residuals against the sweep velocity (before, after) on ``problem``'s
    inliers: at ``x``, and for an estimated time offset at its start with the
    offsets fitted there (``ipmcal report`` rebuilds the same)."""
    after = sweep_residuals(problem, x)
    at_start = latency.offsets_at_start
    if not latency.estimated or not at_start or list(at_start) != list(problem.offsets):
        return after, after
    bound = problem.bound
    first = CalibrationProblem.build(
        bind(bound.dataset, bound.robot, float(latency.start), track=bound.track, held=bound.held),
        rule=problem.rule,
        residual=problem.residual_kind,
        outlier_x=problem.outlier_x,
    )
    return sweep_residuals(first, np.array(list(at_start.values()))), after


def _fixed_time_offset(
    problem: CalibrationProblem, result: SolverResult, value: float, paper: bool
) -> TimeOffset:
    """The time offset of a run that does not estimate it, and why not."""
    stream = problem.bound.dataset.joint_stream is not None
    if not stream:
        message = (
            "latency could not be estimated: the dataset has no joint stream (dataset v2 "
            "joints.csv); the frames' joints are used as recorded with each image"
        )
    elif paper:
        message = f"time offset fixed at {1000 * value:+.1f} ms (--paper does not estimate it)"
    else:
        message = f"time offset fixed at {1000 * value:+.1f} ms (--time-offset)"
    sweep = sweep_residuals(problem, result.x)
    return TimeOffset(value, False, message, start=value, before=sweep, after=sweep)


def estimate_time_offset(
    problem: CalibrationProblem,
    result: SolverResult,
    *,
    rule: OutlierRule,
    refine: bool,
    method: str,
    options: dict[str, Any],
) -> tuple[CalibrationProblem, SolverResult, TimeOffset]:
    """The time offset estimated together with the offsets, from ``result`` (the fit
    at the problem's time offset).

    LM on ``(x, time_offset)`` (:func:`calibrate.solve.latency.time_offset_problem`,
    exact derivatives) with the run's loss; then the problem is rebound at the
    estimate, the outlier rule applied again (at the joint solution with
    ``refine``, else where it was), and solved again when the inliers changed.
    Returns the problem bound at the estimate, the offsets' result on it, and
    the :class:`TimeOffset`. When the data does not determine the time offset
    (standard error above MAX_TIME_OFFSET_SE, or the fit changes by less than
    MIN_PROFILE_RISE noise variances when it moves that much either way) the
    problem and result are returned unchanged and the message says so.
    """
    from calibrate.assess.uncertainty import reported_uncertainty

    bound = problem.bound
    start = bound.time_offset
    before = sweep_residuals(problem, result.x)
    fixed = dict(result.offsets)
    x = np.r_[result.x, start]
    iterations = 0
    current = problem
    joint = None
    for _ in range(2):  # joint solve; rebind at the estimate, the rule again; once more if moved
        try:
            joint = solve(time_offset_problem(current), "lm", x0=x, warm_start=True, **options)
        except (CalibrationError, np.linalg.LinAlgError) as error:
            joint = None
            log.info("time offset: the joint solve failed: %s", error)
            break
        iterations += joint.iterations
        x = joint.x
        rebound = bind(
            bound.dataset, bound.robot, float(x[-1]), track=bound.track, held=bound.held
        )
        outlier_x = x[:-1] if refine else current.outlier_x
        try:
            rebuilt = CalibrationProblem.build(
                rebound, rule=rule, residual=current.residual_kind, outlier_x=outlier_x
            )
            rebuilt.check_observable()
        except (CalibrationError, ObservabilityError):
            break
        same = np.array_equal(rebuilt.inlier, current.inlier)
        current = rebuilt
        if same:
            break
    se, rise, final, joint_uncertainty = math.inf, (0.0, 0.0), None, None
    if joint is not None and current is not problem:
        # the offsets at the estimate (the inliers may have changed), then: is it determined?
        final = solve(current, method, x0=x[:-1], warm_start=True, **options)
        extended = time_offset_problem(current)
        x = np.r_[final.x, current.bound.time_offset]
        try:
            joint_uncertainty = reported_uncertainty(
                extended, x, loss=final.loss, scale=final.f_scale
            )
            se = joint_uncertainty.standard_errors[-1]
        except (CalibrationError, np.linalg.LinAlgError) as error:
            log.info("time offset: no standard error: %s", error)
        if math.isfinite(se) and se <= MAX_TIME_OFFSET_SE:
            rise = profile_rise(
                extended, x, MAX_TIME_OFFSET_SE, loss=final.loss, f_scale=final.f_scale
            )
    if final is None or min(rise) < MIN_PROFILE_RISE:
        why = (
            f"standard error {'inf' if not math.isfinite(se) else f'{1000 * se:.1f} ms'}"
            if not se <= MAX_TIME_OFFSET_SE
            else f"moving it {1000 * MAX_TIME_OFFSET_SE:g} ms from {1000 * x[-1]:+.1f} ms "
            f"changes the fit by {min(rise):.1f} noise variances only"
        )
        message = (
            f"latency could not be estimated: this session does not determine the time "
            f"offset ({why}); the joints hardly move while images are taken (a "
            f"stop-and-go recording?); record a continuous sweep. The time offset is "
            f"fixed at {1000 * start:+.1f} ms"
        )
        return problem, result, TimeOffset(
            start, False, message, start=start, offsets_at_start=fixed,
            iterations=iterations, before=before, after=before,
        )  # fmt: skip
    value = current.bound.time_offset
    message = (
        f"time offset {1000 * value:+.2f} +- {1000 * se:.2f} ms estimated with the offsets "
        f"(image stamps {'late' if value < 0 else 'early'} by {1000 * abs(value):.1f} ms)"
    )
    log.info("%s", message)
    latency = TimeOffset(
        value, True, message, standard_error=float(se), start=start, offsets_at_start=fixed,
        iterations=iterations, before=before, after=sweep_residuals(current, final.x),
        joint=joint_uncertainty,
    )  # fmt: skip
    total = dataclasses.replace(
        final,
        iterations=result.iterations + iterations + final.iterations,
        evaluations=result.evaluations + final.evaluations,
        seconds=result.seconds + final.seconds,
        x0=result.x0,
        global_stage=result.global_stage,
    )
    return current, total, latency


def implausible_offsets(offsets_rad: dict[str, float], limit_deg: float) -> dict[str, float]:
    """The offsets [rad] beyond ``limit_deg``, as {name: degrees} (calibrate and apply)."""
    return {
        name: math.degrees(v) for name, v in offsets_rad.items() if abs(math.degrees(v)) > limit_deg
    }


def check_usable(problem: CalibrationProblem, total: int) -> None:
    """Refuse a fit on fewer than MIN_USABLE_SHARE of the ``total`` detections.

    A wrong camera model (k1 = -1000) or robot config sends most rays off the
    ground; a fit on the few that are left looks excellent and is wrong.
    """
    used = problem.n_detections
    if total and used < MIN_USABLE_SHARE * total:
        missed = int(problem.no_ground.sum())
        removed = int((problem.outliers.removed_in_pass > 0).sum())
        raise CalibrationError(
            f"only {used} of {total} detections usable ({100 * used / total:.1f} %; {missed} "
            f"miss the ground, {removed} outliers): a calibration needs at least "
            f"{100 * MIN_USABLE_SHARE:g} %; check the camera intrinsics (distortion) and the "
            "robot config"
        )


def write_results(
    run: CalibrationRun,
    out_dir: str | Path,
    *,
    accept_implausible: bool = False,
    dataset_path: str | None = None,
    shown_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Write calibration.yaml and (if plausible or accepted) calibrated.urdf.

    Raises :class:`ImplausibleResultError` after writing calibration.yaml when
    an offset is beyond the limit and ``accept_implausible`` is False; an
    earlier calibrated.urdf in ``out_dir`` is removed first (never left beside
    a newer calibration.yaml). ``shown_dir``: the directory named in that
    message (when ``out_dir`` is a temporary folder that becomes ``shown_dir``).
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(out, exc) from None
    paths = {"calibration": out / "calibration.yaml"}
    implausible = bool(run.implausible) and not accept_implausible
    if implausible:
        (out / "calibrated.urdf").unlink(missing_ok=True)
    atomic_write_text(
        paths["calibration"], yaml.safe_dump(run.to_mapping(dataset_path), sort_keys=False)
    )
    if implausible:
        bad = ", ".join(f"{k} {v:+.2f} deg" for k, v in run.implausible.items())
        shown = Path(shown_dir) / "calibration.yaml" if shown_dir else paths["calibration"]
        raise ImplausibleResultError(
            f"implausible offsets ({bad}; limit {run.plausibility_limit_deg:g} deg): no calibrated "
            f"URDF written (see {shown}); check the data or pass --accept-implausible"
        )
    paths["urdf"] = out / "calibrated.urdf"
    export_calibrated_urdf(run.bound.robot, run.offsets, paths["urdf"])
    return paths


def _loss_text(result: SolverResult, residual_kind: str) -> str:
    if result.loss == "linear" or result.f_scale is None:
        text = "least squares"
    else:
        scale = f"{result.f_scale:.3g} px"
        if residual_kind == "ground":
            scale = f"{100 * result.f_scale:.3g} cm"
        origin = "from the residuals" if result.scale_from_data else "given"
        text = f"{result.loss} loss, scale {scale} ({origin})"
    text += f", {residual_kind} residuals"
    if result.global_stage is not None:
        stage = result.global_stage
        text += f"; global stage: {len(stage.starts)} start(s) on {stage.frames} frames"
    return text


def summary_table(run: CalibrationRun, truth: dict[str, float] | None = None) -> str:
    """The paper's numbers and the offsets, as a plain-text table."""
    b, a, r = run.before, run.after, run.result
    p = run.problem
    lines = [
        f"method {r.method}: {r.iterations} iterations, {r.evaluations} evaluations, {r.seconds:.2f} s",
        f"estimator {run.estimator}: {_loss_text(r, p.residual_kind)}",
        *([run.residual_check.message] if run.residual_check is not None else []),
        f"detections: {run.detections_text}",
        *run.bound.notes,  # counted skips of the input (imu.csv samples, joint readings)
        "",
        f"{'':<22}{'before':>12}{'after':>12}",
        f"{'J [m^2]':<22}{b['J']:>12.3f}{a['J']:>12.3f}   ({run.reduction_percent:.2f} % reduction)",
        f"{'J / detection [m^2]':<22}{b['J_per_detection']:>12.6f}{a['J_per_detection']:>12.6f}",
        f"{'RMS error [cm]':<22}{100 * b['rms_m']:>12.2f}{100 * a['rms_m']:>12.2f}",
        f"{'mean error [cm]':<22}{100 * b['mean_error_m']:>12.2f}{100 * a['mean_error_m']:>12.2f}",
        "",
        f"{'offset':<22}{'found [deg]':>12}"
        + (f"{'true [deg]':>12}{'error':>10}" if truth else ""),
    ]
    for name, value in run.offsets.items():
        row = f"{name:<22}{math.degrees(value):>12.4f}"
        if truth and name in truth:
            row += f"{math.degrees(truth[name]):>12.4f}{math.degrees(value - truth[name]):>+10.4f}"
        if name in run.fixed:
            row += "   (fixed)"
        lines.append(row)
    if run.implausible:
        lines.append(
            f"IMPLAUSIBLE: {', '.join(run.implausible)} beyond {run.plausibility_limit_deg:g} deg"
        )
    if run.time_offset is not None:  # the camera's latency (calibrate/solve/latency.py)
        lines.append(run.time_offset.message)
        warning = run.time_offset.direction_message()
        if warning:
            lines.append(warning)
    # the offset set chosen on this data (a robot without a neck): what was left out, and why
    lines += [note for note in run.bound.robot.config.notes if note.startswith("offsets: ")]
    # how sure, and does the fit agree with itself (calibrate/assess/selfcheck.py)
    lines += ["", run.selfcheck.uncertainty.frames_needed().message, run.selfcheck.message]
    from calibrate.assess.cameras import camera_table

    lines += camera_table(run.cameras, run)
    return "\n".join(lines)
