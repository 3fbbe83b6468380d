"""The calibration pipeline: a dataset in, a result record out, every stage run eagerly.

Stages (:func:`calibrate_dataset`):

1. **fit** (:func:`fit_dataset`): the robot model and its offset set, the dataset
   bound to it, the point problem, the coarse global stage, the outlier rule at its
   solution, the local solve, the camera's time offset (with a joint stream), the
   paper's statistics problem and the least-squares cross-check -> a
   :class:`~calibrate.solve.fit.PointFit`;
2. **assess** (:func:`assess_fit`): the image-residual check, the usable-share
   check (before anything is written), the statistics before and after, the
   self-check and the per-camera results -> a
   :class:`~calibrate.results.CalibrationRun`.

Writing (:func:`calibrate.results.write_results`) starts no solve: the record holds
everything. :func:`rebuild_run` assesses a saved calibration again (``ipmcal report``).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibrate.assess.cameras import camera_results
from calibrate.assess.model_choice import choose_model
from calibrate.assess.readout_choice import estimate_readout
from calibrate.assess.residual_agreement import ResidualCheck, residual_check
from calibrate.assess.selfcheck import self_check
from calibrate.assess.uncertainty import reported_uncertainty
from calibrate.exceptions import CalibrationError, ObservabilityError
from calibrate.results import (
    DEFAULT_PLAUSIBILITY_DEG,
    CalibrationRun,
    RefinedCamera,
    SavedRun,
    dataset_with_intrinsics,
    read_mapping,
    read_run,
)
from calibrate.session.binding import bind
from calibrate.session.dataset import Dataset
from calibrate.solve.candidates import (
    MODELS,
    Candidate,
    ModelChoice,
    intrinsic_candidate,
    model_candidates,
)
from calibrate.solve.fit import PointFit
from calibrate.solve.latency import (
    MAX_TIME_OFFSET_SE,
    MIN_PROFILE_RISE,
    TimeOffset,
    profile_rise,
    shown_sweeps,
    sweep_residuals,
    time_offset_problem,
)
from calibrate.solve.offset_selection import model_for_dataset, with_held, without_absent_cameras
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.rolling_shutter import held_readout_problem
from calibrate.solve.solvers import (
    STEP_TOLERANCE,
    GlobalStart,
    SolverResult,
    global_start,
    resolve_loss,
    solve,
)
from robot_description.model import RobotModel
from robot_description.plumbing.errors import IpmcalError

log = logging.getLogger(__name__)

#: Least share of a dataset's detections that a calibration must use (hit the ground
#: and pass the outlier rule at the solution); fewer: refused (docs/reliability.md).
MIN_USABLE_SHARE = 0.25
#: Whether the model choice offers the camera position (camera_x, y, z): off, as on a
#: 60,000-detection session without a position error it joins at 4.6 s.e. (camera_z
#: +0.4 mm; tests/calibrate/solve/test_solvers.py); the carpet determines it (a 10 mm
#: error is found within its s.e.: tests/calibrate/assess/test_model_candidates.py).
OFFER_POSITION = False
#: ``paper=True``: the paper's procedure (section 3.2): one 2-sigma pass of the
#: outlier rule at x = 0, least squares (J itself), Nelder-Mead from x = 0.
PAPER_METHOD, PAPER_RULE, PAPER_LOSS = "nelder-mead", OutlierRule(passes=1), "linear"


@dataclass(frozen=True, eq=False)
class CalibrationSettings:
    """How :func:`calibrate_dataset` calibrates (every field optional; None: the default).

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

    ``offsets``: the offset set (default: the robot config's); ``robot`` /
    ``config``: the robot (default: the dataset's); ``residual``: ``ground``
    [m] or ``image`` [px].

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
    (the run's ``problem``: its inliers; the statistics, Figs. 6-8) and for the
    least-squares cross-check ``linear_result``. A least-squares fit (``loss
    linear``, ``paper``) is fitted on the rule's inliers. ``rule_in_fit``:
    True fits a robust loss on the rule's inliers too (its fit scatters 5-10 %
    more and its reported standard errors are those of the fit over every
    detection); None: False for a robust loss, True for least squares.

    ``paper``: exactly the paper's procedure instead (:data:`PAPER_METHOD`,
    :data:`PAPER_RULE`, :data:`PAPER_LOSS`, no refinement, no global stage,
    from x = 0); conflicting settings raise :class:`CalibrationError`.
    ``refine=False`` without the global stage is the paper's single solve.

    ``time_offset`` [s]: None (default) estimates the camera's time offset
    with the offsets when the dataset has a joint stream (joints.csv; not with
    ``paper``), else 0 (:func:`estimate_time_offset`); a number fixes it
    (joints and EKF orientation at ``stamp + time_offset``; needs a stream).

    ``plausibility_limit_deg``: offsets beyond it are implausible (no calibrated
    URDF unless accepted).

    ``model``: ``auto`` (default; ``paper`` with ``paper``) tries the candidates
    beyond the offset set (the camera's mount yaw and pitch, ...) and adds those the
    data both determines and needs (:mod:`calibrate.assess.model_choice`); ``paper``
    keeps the set. An explicit ``offsets``, a robot config that lists its offsets, and
    held offsets (``fixed``) keep the set too.
    """

    method: str | None = None
    offsets: tuple[str, ...] | None = None
    rule: OutlierRule | None = None
    residual: str = "ground"
    loss: str | None = None
    robot: str | Path | None = None
    config: str | Path | None = None
    plausibility_limit_deg: float = DEFAULT_PLAUSIBILITY_DEG
    x0: np.ndarray | None = None
    refine: bool | None = None
    f_scale: float | None = None
    global_stage: bool | None = None
    paper: bool = False
    time_offset: float | None = None
    fixed: Mapping[str, float] | None = None
    rule_in_fit: bool | None = None
    model: str | None = None


@dataclass(frozen=True)
class _Plan:
    """The settings resolved: every choice made (the paper's, or the defaults)."""

    method: str
    loss: str
    rule: OutlierRule
    #: the fit's own rule: the outlier rule, or none (every detection with a ground point)
    fit_rule: OutlierRule
    rule_in_fit: bool
    refine: bool
    global_stage: bool
    estimator: str
    #: try the model's candidates (``model`` auto)
    choose_model: bool

    @property
    def late_rule(self) -> bool:
        """With the global stage and the refinement the rule runs at the stage's solution
        only (at x = 0 it would be undone there): the problem is built without it."""
        return self.global_stage and self.refine

    @property
    def options(self) -> dict[str, Any]:
        return {"loss": self.loss, "xtol": STEP_TOLERANCE}


def calibrate_dataset(
    dataset: Dataset, settings: CalibrationSettings | None = None
) -> CalibrationRun:
    """Calibrate ``dataset``: fit (:func:`fit_dataset`) and assess (:func:`assess_fit`).

    ``settings`` (default :class:`CalibrationSettings`): how; see there.
    """
    settings = CalibrationSettings() if settings is None else settings
    fit = fit_dataset(dataset, settings)
    return assess_fit(fit, settings.plausibility_limit_deg)


def fit_dataset(dataset: Dataset, settings: CalibrationSettings | None = None) -> PointFit:
    """The fit stages of :func:`calibrate_dataset`: the offsets, without the assessments."""
    settings = CalibrationSettings() if settings is None else settings
    _check_time_offset(dataset, settings.time_offset)
    plan = _plan(settings)
    start_offset = 0.0 if settings.time_offset is None else float(settings.time_offset)
    bound = bind(dataset, _model(dataset, settings), start_offset, held=settings.fixed)
    problem = CalibrationProblem.build(
        bound,
        rule=OutlierRule(passes=0) if plan.late_rule else plan.fit_rule,
        residual=settings.residual,
    )
    if not plan.late_rule:
        problem.check_observable()
    start = (
        np.zeros(len(problem.offsets)) if settings.x0 is None else np.asarray(settings.x0, float)
    )
    problem, result = _solve(problem, start, plan, settings.f_scale)
    options = {**plan.options, "f_scale": settings.f_scale}
    estimates_latency = (
        settings.time_offset is None and dataset.joint_stream is not None and not settings.paper
    )

    def with_time_offset(
        problem: CalibrationProblem, result: SolverResult
    ) -> tuple[CalibrationProblem, SolverResult, TimeOffset]:
        if not estimates_latency:
            return (
                problem,
                result,
                _fixed_time_offset(problem, result, start_offset, settings.paper),
            )
        return estimate_time_offset(
            problem, result, rule=plan.fit_rule, refine=plan.refine, method=plan.method,
            options=options,
        )  # fmt: skip

    # The time offset first: a late stamp on a sweep looks like a mount yaw.
    problem, result, latency = with_time_offset(problem, result)
    readout = None
    if plan.choose_model and dataset.joint_stream is not None:  # the rows' exposure times
        # before the model choice too: the skew of a rolling shutter looks like a mount yaw
        problem, result, latency, readout = estimate_readout(
            problem, result, latency, rule=plan.fit_rule, refine=plan.refine,
            method=plan.method, options=options,
        )  # fmt: skip
    held_readout = readout.value if readout is not None and readout.added else None
    choice = None
    refined: tuple[RefinedCamera, ...] = ()
    if plan.choose_model and settings.offsets is None and not settings.fixed:
        chosen, result, choice = _choose_model(problem, result, plan, held_readout)
        if chosen.intrinsics is not None:  # the refined cameras become the dataset's
            chosen, result, refined = with_refined_cameras(chosen, result)
        if chosen is not problem and estimates_latency and held_readout is None:
            chosen, result, latency = with_time_offset(chosen, result)  # the chosen model's
        problem = chosen
    bound = problem.bound
    fit_problem = problem
    if not plan.rule_in_fit:
        problem, latency = _statistics_problem(fit_problem, result, plan, latency)
    linear = None
    if result.loss != "linear":
        linear = solve(problem, "lm", x0=result.x, loss="linear", xtol=STEP_TOLERANCE)
    return PointFit(
        bound=bound,
        problem=problem,
        result=result,
        loss=result.loss,
        linear_result=linear,
        estimator=plan.estimator,
        time_offset=latency,
        fit_problem=None if fit_problem is problem else fit_problem,
        model_choice=choice,
        readout=readout,
        intrinsics=refined,
    )


def assess_fit(
    fit: PointFit, plausibility_limit_deg: float = DEFAULT_PLAUSIBILITY_DEG
) -> CalibrationRun:
    """The assessment stages of :func:`calibrate_dataset`: the image-residual check, the
    usable-share check (raises before anything is written), the statistics, the
    self-check and the per-camera results -> the record."""
    check = _residual_check(fit)
    check_usable(fit.problem, len(fit.bound.dataset.detections))
    return _record(fit, plausibility_limit_deg, residual_check=check)


def rebuild_run(calibration_dir: str | Path) -> tuple[CalibrationRun, Path]:
    """The point-target calibration saved in ``calibration_dir`` rebuilt on its dataset
    (nothing re-solved; its cameras with the refined intrinsics the calibration wrote) and
    assessed again (``ipmcal report``); also the dataset's path."""
    saved: SavedRun = read_run(*read_mapping(calibration_dir))
    fit = dataclasses.replace(saved.fit, intrinsics=saved.intrinsics)
    run = _record(fit, saved.plausibility_limit_deg)
    return dataclasses.replace(run, intrinsics=saved.intrinsics), saved.dataset_path


# ----------------------------------------------------------------------------- fit stages


def _check_time_offset(dataset: Dataset, time_offset: float | None) -> None:
    if time_offset is None:
        return
    if not math.isfinite(time_offset) or abs(time_offset) >= 1.0:
        raise CalibrationError(f"--time-offset: expected seconds within +-1, got {time_offset}")
    if dataset.joint_stream is None:
        raise CalibrationError(
            "--time-offset: this dataset has no joint stream (dataset v2 joints.csv); "
            "without one the frames' joints are those of frames.csv and cannot be shifted"
        )


def _plan(settings: CalibrationSettings) -> _Plan:
    """The settings resolved: the paper's procedure (conflicts refused) or the defaults."""
    method, rule, loss = settings.method, settings.rule, settings.loss
    refine, global_stage = settings.refine, settings.global_stage
    if settings.paper:
        _check_paper(settings)
        method, rule, loss = PAPER_METHOD, PAPER_RULE, PAPER_LOSS
        refine = global_stage = False
    method = "lm" if method is None else method
    loss = resolve_loss("auto" if loss is None else loss)
    if settings.paper:
        estimator = "paper"
    elif loss == "linear":
        estimator = "least-squares"
    else:
        estimator = "robust" if settings.f_scale is None else "fixed-scale"
    rule = OutlierRule() if rule is None else rule
    rule_in_fit = loss == "linear" if settings.rule_in_fit is None else settings.rule_in_fit
    return _Plan(
        method=method,
        loss=loss,
        rule=rule,
        fit_rule=rule if rule_in_fit else OutlierRule(passes=0),
        rule_in_fit=rule_in_fit,
        refine=True if refine is None else refine,
        global_stage=True if global_stage is None else global_stage,
        estimator=estimator,
        choose_model=_model_kind(settings) == "auto",
    )


def _model_kind(settings: CalibrationSettings) -> str:
    """``auto`` or ``paper``: the setting, or its default (``paper`` with ``paper``)."""
    model = settings.model
    if model is None:
        return "paper" if settings.paper else "auto"
    if model not in MODELS:
        raise CalibrationError(f"--model: expected one of {', '.join(MODELS)}, got {model!r}")
    return model


def _check_paper(settings: CalibrationSettings) -> None:
    """Refuse settings that contradict the paper's procedure."""
    s = settings
    conflicts = [
        text
        for text, bad in (
            (f"method {s.method}", s.method not in (None, PAPER_METHOD)),
            (f"loss {s.loss}", s.loss not in (None, PAPER_LOSS)),
            ("refine", bool(s.refine)),
            ("the global stage", bool(s.global_stage)),
            (f"f_scale {s.f_scale}", s.f_scale is not None),
            (
                "an outlier rule other than one 2-sigma pass",
                s.rule is not None and (s.rule.passes, s.rule.sigmas) != (1, 2.0),
            ),
            (f"residual {s.residual}", s.residual != "ground"),
            ("a start other than x = 0", s.x0 is not None and bool(np.any(np.asarray(s.x0)))),
            ("a fit over every detection (rule_in_fit False)", s.rule_in_fit is False),
            ("--model auto", s.model == "auto"),
        )
        if bad
    ]
    if conflicts:
        raise CalibrationError(
            "--paper runs the paper's procedure (nelder-mead, one 2-sigma pass at x = 0, "
            f"linear loss, no refinement, from x = 0); it cannot be combined with "
            f"{', '.join(conflicts)}"
        )


def _model(dataset: Dataset, settings: CalibrationSettings):  # noqa: ANN202
    """The robot model with its offset set: the default set loses the mount offsets of
    cameras without frames; held offsets join it."""
    model, _ = model_for_dataset(
        dataset, settings.offsets, settings.robot, settings.config, build=CalibrationProblem.build
    )
    if settings.offsets is None:
        model = without_absent_cameras(model, dataset)
    if settings.fixed:
        model = with_held(model, settings.fixed)
    return model


def _solve(
    problem: CalibrationProblem, start: np.ndarray, plan: _Plan, f_scale: float | None
) -> tuple[CalibrationProblem, SolverResult]:
    """The global stage, the rule where the clusters are tight, the local solve(s); the
    result carries the stages' iterations, evaluations and seconds together."""
    options = {**plan.options, "f_scale": f_scale}
    stage: GlobalStart | None = None
    local_start = start
    if plan.global_stage:
        stage = global_start(problem, start, loss=plan.loss)
        local_start = stage.x
        if plan.refine:  # the rule where the clusters are tight, not smeared by the offsets
            problem = problem.with_outliers_at(stage.x, plan.fit_rule)
            problem.check_observable()
    results = [solve(problem, plan.method, x0=local_start, warm_start=stage is not None, **options)]
    if plan.refine and stage is None:
        problem = problem.with_outliers_at(results[-1].x)
        results.append(solve(problem, plan.method, x0=results[-1].x, warm_start=True, **options))
    result = dataclasses.replace(
        results[-1],
        iterations=sum(r.iterations for r in results),
        evaluations=sum(r.evaluations for r in results) + (stage.evaluations if stage else 0),
        seconds=sum(r.seconds for r in results) + (stage.seconds if stage else 0.0),
        x0=start,
        global_stage=stage,
    )
    return problem, result


def _choose_model(
    problem: CalibrationProblem, result: SolverResult, plan: _Plan, readout: float | None = None
) -> tuple[CalibrationProblem, SolverResult, ModelChoice | None]:
    """The candidates the data shows, added to the model (:mod:`calibrate.assess.model_choice`)
    when the robot's offset set is not the user's; the fit of the chosen model. A robot
    whose offset set was chosen on the data (``offsets: auto``) has its mount offsets:
    it is offered the intrinsics and the camera position only. ``readout`` [s]: the
    rolling shutter's readout the problem holds (None: a global shutter)."""
    robot = problem.bound.robot
    if robot.config.offsets_listed:
        return problem, result, None  # the user's set
    has_neck = robot.config.neck_yaw_joint is not None and robot.config.neck_pitch_joint is not None
    candidates = model_candidates(
        robot.offsets, robot.camera_names, problem.camera_models,
        mounts=not robot.config.offsets_auto, has_neck=has_neck, position=OFFER_POSITION,
    )  # fmt: skip
    if not candidates:
        return problem, result, None
    extend = functools.partial(_extended, readout=readout)
    chosen, fit, choice = choose_model(problem, result, candidates, extend, method=plan.method)
    if chosen is problem:
        return problem, result, choice
    fit = dataclasses.replace(
        fit,
        iterations=result.iterations + fit.iterations,
        evaluations=result.evaluations + fit.evaluations,
        seconds=result.seconds + fit.seconds,
        x0=_start_on(result, chosen.offsets, problem.offsets),
        global_stage=result.global_stage,
    )
    return chosen, fit, choice  # type: ignore[return-value]


def _start_on(result: SolverResult, names: tuple[str, ...], before: tuple[str, ...]) -> np.ndarray:
    """The fit's start ``result.x0`` (over ``before``) on the parameters ``names``: zero
    for the added ones (appended, or, with intrinsic parameters, before them)."""
    x0 = np.asarray(result.x0, dtype=float)
    if tuple(names[: len(before)]) == tuple(before):
        return np.r_[x0, np.zeros(len(names) - len(x0))]
    start = np.zeros(len(names))
    for i, name in enumerate(before):
        start[names.index(name)] = x0[i]
    return start


def _extended(
    problem: CalibrationProblem, candidate: Candidate, readout: float | None = None
) -> CalibrationProblem:
    """``problem`` with the candidate's parameters (zero at the current fit): intrinsic
    parameters after the others, or offsets added to the robot's model; through the
    rolling shutter with its ``readout`` [s] held (None: a global shutter)."""
    if intrinsic_candidate(candidate):
        if readout is not None:
            raise CalibrationError("the intrinsics are not refined through a rolling shutter")
        return problem.with_intrinsics(candidate.parameters)
    return _extended_by_offsets(problem, candidate, readout)


def _extended_by_offsets(
    problem: CalibrationProblem, candidate: Candidate, readout: float | None = None
) -> CalibrationProblem:
    """``problem`` with the candidate's offsets added to the robot's model (zero at the
    current fit): the same detections, the same rule at the same point. Intrinsic
    parameters stay (last), the new offsets come before them; with ``readout`` [s]
    through the rolling shutter, the readout held."""
    bound = problem.bound
    robot = bound.robot
    try:
        model = RobotModel(robot.config, offsets=(*robot.offsets, *candidate.parameters))
    except IpmcalError as error:
        raise CalibrationError(str(error)) from None
    rebound = bind(
        bound.dataset, model, bound.time_offset, track=bound.track, held=bound.held, rebinding=True
    )
    if problem.intrinsics is None:
        outlier_x = np.r_[problem.outlier_x, np.zeros(len(candidate.parameters))]
        if readout is not None:  # the rule again on the rolling-shutter problem's residuals
            return held_readout_problem(
                rebound, readout, residual=problem.residual_kind, outlier_x=outlier_x,
                rule=problem.rule,
            )  # fmt: skip
        return CalibrationProblem.build(
            rebound, rule=problem.rule, residual=problem.residual_kind, outlier_x=outlier_x
        )
    k = len(problem.offsets) - len(problem.intrinsics.names)
    outlier_x = np.r_[
        problem.outlier_x[:k], np.zeros(len(candidate.parameters)), problem.outlier_x[k:]
    ]
    rebuilt = problem.rebuilt(rebound, rule=OutlierRule(passes=0))
    return rebuilt.with_outliers_at(outlier_x, problem.rule)


def with_refined_cameras(
    problem: CalibrationProblem, result: SolverResult
) -> tuple[CalibrationProblem, SolverResult, tuple[RefinedCamera, ...]]:
    """A fit with intrinsic parameters as a fit of the offsets alone on the dataset with
    the refined cameras (the cameras at ``result.x``, as calibration.yaml's ``intrinsics``
    give them to ``ipmcal report``): the problem bound again, the same rule at the same
    offsets, the result's offsets; and the refined cameras with their standard errors
    (pixels; the distortion coefficients' own unit) from the reported covariance of the
    fit with the intrinsics. Its offsets' standard errors (the self-check's) are then
    those at the refined intrinsics."""
    intrinsics = problem.intrinsics
    names = intrinsics.names
    k = len(problem.offsets) - len(names)
    uncertainty = reported_uncertainty(
        problem, result.x, loss=result.loss,
        scale=result.f_scale if result.loss != "linear" else None,
    )  # fmt: skip
    se = dict(zip(names, uncertainty.standard_errors[k:] * intrinsics.scales, strict=True))
    models = problem.refined_cameras(result.x)
    refined = tuple(
        RefinedCamera(
            label,
            model,
            {n.rpartition("/")[2]: float(v) for n, v in se.items() if n.rpartition("/")[0] == label},
        )
        for label, model in models.items()
    )
    bound = problem.bound
    dataset, _ = dataset_with_intrinsics(bound.dataset, models, "the refined intrinsics")
    rebound = bind(
        dataset, bound.robot, bound.time_offset, track=bound.track, held=bound.held,
        rebinding=True,
    )  # fmt: skip
    converted = CalibrationProblem.build(
        rebound, rule=problem.rule, residual=problem.residual_kind,
        outlier_x=problem.outlier_x[:k],
    )  # fmt: skip
    x = result.x[:k]
    offsets = {n: float(v) for n, v in zip(converted.offsets, x, strict=True)}
    fitted = dataclasses.replace(
        result,
        x=x,
        offsets=offsets,
        J_before=converted.cost(np.zeros(k)),
        J_after=converted.cost(x),
        x0=None if result.x0 is None else np.asarray(result.x0)[:k],
    )
    return converted, fitted, refined


def _statistics_problem(
    fit_problem: CalibrationProblem, result: SolverResult, plan: _Plan, latency: TimeOffset
) -> tuple[CalibrationProblem, TimeOffset]:
    """What the paper reports: the rule's inliers, at the solution (refine) or where it
    was; the sweep residuals of the time offset shown on them."""
    problem = fit_problem.with_outliers_at(
        result.x if plan.refine else fit_problem.outlier_x, plan.rule
    )
    if latency is not None:  # a least-squares projection: on the rule's inliers
        before, after = shown_sweeps(problem, result.x, latency)
        latency = dataclasses.replace(latency, before=before, after=after)
    return problem, latency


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
    start = problem.bound.time_offset
    before = sweep_residuals(problem, result.x)
    joint = _joint_time_offset_solve(problem, result, rule, refine, options)
    determined = None
    if joint.result is not None and joint.problem is not problem:
        determined = _determined(joint, method, options)
    if determined is None or min(determined.rise) < MIN_PROFILE_RISE:
        latency = _undetermined_time_offset(start, result, joint, determined, before)
        return problem, result, latency
    current, final, se = joint.problem, determined.final, determined.se
    value = current.bound.time_offset
    message = (
        f"time offset {1000 * value:+.2f} +- {1000 * se:.2f} ms estimated with the offsets "
        f"(image stamps {'late' if value < 0 else 'early'} by {1000 * abs(value):.1f} ms)"
    )
    log.info("%s", message)
    latency = TimeOffset(
        value, True, message, standard_error=float(se), start=start,
        offsets_at_start=dict(result.offsets), iterations=joint.iterations, before=before,
        after=sweep_residuals(current, final.x), joint=determined.uncertainty,
    )  # fmt: skip
    total = dataclasses.replace(
        final,
        iterations=result.iterations + joint.iterations + final.iterations,
        evaluations=result.evaluations + final.evaluations,
        seconds=result.seconds + final.seconds,
        x0=result.x0,
        global_stage=result.global_stage,
    )
    return current, total, latency


@dataclass(frozen=True)
class _JointSolve:
    """The joint (offsets, time offset) solve: its last result (None: it failed), the
    problem rebound at its estimate, its iterations and its solution (K + 1,)."""

    result: SolverResult | None
    problem: CalibrationProblem
    iterations: int
    x: np.ndarray


def _joint_time_offset_solve(
    problem: CalibrationProblem,
    result: SolverResult,
    rule: OutlierRule,
    refine: bool,
    options: dict[str, Any],
) -> _JointSolve:
    """LM on (x, time offset); the problem rebound at the estimate with the rule applied
    again; once more when the inliers moved."""
    bound = problem.bound
    x = np.r_[result.x, bound.time_offset]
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
            bound.dataset,
            bound.robot,
            float(x[-1]),
            track=bound.track,
            held=bound.held,
            rebinding=True,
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
    return _JointSolve(joint, current, iterations, x)


@dataclass(frozen=True)
class _Determined:
    """The offsets at the estimate and whether the data determines the time offset: its
    standard error [s], the fit's rise [noise variances] when it moves
    MAX_TIME_OFFSET_SE either way, the joint uncertainty, the solution (K + 1,)."""

    final: SolverResult
    se: float
    rise: tuple[float, float]
    uncertainty: Any
    x: np.ndarray


def _determined(joint: _JointSolve, method: str, options: dict[str, Any]) -> _Determined:
    """The offsets at the estimate (the inliers may have changed), then: is it determined?"""
    current = joint.problem
    final = solve(current, method, x0=joint.x[:-1], warm_start=True, **options)
    extended = time_offset_problem(current)
    x = np.r_[final.x, current.bound.time_offset]
    se, rise, uncertainty = math.inf, (0.0, 0.0), None
    try:
        uncertainty = reported_uncertainty(extended, x, loss=final.loss, scale=final.f_scale)
        se = uncertainty.standard_errors[-1]
    except (CalibrationError, np.linalg.LinAlgError) as error:
        log.info("time offset: no standard error: %s", error)
    if math.isfinite(se) and se <= MAX_TIME_OFFSET_SE:
        rise = profile_rise(extended, x, MAX_TIME_OFFSET_SE, loss=final.loss, f_scale=final.f_scale)
    return _Determined(final, se, rise, uncertainty, x)


def _undetermined_time_offset(
    start: float,
    result: SolverResult,
    joint: _JointSolve,
    determined: _Determined | None,
    before: Any,
) -> TimeOffset:
    """The time offset this session does not determine, held at its start, and why."""
    se = math.inf if determined is None else determined.se
    rise = (0.0, 0.0) if determined is None else determined.rise
    x = joint.x if determined is None else determined.x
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
    return TimeOffset(
        start, False, message, start=start, offsets_at_start=dict(result.offsets),
        iterations=joint.iterations, before=before, after=before,
    )  # fmt: skip


# ----------------------------------------------------------------------------- assess stages


def _residual_check(fit: PointFit) -> ResidualCheck | None:
    """An image-residual fit against the ground-residual fit of its detections (warned)."""
    if fit.problem.residual_kind != "image":
        return None
    check = residual_check(fit.fitted, fit.result)
    if not check.agree:
        log.warning("%s", check.message)
    return check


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


def _record(
    fit: PointFit, plausibility_limit_deg: float, residual_check: ResidualCheck | None = None
) -> CalibrationRun:
    """The statistics before and after, the self-check and the per-camera results."""
    zero = np.zeros(len(fit.problem.offsets))
    return CalibrationRun(
        **{f.name: getattr(fit, f.name) for f in dataclasses.fields(PointFit)},
        before=fit.problem.statistics(zero),
        after=fit.problem.statistics(fit.result.x),
        plausibility_limit_deg=plausibility_limit_deg,
        selfcheck=self_check(fit),
        cameras=camera_results(fit),
        residual_check=residual_check,
    )
