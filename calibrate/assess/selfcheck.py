"""A self-check in every run: do the robust fit, the linear fit and the held-out fit agree?

After the solve, three estimates of the same offsets are compared, in
standard errors of the robust fit (:mod:`calibrate.assess.uncertainty`; of the run's
own fit for the held-out comparison):

- the run's fit x (robust by default);
- the other loss on the same inliers, started from x: for a robust run the
  linear fit without the detections the robust fit ignores (more than
  ``FAR_SIGMAS`` noise sigmas off: a wrong id, a ghost metres away; the fit is
  ``run.linear_result`` when there are none), for a linear one a robust refit.
  On clean data the two agree to a small fraction of a s.e. Gross false
  detections do not fail the check: the robust fit is right despite them, and
  the passing line counts them. What pulls the least-squares fit within
  ``FAR_SIGMAS`` -- a misplaced marker, near ghosts, a model that does not fit --
  fails it;
- the fit without the held-out markers (:func:`calibrate.assess.validation.held_out_validation`).
  Fitted on 80 % of the markers it differs from x by about 0.5 s.e. on
  clean data.

When any offset differs by more than ``LIMIT_SE`` (3) standard errors the
check fails, and one line names the offsets and the likely cause:

- **a misplaced marker**: the misplaced-marker test flags one (named);
- **false detections**: the robust fit and the linear one disagree and the
  robust fit ignores detections (more than ``FAR_SIGMAS`` noise sigmas off)
  that are not all on the misplaced markers (the linear fit then keeps them:
  more than ``MAX_IGNORED_SHARE`` of the detections, or a linear run), or
  markers hold other markers' detections under their id;
- **too little data**: only the held-out fit disagrees, or nothing above
  explains the disagreement (few frames: the fit hangs on single frames and
  the standard errors are themselves uncertain).

A failed check does not change the exit code of ``ipmcal calibrate`` unless
``--strict`` (exit 2). docs/report.md has the measurements.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.assess.adequacy import Adequacy, model_adequacy
from calibrate.assess.uncertainty import (
    Uncertainty,
    offset_uncertainty,
    reported_uncertainty,
)
from calibrate.assess.validation import (
    HeldOutValidation,
    MisplacedMarkers,
    held_out_validation,
    misplaced_markers,
)
from calibrate.exceptions import CalibrationError
from calibrate.solve import solvers
from calibrate.solve.fit import PointFit
from robot_description.plumbing.values import yaml_number

log = logging.getLogger(__name__)

#: Offsets differing by more than this many standard errors fail the check.
LIMIT_SE = 3.0
#: A detection this many noise sigmas off at the robust fit is ignored by it (Cauchy
#: weight < 0.03 at the solver's scale) and pulls least squares.
FAR_SIGMAS = 15.0
#: Above this share of the inliers ignored by the robust fit, the linear fit keeps
#: them: so many detections far off is no longer a few false ones (a wrong minimum
#: would otherwise check itself on the detections it happens to fit).
MAX_IGNORED_SHARE = 0.25
#: The held-out split of the check (``ipmcal calibrate``'s report uses the same).
HOLDOUT, HOLDOUT_FRACTION = "markers", 0.2
#: The robust loss used to cross-check a linear run.
CROSS_CHECK_LOSS = "cauchy"


def run_loss(run: PointFit) -> tuple[str, float | None]:
    """The loss the run's fit minimised (``'auto'`` resolved) and its scale (None: linear).

    From the solver result when it records them, else from ``run.loss`` with
    the scale estimated from the residuals at the solution as the solver does.
    """
    loss = run.result.loss or run.loss
    if loss == "linear" and run.loss != "linear":
        loss = run.loss  # a result rebuilt from calibration.yaml without the loss
    loss = solvers.resolve_loss(loss)
    if loss == "linear":
        return loss, None
    scale = run.result.f_scale
    if scale is None:
        fitted = run.fitted  # the detections the fit used
        scale = float(solvers.data_scale(fitted.residuals(run.result.x), loss))
    return loss, float(scale)


def run_uncertainty(run: PointFit) -> Uncertainty:
    """:func:`reported_uncertainty` of the run's fit with its loss and scale.

    When the run estimated the camera's time offset with the offsets, their
    covariance is the offsets' block of the joint fit's (the time offset is
    uncertain too, and correlates with the neck offsets on a one-way sweep); so
    when it refined intrinsics (the fit with them at the refined cameras).
    """
    loss, scale = run_loss(run)
    x = run.result.x
    fitted = run.fitted  # the detections the fit used
    base = reported_uncertainty(fitted, x, loss=loss, scale=scale)
    latency = run.time_offset
    estimated = latency is not None and latency.estimated
    refined = [
        f"{camera.name}/{kind}"
        for camera in getattr(run, "intrinsics", ())
        for kind in camera.standard_errors
    ]
    if refined and hasattr(fitted, "with_intrinsics"):
        # the refined intrinsics are uncertain too: the offsets' block of the joint fit's
        from calibrate.solve.latency import time_offset_problem

        joint_problem = time_offset_problem(fitted) if estimated else fitted
        start = np.r_[x, run.problem.bound.time_offset] if estimated else x
        joint = reported_uncertainty(
            joint_problem.with_intrinsics(refined),
            np.r_[start, np.zeros(len(refined))],
            loss=loss,
            scale=scale,
        )
        return _offsets_block(base, joint, len(x))
    if not estimated:
        return base
    joint = latency.joint  # computed by the estimate; not kept in calibration.yaml
    if joint is None:  # a run rebuilt by ipmcal report
        from calibrate.solve.latency import time_offset_problem
        from calibrate.solve.rolling_shutter import RollingShutterProblem

        joint = reported_uncertainty(
            fitted.with_time_offset()
            if isinstance(fitted, RollingShutterProblem)
            else time_offset_problem(fitted),
            np.r_[x, run.problem.bound.time_offset],
            loss=loss,
            scale=scale,
        )
    return _offsets_block(base, joint, len(x))


def _offsets_block(base: Uncertainty, joint: Uncertainty, k: int) -> Uncertainty:
    """``base`` with the covariances of the first ``k`` parameters of ``joint``."""
    block = np.s_[:k, :k]
    return dataclasses.replace(
        base,
        covariance=joint.covariance[block],
        naive_covariance=joint.naive_covariance[block],
        sandwich_covariance=None
        if joint.sandwich_covariance is None
        else joint.sandwich_covariance[block],
        degrees_of_freedom=None
        if joint.degrees_of_freedom is None
        else joint.degrees_of_freedom[:k],
    )


def other_fit(run: PointFit, leave_out: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """(x [rad], loss) of the other loss on the same inliers, started from the run's fit.

    For a robust run the linear fit without the inliers ``leave_out`` ((N,) bool in
    the problem's residual order: the detections the robust fit ignores); without
    any, its ``linear_result`` when it has one. Else LM with the run's step
    tolerance (so a run rebuilt from calibration.yaml gets the same fit).
    """
    options = {"xtol": solvers.STEP_TOLERANCE}
    loss, _ = run_loss(run)
    if loss != "linear":
        if leave_out is not None and leave_out.any():
            kept = run.problem.excluding(np.flatnonzero(leave_out))
            fit = solvers.solve(kept, "lm", x0=run.result.x, loss="linear", **options)
            return fit.x, "linear"
        linear = run.linear_result
        if linear is not None:
            return np.asarray(linear.x, float), "linear"
        fit = solvers.solve(run.problem, "lm", x0=run.result.x, loss="linear", **options)
        return fit.x, "linear"
    robust = solvers.solve(run.problem, "lm", x0=run.result.x, loss=CROSS_CHECK_LOSS, **options)
    return robust.x, CROSS_CHECK_LOSS


@dataclass(frozen=True)
class SelfCheck:
    """The comparison of the run's fit with the other loss's and the held-out fit.

    Attributes:
        offsets: (K,) names; x: (K,) the run's fit [rad] and ``loss`` its loss.
        x_other: (K,) the other loss's fit (``other_loss``) on the same inliers
            (but the ``left_out`` ones).
        x_held_out: (K,) the fit without the held-out share (None: no held-out fit).
        standard_errors: (K,) of the run's fit [rad].
        z_other / z_held_out: (K,) differences from x in standard errors.
        causes: the likely causes when the check fails (empty when it passes).
        misplaced_ids: flagged misplaced markers; ignored: detections the
            robust fit ignores (more than ``FAR_SIGMAS`` noise sigmas off); left_out: those
            of them the linear fit was made without (``left_out_misplaced`` of them on
            flagged misplaced markers); n_frames: frames with detections.
        uncertainty, validation, misplaced: what the check used (the report
            shows the same objects).
        adequacy: the structure left in the residuals (:mod:`calibrate.assess.adequacy`):
            a model that does not fit the data fails the check however well its fits agree.
    """

    offsets: tuple[str, ...]
    x: np.ndarray
    loss: str
    x_other: np.ndarray
    other_loss: str
    x_held_out: np.ndarray | None
    standard_errors: np.ndarray
    z_other: np.ndarray
    z_held_out: np.ndarray | None
    limit: float
    causes: tuple[str, ...]
    misplaced_ids: tuple[int, ...]
    ignored: int
    n_frames: int
    left_out: int
    left_out_misplaced: int
    uncertainty: Uncertainty
    validation: HeldOutValidation | None
    misplaced: MisplacedMarkers
    adequacy: Adequacy | None = None

    @property
    def misfit(self) -> bool:
        """The model leaves structure in the residuals: it lacks one of the robot's errors."""
        return self.adequacy is not None and not self.adequacy.adequate

    @property
    def other_disagrees(self) -> np.ndarray:
        """(K,) offsets where the other loss's fit is more than ``limit`` s.e. away."""
        return np.abs(self.z_other) > self.limit

    @property
    def held_out_disagrees(self) -> np.ndarray:
        """(K,) offsets where the held-out fit is more than ``limit`` s.e. away."""
        if self.z_held_out is None:
            return np.zeros(len(self.offsets), bool)
        return np.abs(self.z_held_out) > self.limit

    @property
    def passed(self) -> bool:
        agree = not (self.other_disagrees.any() or self.held_out_disagrees.any())
        return agree and not self.misfit

    @property
    def failed_offsets(self) -> tuple[str, ...]:
        bad = self.other_disagrees | self.held_out_disagrees
        return tuple(n for n, b in zip(self.offsets, bad, strict=True) if b)

    def _fits(self) -> tuple[str, str]:
        robust, linear = ("robust", "linear") if self.loss != "linear" else ("linear", "robust")
        return robust, linear

    @property
    def message(self) -> str:
        """One line: passed, or which offsets disagree, by how much, and the likely cause."""
        mine, other = self._fits()
        agree = not (self.other_disagrees.any() or self.held_out_disagrees.any())
        if agree and self.misfit:
            return (
                f"self-check FAILED: the model does not fit the data (its fits agree within "
                f"{self.limit:g} s.e., but {self.adequacy.message.removeprefix('WARNING: ')}); "
                "calibrate with the model chosen on the data (--model auto) or add the parameter"
            )
        if self.passed:
            compared = f"the {other} fit" + (
                f" (without the {self.left_out} detections > {FAR_SIGMAS:g} sigma off that the "
                f"{mine} fit ignores: {self._left_out_kinds()})"
                if self.left_out
                else ""
            )
            compared += " and the held-out fit" if self.z_held_out is not None else ""
            zs = (self.z_other, self.z_held_out)
            line = passed_line(compared, mine, self.offsets, zs, self.limit)
            if self.misplaced_ids:
                line += f"; but {_misplaced_text(self.misplaced)} (see Misplaced markers)"
            return line
        return failed_line(
            ((f"the {other} fit", self.z_other), ("the held-out fit", self.z_held_out)),
            self.offsets,
            mine,
            self.limit,
            self.causes,
        )

    def _left_out_kinds(self) -> str:
        misplaced, false = self.left_out_misplaced, self.left_out - self.left_out_misplaced
        if not misplaced:
            return "false detections"
        on = f"on the misplaced marker{'s' if len(self.misplaced_ids) > 1 else ''}"
        return on if not false else f"{misplaced} {on}, {false} false detections"

    def to_mapping(self) -> dict[str, Any]:
        """calibration.yaml's ``self_check``: passed, the message, the differences [s.e.]."""
        out: dict[str, Any] = {
            "passed": self.passed,
            "message": self.message,
            "limit_se": self.limit,
            "offsets": list(self.failed_offsets),
            "causes": list(self.causes),
            "ignored_detections": self.ignored,
            "left_out_of_the_other_fit": self.left_out,
            "misplaced_markers": list(self.misplaced_ids),
            "model_adequacy": None if self.adequacy is None else self.adequacy.to_mapping(),
            f"{self.other_loss}_fit_deg": _deg_map(self.offsets, self.x_other),
            f"{self.other_loss}_minus_fit_se": se_map(self.offsets, self.z_other),
        }
        if self.x_held_out is not None and self.z_held_out is not None:
            out["held_out_fit_deg"] = _deg_map(self.offsets, self.x_held_out)
            out["held_out_minus_fit_se"] = se_map(self.offsets, self.z_held_out)
        return out


def _misplaced_text(misplaced: MisplacedMarkers) -> str:
    """'a misplaced marker (37 off by 5.0 cm)' for the flagged markers."""
    flagged = misplaced.flagged
    listed = ", ".join(
        f"{m.marker_id} off by {100 * float(np.linalg.norm(m.offset)):.1f} cm" for m in flagged
    )
    return f"{'a misplaced marker' if len(flagged) == 1 else 'misplaced markers'} ({listed})"


def se_map(names: tuple[str, ...], values: np.ndarray) -> dict[str, float | str]:
    """{name: difference in s.e.} for calibration.yaml ('inf' where infinite)."""
    return {n: yaml_number(v) for n, v in zip(names, values, strict=True)}


def _deg_map(names: tuple[str, ...], values: np.ndarray) -> dict[str, float]:
    return {n: float(math.degrees(v)) for n, v in zip(names, values, strict=True)}


def z_scores(difference: np.ndarray, se: np.ndarray) -> np.ndarray:
    """(K,) differences of two fits in standard errors (an undetermined offset, s.e. inf: 0;
    s.e. 0: inf unless the fits are equal)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(se > 0, difference / se, np.where(difference == 0, 0.0, np.inf))
    return np.where(np.isinf(se), 0.0, z)  # an undetermined offset: the warnings say so


def passed_line(
    compared: str,
    mine: str,
    offsets: tuple[str, ...],
    zs: tuple[np.ndarray | None, ...],
    limit: float = LIMIT_SE,
) -> str:
    """'self-check passed: {compared} agree with the {mine} fit within 3 s.e. (largest: ...)'
    (``zs``: the compared fits' (K,) differences in s.e., None: not made)."""
    largest = np.max(np.vstack([np.abs(z) for z in zs if z is not None]), axis=0)
    k = int(np.nanargmax(np.where(np.isfinite(largest), largest, -1.0)))
    return (
        f"self-check passed: {compared} agree with the {mine} fit within "
        f"{limit:g} s.e. (largest: {offsets[k]} {largest[k]:.1f} s.e.)"
    )


def failed_line(
    fits: tuple[tuple[str, np.ndarray | None], ...],
    offsets: tuple[str, ...],
    mine: str,
    limit: float,
    causes: tuple[str, ...],
) -> str:
    """'self-check FAILED: {fit} ({offset} 3.5 s.e.) differs from the {mine} fit by more than
    3 s.e.; likely cause: ...' over the ``fits`` (name, (K,) differences in s.e. or None)."""
    parts = []
    for name, z in fits:
        bad = np.zeros(len(offsets), bool) if z is None else np.abs(z) > limit
        if bad.any():
            listed = ", ".join(
                f"{n} {abs(v):.1f} s.e." for n, v, b in zip(offsets, z, bad, strict=True) if b
            )
            parts.append(f"{name} ({listed})")
    return (
        f"self-check FAILED: {' and '.join(parts)} differ{'s' if len(parts) == 1 else ''} "
        f"from the {mine} fit by more than {limit:g} s.e.; likely cause: "
        f"{' or '.join(causes)}"
    )


def self_check(
    run: PointFit,
    *,
    uncertainty: Uncertainty | None = None,
    validation: HeldOutValidation | None = None,
    misplaced: MisplacedMarkers | None = None,
    holdout: str | None = HOLDOUT,
    fraction: float = HOLDOUT_FRACTION,
    limit: float = LIMIT_SE,
) -> SelfCheck:
    """Compare the run's fit with the other loss's fit and the held-out fit.

    ``uncertainty``, ``validation`` and ``misplaced`` are computed when not
    given (``validation`` with ``holdout`` / ``fraction``; ``holdout=None``: no
    held-out comparison).
    """
    p, x = run.problem, run.result.x
    loss, _ = run_loss(run)
    if uncertainty is None:  # as calibrate reports them (with the time offset's share)
        uncertainty = run_uncertainty(run)
    if misplaced is None:
        misplaced = misplaced_markers(p, x)
    if validation is None and holdout is not None:
        validation = _held_out(run, holdout, fraction)
    # detections the robust fit ignores: the linear fit is made without a few of them
    far = _ignored(run, x) if loss != "linear" else None
    leave_out = far if far is not None and far.mean() <= MAX_IGNORED_SHARE else None
    x_other, other_loss = other_fit(run, leave_out)
    se = uncertainty.standard_errors
    z_other = z_scores(x_other - x, _other_standard_errors(run, loss, x_other, other_loss, se))
    x_held = None if validation is None else validation.x_train
    z_held = None if x_held is None else z_scores(x_held - x, se)
    # ... and whether they are on flagged markers
    ignored_mask = _ignored(run, x_other) if far is None else far
    ids = p.marker_ids_all[p.inlier_index]
    flagged = tuple(m.marker_id for m in misplaced.flagged)
    ignored_elsewhere = int(np.sum(ignored_mask & ~np.isin(ids, flagged)))
    ignored = int(ignored_mask.sum())
    adequacy = model_adequacy(run)
    causes = _causes(
        np.abs(z_other) > limit,
        np.zeros(len(x), bool) if z_held is None else np.abs(z_held) > limit,
        misplaced,
        flagged,
        ignored,
        ignored_elsewhere,
        leave_out is not None,
        uncertainty.n_frames,
        adequacy,
    )
    return SelfCheck(
        offsets=p.offsets,
        x=np.asarray(x, float).copy(),
        loss=loss,
        x_other=x_other,
        other_loss=other_loss,
        x_held_out=x_held,
        standard_errors=se,
        z_other=z_other,
        z_held_out=z_held,
        limit=limit,
        causes=tuple(causes),
        misplaced_ids=flagged,
        ignored=ignored,
        n_frames=uncertainty.n_frames,
        left_out=0 if leave_out is None else int(leave_out.sum()),
        left_out_misplaced=0
        if leave_out is None
        else int(np.sum(leave_out & np.isin(ids, flagged))),
        uncertainty=uncertainty,
        validation=validation,
        misplaced=misplaced,
        adequacy=adequacy,
    )


def held_out_fit(run: PointFit, holdout: str, fraction: float) -> HeldOutValidation:
    """The run's fit again without the ``holdout`` split's share ``fraction`` (LM, the
    run's loss and rule), validated on the held-out detections."""
    return held_out_validation(
        run.problem, split=holdout, fraction=fraction, method="lm", loss=run.loss,
        fit_rule=run.fitted.rule,
    )  # fmt: skip


def _held_out(run: PointFit, holdout: str, fraction: float) -> HeldOutValidation | None:
    """The fit without the held-out share (None, warned, when the data cannot spare it)."""
    try:
        return held_out_fit(run, holdout, fraction)
    except CalibrationError as error:  # e.g. too few markers to hold some out
        log.warning("self-check without the held-out fit: %s", error)
        return None


def _other_standard_errors(
    run: PointFit, loss: str, x_other: np.ndarray, other_loss: str, se: np.ndarray
) -> np.ndarray:
    """The yardstick of the other fit: the run's s.e. (its ``loss``); for a linear run the
    robust refit's, the smaller on bad data."""
    if loss != "linear":
        return se
    p = run.problem
    scale_other = float(solvers.data_scale(p.residuals(x_other), other_loss))
    return offset_uncertainty(p, x_other, loss=other_loss, scale=scale_other).standard_errors


def _causes(
    other_bad: np.ndarray,
    held_bad: np.ndarray,
    misplaced: MisplacedMarkers,
    flagged: tuple[int, ...],
    ignored: int,
    ignored_elsewhere: int,
    left_out: bool,
    n_frames: int,
    adequacy: Adequacy,
) -> list[str]:
    """The likely causes of a disagreement (none when the fits agree); ``left_out``:
    the linear fit was made without the detections the robust fit ignores."""
    misread = misplaced.misread
    causes: list[str] = []
    if other_bad.any() or held_bad.any():
        evidence = []
        if ignored_elsewhere and left_out:
            # those far off are not what pulls the linear fit: nearer ones of the same kind are
            evidence.append(
                f"{ignored_elsewhere} detections > {FAR_SIGMAS:g} sigma off, left out of the "
                "linear fit; nearer ones pull it"
            )
        elif ignored_elsewhere:
            evidence.append(
                f"{ignored_elsewhere} detections > {FAR_SIGMAS:g} sigma off that the robust fit ignores"
            )
        if misread:
            evidence.append(
                f"{len(misread)} marker{'s' if len(misread) > 1 else ''} with another marker's "
                "detections under the id"
            )
        false = f"false detections ({', '.join(evidence)})" if evidence else None
        misplaced_text = _misplaced_text(misplaced) if flagged else None
        # the stronger evidence first: detections ignored off the misplaced markers
        if (
            false
            and (other_bad.any() or misread)
            and (not flagged or ignored_elsewhere > ignored // 2)
        ):
            causes.append(false)
            false = None
        if misplaced_text:
            causes.append(misplaced_text)
        if false and other_bad.any():
            causes.append(false)
        causes += adequacy.causes  # structure left: a parameter the model lacks
        if not causes:
            causes.append(
                f"too little data ({n_frames} frames: the fit hangs on a few of them; record more)"
            )
    return causes


def _ignored(run: PointFit, x_robust: np.ndarray) -> np.ndarray:
    """(N,) inlier detections more than ``FAR_SIGMAS`` noise sigmas off at the robust fit.

    sigma = median |r| / sqrt(2 ln 2) (the Rayleigh median, as the solver's
    scale). A redescending loss gives them (almost) no weight; least squares
    full weight. Measured on simulated sessions: true detections stay within
    about 10 sigma, false ones (other than near ghosts) lie 90-400 sigma off.
    """
    residuals = run.problem.residuals(x_robust).reshape(-1, 2)
    distance = np.linalg.norm(residuals, axis=1)
    sigma = float(np.median(distance)) / math.sqrt(2.0 * math.log(2.0))
    return far_off(distance, sigma)


def far_off(distance: np.ndarray, sigma: float) -> np.ndarray:
    """(N,) residual sizes ``distance`` beyond ``FAR_SIGMAS`` noise sigmas ``sigma``
    (same units): what a robust fit ignores and least squares gives full weight."""
    return distance > FAR_SIGMAS * max(sigma, 1e-300)
