"""Which of the robot's errors the data shows: candidate parameters chosen on the data.

The paper models five offsets. A real robot has more errors (a camera turned in
its mount, intrinsics a percent off, a camera a centimetre from where the URDF
puts it, a rolling shutter). Each candidate (a :class:`Candidate`: one parameter
or a group, such as a camera's four pinhole intrinsics) enters the model when it
is both

- **determinable**: with it, no parameter is a copy of another (design
  correlation below :data:`~calibrate.solve.problem.PAIR_CORRELATION_LIMIT`) and
  none is weakly determined (smallest singular value of the column-normalised
  Jacobian at least :data:`~calibrate.solve.problem.WEAK_SINGULAR_VALUE` in a
  direction the candidate takes part in): the identifiability rule of
  :mod:`calibrate.solve.offset_selection`;
- **needed**: the model with it, fitted from the current fit, moves it away from
  zero by more than noise: the Wald statistic ``W = theta^T C^-1 theta`` with
  ``C`` the reported (clustered sandwich) covariance of the robust fit
  (:func:`calibrate.assess.uncertainty.reported_uncertainty`), against the
  chi-square distribution with as many degrees of freedom as the candidate
  has parameters, at the level :data:`LEVEL`.

Each candidate is screened first at the current fit, without a refit: the data's
geometry with it (the determinability above) and the score test
(:func:`calibrate.assess.uncertainty.score_test`, asymptotically the same test as
the Wald test of the refit); only a candidate with score p below
:data:`~calibrate.solve.candidates.SCREEN_LEVEL`, a hundred times the level, is
refitted and decided by the Wald test.

Forward selection: every candidate is tried on the current model; the one with
the smallest p-value below the level joins, the model is refitted, and the
rest are tried again, until none is needed. Each decision is kept with its
reason (:class:`Decision`) for the summary, report.md and calibration.yaml.
The false-inclusion rate (a candidate added on a session without that error)
is measured in docs/calibration.md.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from calibrate.assess.uncertainty import ScoreTest, Uncertainty, reported_uncertainty, score_test
from calibrate.exceptions import CalibrationError
from calibrate.solve.candidates import (
    LEVEL,
    SCREEN_LEVEL,
    Candidate,
    Decision,
    ModelChoice,
    chi_square_p,
    p_text,
)
from calibrate.solve.problem import PAIR_CORRELATION_LIMIT, WEAK_SINGULAR_VALUE, Problem
from calibrate.solve.solvers import STEP_TOLERANCE, SolverResult, solve

log = logging.getLogger(__name__)

#: A weak direction "involves" a candidate's parameter when it carries this share.
INVOLVED_SHARE = 0.3


@dataclass(frozen=True)
class _Trial:
    """A candidate's fit on the current model: the extended problem, its result, the
    reported uncertainty, and the decision."""

    problem: Problem
    result: SolverResult | None
    uncertainty: Uncertainty | None
    decision: Decision


#: ``extend(problem, candidate)`` -> the same problem with the candidate's parameters
#: appended (zero at the current fit), or raises CalibrationError when it cannot.
Extend = Callable[[Problem, Candidate], Problem]


def choose_model(
    problem: Problem,
    result: SolverResult,
    candidates: Sequence[Candidate],
    extend: Extend,
    *,
    method: str = "lm",
    level: float = LEVEL,
) -> tuple[Problem, SolverResult, ModelChoice]:
    """Forward selection of ``candidates`` from ``problem``'s fit ``result`` (module doc).

    Returns the problem of the chosen model, its fit and the :class:`ModelChoice`.
    """
    base = tuple(problem.offsets)
    left = list(candidates)
    added: list[Candidate] = []
    decided: dict[str, Decision] = {}  # each candidate's latest decision
    while left:
        offered = [c for c in left if c.offered(problem.offsets)]
        trials = [_trial(problem, result, c, extend, method, level) for c in offered]
        decided.update({t.decision.candidate.label: t.decision for t in trials})
        needed = [t for t in trials if t.decision.added]
        if not needed:
            break
        best = min(needed, key=lambda t: (t.decision.p_value, -(t.decision.wald or 0.0)))
        problem, result = best.problem, best.result  # type: ignore[assignment]
        added.append(best.decision.candidate)
        left.remove(best.decision.candidate)
        log.info("model: %s added: %s", best.decision.candidate.label, best.decision.reason)
    decisions = tuple(decided[c.label] for c in candidates if c.label in decided)
    return problem, result, ModelChoice(base, tuple(added), decisions, level)


def _trial(
    problem: Problem,
    result: SolverResult,
    candidate: Candidate,
    extend: Extend,
    method: str,
    level: float,
) -> _Trial:
    """Fit the model with ``candidate`` from ``result`` and decide on it."""
    try:
        extended = extend(problem, candidate)
    except CalibrationError as error:
        return _Trial(problem, None, None, Decision(candidate, False, f"not tried: {error}"))
    names = list(extended.offsets)
    new = [names.index(p) for p in candidate.parameters]
    start = np.zeros(len(names))
    for i, name in enumerate(problem.offsets):
        start[names.index(name)] = result.x[i]
    scale = None if result.loss == "linear" else result.f_scale
    try:  # the screen at the current fit: most candidates are decided without a refit
        screen = score_test(extended, start, new, loss=result.loss, scale=scale)
    except (CalibrationError, np.linalg.LinAlgError) as error:
        return _Trial(problem, None, None, Decision(candidate, False, f"its fit failed: {error}"))
    why_not = _not_determinable(screen, names, new)
    if why_not:
        return _Trial(extended, None, None, Decision(candidate, False, why_not))
    p_screen = chi_square_p(screen.statistic, len(new))
    if p_screen >= SCREEN_LEVEL:
        shown = candidate.shown(screen.estimate, screen.standard_errors)
        reason = (
            f"not needed: {shown} (one step from the current fit); score {screen.statistic:.1f} "
            f"on {len(new)} (p {p_text(p_screen)})"
        )
        return _Trial(extended, None, None, Decision(candidate, False, reason, p_screen))
    try:
        fit = solve(
            extended, method, x0=start, loss=result.loss, f_scale=None if result.scale_from_data
            else result.f_scale, xtol=STEP_TOLERANCE, warm_start=True,
        )  # fmt: skip
        uncertainty = reported_uncertainty(
            extended, fit.x, loss=fit.loss, scale=fit.f_scale if fit.loss != "linear" else None
        )
    except (CalibrationError, np.linalg.LinAlgError) as error:
        return _Trial(problem, None, None, Decision(candidate, False, f"its fit failed: {error}"))
    why_not = _not_determinable(uncertainty, names, new)
    if why_not:
        return _Trial(extended, fit, uncertainty, Decision(candidate, False, why_not))
    wald, p_value = _wald(fit.x[new], uncertainty.covariance[np.ix_(new, new)])
    shown = candidate.shown(fit.x[new], np.sqrt(np.diag(uncertainty.covariance))[new])
    if p_value < level:
        reason = f"{shown}; Wald {wald:.1f} on {len(new)} (p {p_text(p_value)} < {level:g})"
        return _Trial(extended, fit, uncertainty, Decision(candidate, True, reason, p_value, wald))
    reason = f"not needed: {shown}; Wald {wald:.1f} on {len(new)} (p {p_text(p_value)})"
    return _Trial(extended, fit, uncertainty, Decision(candidate, False, reason, p_value, wald))


def _not_determinable(
    uncertainty: Uncertainty | ScoreTest, names: list[str], new: list[int]
) -> str | None:
    """Why the data cannot determine the candidate's parameters ``new`` with the others
    (None: it can): a copy of another parameter, or a weak direction through them."""
    correlation = uncertainty.design_correlation
    for i in new:
        partners = np.abs(correlation[i]).copy()
        partners[i] = 0.0
        worst = int(np.argmax(partners))
        if partners[worst] >= PAIR_CORRELATION_LIMIT:
            return (
                f"not determinable: this data cannot tell {names[i]} apart from {names[worst]} "
                f"(design correlation {partners[worst]:.3f})"
            )
    smallest = float(uncertainty.singular_values[-1])
    direction = uncertainty.weak_direction
    if smallest < WEAK_SINGULAR_VALUE and any(abs(direction[i]) > INVOLVED_SHARE for i in new):
        involved = [n for n, v in zip(names, direction, strict=True) if abs(v) > INVOLVED_SHARE]
        return (
            f"not determinable: with it, {' + '.join(involved)} are weakly determined by this "
            f"data (singular value {smallest:.3f} < {WEAK_SINGULAR_VALUE})"
        )
    return None


def _wald(theta: np.ndarray, covariance: np.ndarray) -> tuple[float, float]:
    """The Wald statistic of ``theta`` (k,) against zero and its chi-square p-value."""
    try:
        wald = float(theta @ np.linalg.solve(covariance, theta))
    except np.linalg.LinAlgError:
        return math.inf, 0.0
    if not math.isfinite(wald) or wald < 0:
        return math.inf, 0.0
    return wald, chi_square_p(wald, len(theta))

