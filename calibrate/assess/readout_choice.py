"""Whether a session shows the camera's rolling shutter: the readout time chosen on the data.

With a joint stream (dataset v2 ``joints.csv``) and the time offset estimated, the
readout time ``r`` [s] (:mod:`calibrate.solve.rolling_shutter`: each detection at
row ``v`` exposed ``r / height * (v - v_c)`` after the image centre's row) is fitted
with the offsets, the time offset held at the run's estimate (the reference row
being the centre, the time offset is the frames' mean exposure either way). It
joins the model by the model choice's two tests (:mod:`calibrate.assess.model_choice`):

- **determinable**: its standard error is finite and its design correlation with
  every offset and with the time offset (the design over offsets, time offset and
  readout) is below :data:`~calibrate.solve.problem.PAIR_CORRELATION_LIMIT`;
- **needed**: the Wald statistic ``(r / se)^2`` on one degree of freedom has
  p < :data:`~calibrate.solve.candidates.LEVEL` (``se`` from the reported
  clustered covariance of the robust fit,
  :func:`calibrate.assess.uncertainty.reported_uncertainty`).

When it joins, the problem handed on sees each detection from the pose at its own
row's time with the readout held at its estimate (its parameters are the offsets
alone, so the statistics, the self-check and the record take it as any point
problem); when not, the problem and fit are returned as they came.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from calibrate.assess.uncertainty import Uncertainty, reported_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.session.binding import bind
from calibrate.solve.candidates import LEVEL, chi_square_p, p_text
from calibrate.solve.latency import TimeOffset, sweep_residuals
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.problem import PAIR_CORRELATION_LIMIT
from calibrate.solve.rolling_shutter import Readout, held_readout_problem, rolling_shutter_problem
from calibrate.solve.solvers import SolverResult, solve

log = logging.getLogger(__name__)


def estimate_readout(
    problem: CalibrationProblem,
    result: SolverResult,
    latency: TimeOffset,
    *,
    rule: OutlierRule,
    refine: bool,
    method: str,
    options: dict[str, Any],
    level: float = LEVEL,
) -> tuple[CalibrationProblem, SolverResult, TimeOffset, Readout]:
    """The readout time estimated with the offsets (and the time offset, when the run
    estimated it: ``latency.estimated``) from ``result``, the fit of ``problem`` bound at
    the run's time offset ``latency``; added when the data determines and needs it
    (module doc).

    ``rule``, ``refine``, ``method``, ``options``: the run's, as for
    :func:`calibrate.pipeline.estimate_time_offset`: when added, the problem is rebound
    at the joint time offset, the rule applied again (at the joint solution with
    ``refine``, else where it was) with each detection at its own row's time and the
    readout held at its estimate, and the offsets fitted once more with ``method``.
    Returns the problem, its fit, the time offset (re-estimated with the readout when
    added, else ``latency``) and the :class:`Readout`; when not added, ``problem``,
    ``result`` and ``latency`` unchanged.
    """
    with_time = latency.estimated
    joint = rolling_shutter_problem(problem, 0.0, estimate_time_offset=with_time, shared=True)
    x0 = np.r_[result.x, [problem.bound.time_offset] if with_time else [], 0.0]
    try:
        fit = solve(joint, "lm", x0=x0, warm_start=True, **options)
        uncertainty = reported_uncertainty(
            joint, fit.x, loss=fit.loss, scale=fit.f_scale if fit.loss != "linear" else None
        )
    except (CalibrationError, np.linalg.LinAlgError) as error:
        return problem, result, latency, Readout(0.0, math.inf, False, f"its fit failed: {error}")
    value, se = float(fit.x[-1]), float(uncertainty.standard_errors[-1])
    why_not = _not_determinable(uncertainty, joint.offsets, se)
    if why_not:
        return problem, result, latency, Readout(value, se, False, f"not determinable: {why_not}")
    wald = (value / se) ** 2
    p_value = chi_square_p(wald, 1)
    shown_p = p_text(p_value)
    shown = f"{1000 * value:+.2f} +- {1000 * se:.2f} ms"
    if not p_value < level:
        reason = f"not needed: readout {shown}; Wald {wald:.1f} on 1 (p {shown_p})"
        return problem, result, latency, Readout(value, se, False, reason)
    reason = f"readout {shown}; Wald {wald:.1f} on 1 (p {shown_p} < {level:g})"
    log.info("rolling shutter added: %s", reason)
    k = len(problem.offsets)
    time_offset = float(fit.x[k]) if with_time else problem.bound.time_offset
    shutter = _with_readout(problem, fit.x[:k], time_offset, value, rule, refine)
    final = solve(shutter, method, x0=fit.x[:k], warm_start=True, **options)
    total = dataclasses.replace(
        final,
        iterations=result.iterations + fit.iterations + final.iterations,
        evaluations=result.evaluations + fit.evaluations + final.evaluations,
        seconds=result.seconds + fit.seconds + final.seconds,
        x0=result.x0,
        global_stage=result.global_stage,
    )
    if with_time:
        latency = _time_offset_with_readout(latency, shutter, final, uncertainty, k)
    return shutter, total, latency, Readout(value, se, True, reason)


def _not_determinable(uncertainty: Uncertainty, names: Sequence[str], se: float) -> str | None:
    """Why the data cannot determine the readout (the last parameter), None when it can."""
    if not math.isfinite(se):
        return "its standard error is not finite"
    partners = np.abs(np.asarray(uncertainty.design_correlation)[-1, :-1])
    worst = int(np.argmax(partners))
    if partners[worst] >= PAIR_CORRELATION_LIMIT:
        return (
            f"this data cannot tell the readout apart from {names[worst]} (design "
            f"correlation {partners[worst]:.3f})"
        )
    return None


def _with_readout(
    problem: CalibrationProblem,
    x: np.ndarray,
    time_offset: float,
    readout: float,
    rule: OutlierRule,
    refine: bool,
) -> CalibrationProblem:
    """``problem`` rebound at ``time_offset`` [s] through the rolling shutter with the
    readout held at ``readout`` [s], the rule applied again (at ``x`` with ``refine``)."""
    bound = problem.bound
    rebound = bind(
        bound.dataset, bound.robot, time_offset, track=bound.track, held=bound.held,
        rebinding=True,
    )  # fmt: skip
    outlier_x = x if refine else problem.outlier_x
    return held_readout_problem(
        rebound, readout, residual=problem.residual_kind, outlier_x=outlier_x, rule=rule
    )


def _time_offset_with_readout(
    latency: TimeOffset,
    problem: CalibrationProblem,
    final: SolverResult,
    uncertainty: Uncertainty,
    k: int,
) -> TimeOffset:
    """``latency`` estimated again with the readout: its value where ``problem`` is
    bound, its standard error from the joint ``uncertainty`` (offsets (k,), time offset,
    readout), the sweep residuals after on ``problem``."""
    value, se = problem.bound.time_offset, float(uncertainty.standard_errors[k])
    message = (
        f"time offset {1000 * value:+.2f} +- {1000 * se:.2f} ms estimated with the offsets "
        f"and the rolling shutter (image stamps {'late' if value < 0 else 'early'} by "
        f"{1000 * abs(value):.1f} ms)"
    )
    log.info("%s", message)
    return dataclasses.replace(
        latency, value=value, message=message, standard_error=se,
        after=sweep_residuals(problem, final.x), joint=uncertainty,
    )  # fmt: skip
