"""The field run's self-check: do the robust fit, the linear fit and the held-out fit agree?

The field's version of :mod:`calibrate.assess.selfcheck` (same limit, rules and
wording), on the final :class:`~calibrate.targets.field.problem.FieldProblem` (the
points selected at the solution). Compared with the robust fit x, in the run's
standard errors (placement parameters in their units: the units cancel):

- the least-squares fit started from x, without the points the robust fit
  ignores: more than ``FIELD_FAR_SIGMAS`` (5) noise sigmas from their line, sigma =
  median |r| / 0.6745 (a line point's residual is a 1-D signed distance: the
  median of a 1-D normal's |r|; the carpet's 2-D residual uses the Rayleigh
  median), when they are at most ``MAX_IGNORED_SHARE`` of the points (else it
  keeps them, as the carpet's);
- the fit without the held-out frames: the frames cut into blocks of consecutive
  frames, every 5th held out (the carpet's ``poses`` split,
  :func:`calibrate.assess.validation.held_out_mask`: a random split would put nearly
  the same pose on both sides), refit from x on the rest.

Both refits are LM from x with the run's step tolerance. Beyond ``LIMIT_SE``
the check fails; likely causes: **wrong lines** (the off-the-lines warning is
up), **false line points** (the linear fit disagrees and the robust fit ignores
points far off), **too little data** (only the held-out fit disagrees, or
nothing else explains it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.assess.selfcheck import (
    CROSS_CHECK_LOSS,
    LIMIT_SE,
    MAX_IGNORED_SHARE,
    failed_line,
    passed_line,
    se_map,
    z_scores,
)
from calibrate.assess.uncertainty import difference_standard_errors
from calibrate.assess.validation import held_out_mask
from calibrate.solve.solvers import STEP_TOLERANCE, solve
from calibrate.targets.field.problem import FieldProblem
from calibrate.targets.field.solve import FieldFit

#: The median of |r| of a 1-D standard normal (sigma = median |r| / this).
MEDIAN_ABS_NORMAL = 0.6745
#: A line point this many noise sigmas off at the robust fit is ignored by it. Fewer than
#: the carpet's ``FAR_SIGMAS``: the field's residuals are heavy-tailed (a far point's
#: ground noise grows with its range squared): 4-6 % of a clean session's points lie
#: beyond 5 sigma (a normal: 6e-7), where the Cauchy fit at its scale (about 1.5 sigma)
#: gives them weight < 0.1 and least squares full weight. With 15 sigma the linear fit
#: of a clean 900-frame session was 4.5 s.e. off the truth and the check failed
#: (docs/field.md, "Self-check").
FIELD_FAR_SIGMAS = 5.0
#: The held-out share of the frames (every round(1/this)-th block of consecutive frames).
HOLDOUT_FRACTION = 0.2
#: The start of the off-the-lines warning of :func:`calibrate.targets.field.run.calibrate_field`.
OFF_THE_LINES = "WARNING: the points do not sit on the lines"


@dataclass(frozen=True)
class FieldSelfCheck:
    """The field run's fit x against the linear fit and the held-out fit.

    Attributes:
        offsets: (K,) the estimated parameters; x, x_linear, x_held_out: (K,) the
            fits in the problem's units (offsets [rad], place_x/place_y [dm],
            place_yaw [rad]); x_held_out None: too few frames to hold some out.
        standard_errors: (K,) of x (same units); z_linear, z_held_out: (K,) the
            differences from x in them.
        ignored: points > ``FIELD_FAR_SIGMAS`` sigma off at x; left_out: those of them the
            linear fit was made without; held_out_frames: frames held out;
            off_the_lines: the run warned that the points do not sit on the lines.
    """

    offsets: tuple[str, ...]
    x: np.ndarray
    loss: str
    x_linear: np.ndarray
    x_held_out: np.ndarray | None
    standard_errors: np.ndarray
    linear_standard_errors: np.ndarray
    z_linear: np.ndarray
    z_held_out: np.ndarray | None
    limit: float
    causes: tuple[str, ...]
    ignored: int
    left_out: int
    held_out_frames: int
    n_frames: int
    off_the_lines: bool

    @property
    def failed_offsets(self) -> tuple[str, ...]:
        bad = np.abs(self.z_linear) > self.limit
        if self.z_held_out is not None:
            bad |= np.abs(self.z_held_out) > self.limit
        return tuple(n for n, b in zip(self.offsets, bad, strict=True) if b)

    @property
    def passed(self) -> bool:
        return not self.failed_offsets

    @property
    def message(self) -> str:
        """One line: passed, or which parameters disagree, by how much, and the likely cause."""
        # a least-squares run (--loss linear) is checked against a robust refit
        mine, other = ("linear", "robust") if self.loss == "linear" else ("robust", "linear")
        if not self.passed:
            fits = ((f"the {other} fit", self.z_linear), ("the held-out fit", self.z_held_out))
            return failed_line(fits, self.offsets, mine, self.limit, self.causes)
        compared = f"the {other} fit" + (
            f" (without the {self.left_out} line points > {FIELD_FAR_SIGMAS:g} sigma off that the "
            "robust fit ignores)"
            if self.left_out
            else ""
        )
        compared += " and the held-out fit" if self.z_held_out is not None else ""
        zs = (self.z_linear, self.z_held_out)
        return passed_line(compared, mine, self.offsets, zs, self.limit)

    def to_mapping(self) -> dict[str, Any]:
        """calibration.yaml's ``self_check`` (the carpet's keys; differences in s.e.)."""
        out: dict[str, Any] = {
            "passed": self.passed,
            "message": self.message,
            "limit_se": self.limit,
            "offsets": list(self.failed_offsets),
            "causes": list(self.causes),
            "ignored_line_points": self.ignored,
            "left_out_of_the_other_fit": self.left_out,
            f"{CROSS_CHECK_LOSS if self.loss == 'linear' else 'linear'}_minus_fit_se": se_map(
                self.offsets, self.z_linear
            ),
        }
        if self.z_held_out is not None:
            out["held_out_frames"] = self.held_out_frames
            out["held_out_minus_fit_se"] = se_map(self.offsets, self.z_held_out)
        return out


def far_points(problem: FieldProblem, x: np.ndarray) -> np.ndarray:
    """(N,) used points more than ``FIELD_FAR_SIGMAS`` noise sigmas from their line / feature at x.

    sigma from the line points' 1-D distances (median |r| / 0.6745); a crossing's
    2-D residual is measured by its length against the same sigma.
    """
    distance = problem.distances(x)
    lines = problem.is_line
    if lines.any():
        sigma = float(np.median(distance[lines])) / MEDIAN_ABS_NORMAL
    else:  # crossings and marks only: 2-D residuals (the Rayleigh median, as the carpet's)
        sigma = float(np.median(distance)) / math.sqrt(2.0 * math.log(2.0))
    return distance > FIELD_FAR_SIGMAS * max(sigma, 1e-300)


def _refit(problem: FieldProblem, x: np.ndarray, loss: str) -> np.ndarray:
    """LM from x (a nearby solution: full steps) with the run's step tolerance."""
    return solve(problem, "lm", x0=x, loss=loss, xtol=STEP_TOLERANCE, warm_start=True).x


def field_self_check(
    run: FieldFit, *, held_out_x: np.ndarray | None = None, limit: float = LIMIT_SE
) -> FieldSelfCheck:
    """Compare the run's fit with the linear refit and the held-out refit (module doc).

    ``held_out_x``: the held-out fit when already made (tests force a disagreement).
    """
    p, x = run.problem, np.asarray(run.x, float)
    se = run.uncertainty.standard_errors
    far = far_points(p, x)
    leave_out = far.any() and far.mean() <= MAX_IGNORED_SHARE
    if run.loss == "linear":  # the other loss: a robust refit on the same points
        leave_out = False
        other = solve(p, "lm", x0=x, loss=CROSS_CHECK_LOSS, xtol=STEP_TOLERANCE, warm_start=True)
        x_linear, scale = other.x, other.f_scale
        far = far_points(p, x_linear)
    else:
        linear = p.excluding(np.flatnonzero(far)) if leave_out else p
        x_linear, scale = _refit(linear, x, "linear"), run.f_scale
    held_frames = 0
    if held_out_x is None:
        held, _ = held_out_mask(p, "poses", HOLDOUT_FRACTION)  # type: ignore[arg-type]
        rows = np.unique(p.pose_index_all)
        held_rows = np.unique(p.pose_index_all[held])
        train = np.setdiff1d(rows, held_rows)
        held_frames = len(held_rows)
        if held_frames and len(np.intersect1d(train, p.pose_index)) >= 2:
            held_out_x = _refit(p.frame_subset(train), x, run.loss)
    # the yardstick of the linear fit: the spread of the difference itself (far line
    # points scatter least squares several robust s.e. on clean data, docs/field.md)
    se_linear = difference_standard_errors(
        p, x_linear, x, loss_a="linear" if run.loss != "linear" else CROSS_CHECK_LOSS,
        loss_b=run.loss, scale_a=scale if run.loss == "linear" else None, scale_b=scale,
        used_a=~far if leave_out else None,
    )  # fmt: skip
    z_linear = z_scores(x_linear - x, se_linear)
    z_held = None if held_out_x is None else z_scores(held_out_x - x, se)
    off = any(n.startswith(OFF_THE_LINES) for n in run.notes)
    linear_bad = bool(np.any(np.abs(z_linear) > limit))
    held_bad = z_held is not None and bool(np.any(np.abs(z_held) > limit))
    causes: list[str] = []
    if linear_bad or held_bad:
        if off:
            causes.append(
                f"wrong lines (median distance {100 * run.after['median_error_m']:.1f} cm after "
                "the fit: the points do not sit on the lines)"
            )
        if linear_bad and far.any():
            causes.append(
                f"false line points ({int(far.sum())} points > {FIELD_FAR_SIGMAS:g} sigma off"
                + (", left out of the linear fit; nearer ones pull it)" if leave_out else
                   " that the robust fit ignores pull least squares)")
            )  # fmt: skip
        if not causes:
            causes.append(
                f"too little data ({run.uncertainty.n_frames} frames: the fit hangs on a few of "
                "them; record more)"
            )
    return FieldSelfCheck(
        offsets=p.offsets,
        x=x.copy(),
        loss=run.loss,
        x_linear=x_linear,
        x_held_out=held_out_x,
        standard_errors=se,
        linear_standard_errors=se_linear,
        z_linear=z_linear,
        z_held_out=z_held,
        limit=limit,
        causes=tuple(causes),
        ignored=int(far.sum()),
        left_out=int(far.sum()) if leave_out else 0,
        held_out_frames=held_frames,
        n_frames=run.uncertainty.n_frames,
        off_the_lines=off,
    )
