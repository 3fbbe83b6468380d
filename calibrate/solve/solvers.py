"""Solvers for a :class:`~calibrate.solve.problem.Problem`.

- ``lm`` (default): Levenberg-Marquardt with the analytic Jacobian, on the
  normal equations the problem assembles frame by frame (robust losses by
  Newton steps on iteratively reweighted least squares).
- ``nelder-mead``: the paper's default, on the sum of squared residuals.
- ``cma-es``: CMA-ES (the ``cmaes`` package), the paper's alternative.

All three minimise the same objective: ``sum_i rho(|r_i|^2 / s^2) s^2`` over
the detections' 2-D residuals r_i (``rho`` the identity for ``loss='linear'``,
which makes it the paper's J for ground residuals; s = ``f_scale``).

The scale of a robust loss comes from the data unless ``f_scale`` is given:
``s = k sigma`` with ``sigma = median_i |r_i| / sqrt(2 ln 2)`` (the noise per
axis of a 2-D Gaussian whose radial median that is, the Rayleigh median) and
``k`` the loss's tuning constant for 95 % efficiency on such noise
(:data:`TUNING`). LM re-estimates sigma after every accepted step, the other
methods between restarts, until it is stable (iteratively reweighted least
squares with a concomitant scale): from far away the scale is large and the
loss nearly linear, near the solution it is the noise's, and detections many
sigma off (false detections) no longer count. ``loss='auto'`` is
:data:`ROBUST_LOSS` with that scale, the default of ``ipmcal calibrate``.

:func:`global_start` is the coarse global stage in front of the local solver:
robust LM from several starts on a subsample of the frames, the best start by
the median residual.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from calibrate.exceptions import CalibrationError
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.problem import MISS_PENALTY_M, Problem

log = logging.getLogger(__name__)

METHODS = ("lm", "nelder-mead", "cma-es")
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "tukey")
#: What ``loss='auto'`` means: a redescending loss (wrong-id detections sit many
#: sigma away; a redescending loss ignores them, Huber's would not).
ROBUST_LOSS = "cauchy"
#: s = TUNING[loss] * sigma: 95 % asymptotic efficiency for 2-D Gaussian noise
#: (radial residuals; computed numerically, see docs/calibration.md).
TUNING = {"soft_l1": 1.288, "huber": 1.483, "cauchy": 2.521, "tukey": 5.09}
#: sigma of a 2-D Gaussian = median |r| / RAYLEIGH_MEDIAN.
RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))
#: The scale is stable when it changes by less than this (relative) in a step.
SCALE_TOLERANCE = 1e-3
#: LM moves no offset by more than this in one step [rad]: from a far start a full
#: step can take torso_roll from 0 to 380 deg.
MAX_STEP = math.radians(30.0)
#: The local solver of a calibration stops on a step below this [rad] (1.7e-4 deg, a
#: fiftieth of the statistical error at 60k detections; LM converges quadratically
#: there, so what is left is far smaller).
STEP_TOLERANCE = 1e-5
#: The scale s (5 cm, 2 px) where none comes from the data: of least squares, where s
#: cancels from the minimum but not from the arithmetic of the objective's value, and
#: of the reprojection stage that brings a start with rays above the horizon in.
FIXED_SCALE = {"ground": 0.05, "image": 2.0}


@dataclass(frozen=True)
class SolverResult:
    """What a solver found; angles [rad], J [m^2], seconds of wall time.

    ``loss`` is the loss actually used (``'auto'`` resolved), ``f_scale`` its
    scale s ([m] or [px], None for ``linear``) at the solution and
    ``scale_from_data`` whether s was estimated from the residuals.
    """

    method: str
    x: np.ndarray
    offsets: dict[str, float]
    J_before: float
    J_after: float
    objective_before: float
    objective_after: float
    iterations: int
    evaluations: int
    seconds: float
    success: bool
    message: str
    loss: str = "linear"
    f_scale: float | None = None
    scale_from_data: bool = False
    x0: np.ndarray | None = None
    global_stage: GlobalStart | None = field(default=None, repr=False)


def _rho(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """The losses rho(z) and rho'(z) (scipy's, and Tukey's biweight)."""
    values, first, _ = _rho3(z, loss)
    return values, first


def _rho3(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rho(z), rho'(z) and rho''(z) of a loss."""
    if loss == "linear":
        return z, np.ones_like(z), np.zeros_like(z)
    if loss == "soft_l1":
        root = np.sqrt(1.0 + z)
        return 2.0 * (root - 1.0), 1.0 / root, -0.5 / (root * (1.0 + z))
    if loss == "huber":
        big = z > 1.0
        root = np.sqrt(np.where(big, z, 1.0))
        return (
            np.where(big, 2.0 * root - 1.0, z),
            np.where(big, 1.0 / root, 1.0),
            np.where(big, -0.5 / (root * root * root), 0.0),
        )
    if loss == "cauchy":
        inverse = 1.0 / (1.0 + z)
        return np.log1p(z), inverse, -(inverse**2)
    if loss == "tukey":
        inside = np.clip(1.0 - z, 0.0, None)
        return (1.0 - inside**3) / 3.0, inside**2, -2.0 * inside
    raise CalibrationError(f"loss must be one of {LOSSES}, got {loss!r}")


def resolve_loss(loss: str) -> str:
    """``'auto'`` -> :data:`ROBUST_LOSS`; any other known loss unchanged."""
    if loss == "auto":
        return ROBUST_LOSS
    if loss not in LOSSES:
        raise CalibrationError(f"loss must be 'auto' or one of {LOSSES}, got {loss!r}")
    return loss


def robust_sum(residuals: np.ndarray, loss: str, f_scale: float) -> float:
    """``sum_i rho(|r_i|^2 / s^2) s^2`` over (N, 2) (or flattened (2N,)) residuals."""
    z = np.sum(residuals.reshape(-1, 2) ** 2, axis=1) / f_scale**2
    return float(np.sum(_rho(z, loss)[0]) * f_scale**2)


def noise_sigma(residuals: np.ndarray) -> float:
    """Robust noise per axis of (N, 2) residuals: ``median |r_i| / sqrt(2 ln 2)``.

    For 2-D Gaussian noise of sigma per axis the radial distance is Rayleigh
    distributed with median sigma sqrt(2 ln 2); a minority of gross errors
    moves the median, not the estimate's order of magnitude (40 % of them
    inflate it 1.6x).
    """
    r = np.sqrt(np.sum(residuals.reshape(-1, 2) ** 2, axis=1))
    sigma = float(np.median(r)) / RAYLEIGH_MEDIAN if len(r) else 0.0
    return sigma if sigma > 0 else 1e-12


def data_scale(residuals: np.ndarray, loss: str) -> float:
    """The loss scale s = TUNING[loss] * :func:`noise_sigma` of the residuals."""
    return TUNING[loss] * noise_sigma(residuals)


class _Groups:
    """Detections of one marker id in one frame: a marker is seen at most once per image.

    Where a frame has several detections under one id (a ghost of a reflection,
    a misread id next to the real one), the robust objective counts only the
    one nearest its prediction (:meth:`mask`); least squares counts them all.
    """

    def __init__(self, problem: Problem) -> None:
        self.n = problem.n_detections
        ids = problem.marker_ids.astype(np.int64)
        key = problem.pose_index.astype(np.int64) * (int(ids.max(initial=0)) + 1) + ids
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
        first = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
        sizes = np.diff(np.r_[first, len(key)])
        shared = np.repeat(sizes > 1, sizes)
        self.members = order[shared]  # detections in shared groups, group after group
        shared_sizes = sizes[sizes > 1]
        self.starts = np.r_[0, np.cumsum(shared_sizes)[:-1]].astype(int)
        self.group_of = np.repeat(np.arange(len(shared_sizes)), shared_sizes)

    def mask(self, squared: np.ndarray) -> np.ndarray:
        """(N,) 1 for the detections that count, 0 for the others of a shared group."""
        mask = np.ones(self.n)
        if len(self.members):
            values = squared[self.members]
            nearest = np.minimum.reduceat(values, self.starts)
            mask[self.members[values > nearest[self.group_of]]] = 0.0
        return mask


class _Objective:
    """``sum_i m_i rho(|r_i|^2 / s^2) s^2`` of a problem's residuals (m: :class:`_Groups`'
    mask for robust losses, all ones for ``linear``), counting its evaluations."""

    def __init__(self, problem: Problem, loss: str, f_scale: float) -> None:
        self.problem, self.loss, self.f_scale = problem, loss, f_scale
        self.groups = None if loss == "linear" else _Groups(problem)
        self.evaluations = 0

    def terms(self, residuals: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(N,) squared residual norms and the mask (None: all count)."""
        squared = np.sum(residuals.reshape(-1, 2) ** 2, axis=1)
        return squared, None if self.groups is None else self.groups.mask(squared)

    def sigma(self, residuals: np.ndarray) -> float:
        """:func:`noise_sigma` of the residuals that count."""
        squared, mask = self.terms(residuals)
        if mask is not None:
            squared = squared[mask > 0]
        sigma = math.sqrt(float(np.median(squared))) / RAYLEIGH_MEDIAN if len(squared) else 0.0
        return sigma if sigma > 0 else 1e-12

    def value(self, residuals: np.ndarray, f_scale: float | None = None) -> float:
        s = self.f_scale if f_scale is None else f_scale
        squared, mask = self.terms(residuals)
        values = _rho(squared / s**2, self.loss)[0]
        return float((values if mask is None else values @ mask).sum() * s**2)

    def __call__(self, x: np.ndarray) -> float:
        self.evaluations += 1
        return self.value(self.problem.residuals(x))


def counted(problem: Problem, x: np.ndarray, loss: str = "auto") -> np.ndarray:
    """(N,) 1 for the inlier detections the robust objective counts at ``x``, 0 for the
    others of a frame's shared marker id (:class:`_Groups`); all ones for ``linear``."""
    if resolve_loss(loss) == "linear":
        return np.ones(problem.n_detections)
    squared = np.sum(problem.residuals(np.asarray(x, float)).reshape(-1, 2) ** 2, axis=1)
    return _Groups(problem).mask(squared)


def irls_weights(problem: Problem, x: np.ndarray, loss: str, f_scale: float | None) -> np.ndarray:
    """(N,) the weights the fit gives the inliers at ``x``: rho'(|r|^2 / s^2) times
    :func:`counted` (ones for ``linear``; ``f_scale`` None: the solver's scale from
    the residuals at x)."""
    loss = resolve_loss(loss)
    if loss == "linear":
        return np.ones(problem.n_detections)
    objective = _Objective(problem, loss, 1.0)
    residuals = problem.residuals(np.asarray(x, float))
    s = TUNING[loss] * objective.sigma(residuals) if f_scale is None else f_scale
    squared, mask = objective.terms(residuals)
    return _rho(squared / s**2, loss)[1] * mask


def solve(
    problem: Problem,
    method: str = "lm",
    *,
    x0: np.ndarray | None = None,
    loss: str = "linear",
    f_scale: float | None = None,
    seed: int = 0,
    max_evaluations: int = 20000,
    xtol: float = 1e-11,
    warm_start: bool = False,
    damping: float = 1e-3,
) -> SolverResult:
    """Minimise the problem's objective from ``x0`` (default zeros) with ``method``.

    ``loss``: ``'auto'`` (:data:`ROBUST_LOSS`) or one of :data:`LOSSES`.
    ``f_scale``: the robust loss's scale s ([m] or [px]); None (default): from
    the residuals, re-estimated until stable (module docstring). ``xtol``
    [rad]: LM stops when no offset moves more than this in a step.
    ``warm_start``: x0 is the solution of a nearby problem (a subsample, other
    inliers), so LM takes full Newton steps from the first iteration;
    ``damping``: LM's initial damping (relative to the diagonal). Robust LM
    without ``x0`` starts where :func:`global_start` (from zero) ends.
    """
    loss, x0, auto_start = _checked_start(problem, method, x0, loss, f_scale)
    tuning = TUNING[loss] if loss != "linear" and f_scale is None else None
    start = time.perf_counter()
    scale = FIXED_SCALE[problem.residual_kind] if f_scale is None else f_scale
    objective = _Objective(problem, loss, scale)
    residuals0 = problem.residuals(x0).reshape(-1, 2)
    if tuning is not None:
        objective.f_scale = tuning * objective.sigma(residuals0)
    before = objective.value(residuals0)
    stage = None
    if method == "lm":
        settings = _LMSettings(max_evaluations, tuning, xtol, damping)
        descent, stage = _solve_lm(
            objective, x0, residuals0, settings, auto_start=auto_start, warm_start=warm_start
        )
    else:
        descent = _solve_by_restarts(objective, method, x0, tuning, seed, max_evaluations)
    x, residuals = _within_half_turn(descent.x, descent.residuals)
    residuals = problem.residuals(x) if residuals is None else residuals
    if tuning is not None:  # the scale at the solution (the last step came after its update)
        objective.f_scale = tuning * objective.sigma(residuals)
    seconds = time.perf_counter() - start
    ground = problem.residual_kind == "ground"
    return SolverResult(
        method=method,
        x=np.asarray(x, dtype=float),
        offsets=dict(zip(problem.offsets, (float(v) for v in x), strict=True)),
        J_before=float(np.sum(residuals0**2)) if ground else problem.cost(x0),
        J_after=float(np.sum(residuals**2)) if ground else problem.cost(x),
        objective_before=before,
        objective_after=objective.value(residuals),
        iterations=descent.iterations,
        evaluations=descent.evaluations,
        seconds=seconds,
        success=descent.success,
        message=descent.message,
        loss=loss,
        f_scale=None if loss == "linear" else float(objective.f_scale),
        scale_from_data=tuning is not None,
        x0=x0,
        global_stage=stage,
    )


def _checked_start(
    problem: Problem, method: str, x0: np.ndarray | None, loss: str, f_scale: float | None
) -> tuple[str, np.ndarray, bool]:
    """The resolved loss, the start x0 (K,) (default zeros) and whether the global stage
    chooses the start (robust LM without ``x0``); raises on a bad argument."""
    if method not in METHODS:
        raise CalibrationError(f"method must be one of {METHODS}, got {method!r}")
    loss = resolve_loss(loss)
    k = len(problem.offsets)
    # robust LM without a start: the global stage picks it (from zero; the same
    # minimum LM finds from zero, in a few full-data iterations instead of ~12)
    auto_start = x0 is None and method == "lm" and loss != "linear"
    x0 = np.zeros(k) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape != (k,) or not np.all(np.isfinite(x0)):
        raise CalibrationError(f"x0 must be {k} finite values for {list(problem.offsets)}")
    if f_scale is not None and not (math.isfinite(f_scale) and f_scale > 0):
        raise CalibrationError(f"f_scale must be a positive number, got {f_scale}")
    return loss, x0, auto_start


@dataclass(frozen=True)
class _Descent:
    """Where a local solver ended: x (K,), its iterations and evaluations, whether it
    converged and how, and the residuals (N, 2) at x (None: not evaluated there)."""

    x: np.ndarray
    iterations: int
    evaluations: int
    success: bool
    message: str
    residuals: np.ndarray | None = None


def _solve_lm(
    objective: _Objective,
    x0: np.ndarray,
    residuals0: np.ndarray,
    settings: _LMSettings,
    *,
    auto_start: bool,
    warm_start: bool,
) -> tuple[_Descent, GlobalStart | None]:
    """LM on ``objective`` from x0 (residuals0 (N, 2) there), and the global stage when
    it chose the start (``auto_start``); a start with rays above the horizon is
    brought in by reprojection errors first. Counts include both stages."""
    problem = objective.problem
    iterations = evaluations = 0
    start_x, start_residuals = x0, residuals0
    stage = None
    if auto_start:
        stage = global_start(problem, x0, loss=objective.loss)
        start_x, start_residuals, warm_start = stage.x, None, True
        residuals_at_start = problem.residuals(start_x).reshape(-1, 2)
        evaluations = stage.evaluations
    else:
        residuals_at_start = residuals0
    # (a ground residual is MISS_PENALTY_M on both axes exactly when its ray misses)
    if problem.residual_kind == "ground" and np.any(
        np.all(residuals_at_start == MISS_PENALTY_M, axis=1)
    ):
        image = _image_stage(problem, start_x, objective.loss, settings)
        start_x, iterations = image.x, image.iterations
        evaluations += image.evaluations
        start_residuals, warm_start = None, False
    elif auto_start:
        start_residuals = residuals_at_start
        if settings.tuning is not None:
            objective.f_scale = settings.tuning * objective.sigma(start_residuals)
    descent = _LevenbergMarquardt(objective, start_x, settings, start_residuals, warm_start).run()
    return dataclasses.replace(
        descent,
        iterations=iterations + descent.iterations,
        evaluations=evaluations + descent.evaluations,
    ), stage


def _image_stage(problem: Problem, x0: np.ndarray, loss: str, settings: _LMSettings) -> _Descent:
    """LM on reprojection errors from x0: rays above the horizon at x0 make ground errors
    explode near the horizon and give no gradient past it; reprojection errors stay
    bounded there, so they bring x into the basin first."""
    image = _Objective(problem.with_residual("image"), loss, FIXED_SCALE["image"])
    return _LevenbergMarquardt(image, x0, settings).run()


def _solve_by_restarts(
    objective: _Objective,
    method: str,
    x0: np.ndarray,
    tuning: float | None,
    seed: int,
    max_evaluations: int,
) -> _Descent:
    """Nelder-Mead or CMA-ES from x0; with a scale from the data (``tuning``) restarted
    at the new scale until scale and x are stable (at most 10 runs)."""
    problem = objective.problem
    x, iterations, evaluations, success, message = x0, 0, 0, True, ""
    for _ in range(1 if tuning is None else 10):
        if tuning is not None:
            objective.f_scale = tuning * objective.sigma(problem.residuals(x))
        objective.evaluations = 0
        previous = x
        if method == "nelder-mead":
            x, more_iterations, success, message = _nelder_mead(objective, x, max_evaluations)
        else:
            x, more_iterations, success, message = _cma_es(objective, x, seed, max_evaluations)
        iterations += more_iterations
        evaluations += objective.evaluations
        if tuning is None:
            break
        new_scale = tuning * objective.sigma(problem.residuals(x))
        if abs(new_scale / objective.f_scale - 1.0) < SCALE_TOLERANCE and np.allclose(
            x, previous, rtol=0.0, atol=1e-9
        ):
            break
    return _Descent(x, iterations, evaluations, success, message)


def _within_half_turn(
    x: np.ndarray, residuals: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """x (K,) with every offset beyond +-180 deg wrapped into it (offsets are angles),
    and the residuals at x (None when x moved)."""
    x = np.asarray(x, dtype=float)
    if np.any(np.abs(x) > math.pi):
        return np.where(np.abs(x) > math.pi, np.mod(x + math.pi, 2.0 * math.pi) - math.pi, x), None
    return x, residuals


def _nelder_mead(objective: _Objective, x0: np.ndarray, max_evaluations: int):  # noqa: ANN202
    """scipy's Nelder-Mead from a 1 deg simplex (the paper's solver)."""
    k = len(x0)
    before = objective(x0)
    objective.evaluations = 0
    step = math.radians(1.0)
    simplex = np.vstack([x0, x0 + step * np.eye(k)])
    result = minimize(
        objective,
        x0,
        method="Nelder-Mead",
        options={
            "initial_simplex": simplex,
            "xatol": 1e-8,
            "fatol": 1e-12 * max(before, 1.0),
            "maxfev": max_evaluations,
            "adaptive": k > 4,
        },
    )
    return result.x, int(result.nit), bool(result.success), str(result.message)


@dataclass(frozen=True)
class GlobalStart:
    """The coarse global stage: each start, where LM took it on the subsample, its score.

    ``score``: the median residual distance ([m] or [px]) over the
    subsample's detections at each end point; the best (lowest) is ``x``.
    """

    x: np.ndarray
    starts: np.ndarray  # (S, K)
    ends: np.ndarray  # (S, K)
    scores: np.ndarray  # (S,)
    frames: int
    detections: int
    seconds: float
    evaluations: int

    @property
    def best(self) -> int:
        return int(np.argmin(self.scores))


#: Frames the global stage uses (evenly spread over the session).
GLOBAL_FRAMES = 160


def global_start(
    problem: Problem,
    x0: np.ndarray | None = None,
    *,
    loss: str = "auto",
    starts: np.ndarray | None = None,
    n_frames: int = GLOBAL_FRAMES,
) -> GlobalStart:
    """The coarse global stage: where the local solver should start.

    Robust LM (``loss``, scale from the data; ground residuals, which converge
    from much further than reprojection errors) from each of ``starts``
    (default: ``x0`` and zero) on ``n_frames`` frames spread evenly over the
    session, with every detection whose ray hits the ground at ``x0`` (no
    outlier rule: the loss handles them); the end point with the smallest
    median residual distance wins. Measured basin: docs/calibration.md.
    """
    loss = resolve_loss(loss)
    if loss == "linear":
        loss = ROBUST_LOSS
    k = len(problem.offsets)
    x0 = np.zeros(k) if x0 is None else np.asarray(x0, dtype=float)
    if starts is None:
        starts = np.unique(np.vstack([x0, np.zeros(k)]), axis=0)
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    begin = time.perf_counter()
    rows = np.unique(problem.pose_index_all)
    if len(rows) > n_frames:
        rows = rows[np.round(np.linspace(0, len(rows) - 1, n_frames)).astype(int)]
    subset = problem.with_residual("ground").frame_subset(
        rows, rule=OutlierRule(passes=0), outlier_x=x0
    )
    ends, scores, evaluations = [], [], 0
    for start in starts:
        # (from far away the first steps overshoot: start more damped)
        result = solve(
            subset, "lm", x0=start, loss=loss, xtol=1e-4, max_evaluations=400, damping=0.1
        )
        r = subset.residuals(result.x).reshape(-1, 2)
        ends.append(result.x)
        scores.append(float(np.median(np.sqrt(np.sum(r**2, axis=1)))))
        evaluations += result.evaluations
    ends_arr = np.array(ends)
    scores_arr = np.array(scores)
    return GlobalStart(
        x=ends_arr[int(np.argmin(scores_arr))],
        starts=starts,
        ends=ends_arr,
        scores=scores_arr,
        frames=len(rows),
        detections=subset.n_detections,
        seconds=time.perf_counter() - begin,
        evaluations=evaluations,
    )


def _cma_es(objective: _Objective, x0: np.ndarray, seed: int, max_evaluations: int):  # noqa: ANN202
    from cmaes import CMA

    bound = math.radians(40.0)
    bounds = np.column_stack([np.full(len(x0), -bound), np.full(len(x0), bound)])
    optimizer = CMA(mean=x0.copy(), sigma=math.radians(2.0), bounds=bounds, seed=seed)
    best_x, best_value = x0.copy(), objective(x0)
    generation = 0
    while objective.evaluations < max_evaluations:
        solutions = []
        for _ in range(optimizer.population_size):
            candidate = optimizer.ask()
            value = objective(candidate)
            solutions.append((candidate, value))
            if value < best_value:
                best_x, best_value = candidate.copy(), value
        optimizer.tell(solutions)
        generation += 1
        values = [v for _, v in solutions]
        spread = max(values) - min(values)
        log.debug(
            "cma-es generation %d: best objective %.6g, spread %.3g",
            generation, best_value, spread,
        )  # fmt: skip
        if spread <= 1e-13 * max(best_value, 1e-12) or optimizer.should_stop():
            return best_x, generation, True, "converged (population spread below tolerance)"
    return best_x, generation, False, f"stopped after {objective.evaluations} evaluations"


def _newton_step(jtj: np.ndarray, jtr: np.ndarray) -> np.ndarray | None:
    """The undamped step ``-jtj^-1 jtr``, or None where jtj is not positive definite."""
    try:
        lower = np.linalg.cholesky(jtj)
    except np.linalg.LinAlgError:
        return None
    return -np.linalg.solve(lower.T, np.linalg.solve(lower, jtr))


@dataclass(frozen=True)
class _LMSettings:
    """LM's options: at most ``max_evaluations`` candidate steps; ``tuning`` not None:
    the robust scale is ``tuning`` * the residuals' sigma; ``xtol`` [rad]: a step
    below it converges; ``damping``: the initial damping (relative to the diagonal)."""

    max_evaluations: int
    tuning: float | None = None
    xtol: float = 1e-11
    damping: float = 1e-3


@dataclass(frozen=True)
class _Step:
    """An accepted step (K,), the x it leads to, the residuals (N, 2) and cost there."""

    step: np.ndarray
    x: np.ndarray
    residuals: np.ndarray
    cost: float


class _LevenbergMarquardt:
    """LM with Marquardt's diagonal scaling; robust losses by Newton steps on IRLS.

    ``settings.tuning`` not None: the scale is ``tuning`` * the residuals'
    sigma, re-estimated after every accepted step (a step is accepted when it
    lowers the objective at the current scale). Stops when a step lowers the
    objective by less than 1e-10 of itself or moves no offset by more than
    ``xtol`` [rad]; robust losses: when the scale is stable and the undamped
    Newton step moves no offset by more than ``xtol`` (that step is then taken
    without a new Jacobian), or a step with little damping meets the first
    rule.
    ``residuals``: those at x0 if known (then ``objective.f_scale`` is set for
    them); ``warm_start``: exact curvature from the first step. :meth:`run`
    counts the evaluations of candidate steps; the final scale is left in
    ``objective.f_scale``.
    """

    def __init__(
        self,
        objective: _Objective,
        x0: np.ndarray,
        settings: _LMSettings,
        residuals: np.ndarray | None = None,
        warm_start: bool = False,
    ) -> None:
        self.objective, self.settings = objective, settings
        self.problem, self.loss = objective.problem, objective.loss
        self.x = x0.copy()
        if residuals is None:
            residuals = self.problem.residuals(self.x).reshape(-1, 2)
            if settings.tuning is not None:
                objective.f_scale = settings.tuning * objective.sigma(residuals)
        self.residuals = residuals
        self.cost = objective.value(residuals)
        self.iterations, self.evaluations = 0, 0
        self.damping = settings.damping
        #: the scale changed by less than 5 % in the last step: exact curvature
        self.settled = warm_start
        self.stable = settings.tuning is None

    def run(self) -> _Descent:
        """Iterate until converged or out of evaluations."""
        while self.evaluations < self.settings.max_evaluations:
            jtj, jtr = self._normal_equations()
            self.iterations += 1
            if not (np.all(np.isfinite(jtj)) and np.all(np.isfinite(jtr))):
                return self._end(False, "stopped: non-finite Jacobian")
            if self.loss != "linear" and self.stable:
                # converged when the undamped Newton step is below xtol (a damped step is
                # small also far from the solution, after rejected steps): take it
                newton = _newton_step(jtj, jtr)
                if newton is not None and np.max(np.abs(newton)) <= self.settings.xtol:
                    return self._take_last(newton)
            found = self._damped_step(jtj, jtr)
            if isinstance(found, _Descent):
                return found
            decrease = self.cost - found.cost
            self.x, self.residuals, self.cost = found.x, found.residuals, found.cost
            self._update_damping(jtj, jtr, found.step, decrease)
            log.debug(
                "lm iteration %d: objective %.6g, step %.3g deg, damping %.2g, %d evaluations",
                self.iterations, self.cost, math.degrees(np.max(np.abs(found.step))),
                self.damping, self.evaluations,
            )  # fmt: skip
            self._update_scale()
            if self._converged(found.step, decrease):
                return self._end(True, "converged (cost and step below tolerance)")
        return self._end(False, f"stopped after {self.evaluations} evaluations")

    def _end(self, success: bool, message: str) -> _Descent:
        return _Descent(self.x, self.iterations, self.evaluations, success, message, self.residuals)

    def _normal_equations(self) -> tuple[np.ndarray, np.ndarray]:
        """``J^T W J`` (K, K) and ``J^T W r`` (K,) at x (the residuals at x follow)."""
        if self.loss == "linear":
            jtj, jtr, self.residuals = self.problem.normal_equations(self.x)
            return jtj, jtr
        # Newton on the robust objective: IRLS weights rho' plus the curvature
        # 2 rho'' / s^2 along each residual (IRLS alone converges linearly, at
        # half the error per step on this problem); while the scale still moves,
        # clamped so that no detection's curvature is negative (far from the
        # solution the detections beyond the scale make the matrix indefinite)
        s2 = self.objective.f_scale**2
        squared, mask = self.objective.terms(self.residuals)
        _, first, second = _rho3(squared / s2, self.loss)
        curvature = 2.0 * second / s2
        if not self.settled:
            curvature = np.maximum(curvature, -first / np.maximum(squared, 1e-300))
        if mask is not None:
            first, curvature = first * mask, curvature * mask
        jtj, jtr, self.residuals = self.problem.normal_equations(self.x, first, curvature)
        return jtj, jtr

    def _take_last(self, newton: np.ndarray) -> _Descent:
        """Converged: take the Newton step ``newton`` (K,) if it does not raise the cost."""
        candidate = self.x + newton
        new_residuals = self.problem.residuals(candidate).reshape(-1, 2)
        self.evaluations += 1
        if self.objective.value(new_residuals) <= self.cost:
            self.x, self.residuals = candidate, new_residuals
        return self._end(True, "converged (Newton step below tolerance)")

    def _damped_step(self, jtj: np.ndarray, jtr: np.ndarray) -> _Step | _Descent:
        """The damped step that lowers the cost (raising the damping until one does),
        or the end when none does or the equations are singular."""
        diagonal = np.diag(jtj).copy()
        diagonal[diagonal <= 0] = 1.0
        while True:
            try:
                step = np.linalg.solve(jtj + self.damping * np.diag(diagonal), -jtr)
            except np.linalg.LinAlgError:
                self.damping *= 10.0
                if self.damping > 1e12:
                    return self._end(False, "stopped: singular normal equations")
                continue
            largest = np.max(np.abs(step))
            if largest > MAX_STEP:  # a trust region: far from the solution the model is poor
                step = step * (MAX_STEP / largest)
            candidate = self.x + step
            new_residuals = self.problem.residuals(candidate).reshape(-1, 2)
            new_cost = self.objective.value(new_residuals)
            self.evaluations += 1
            if new_cost < self.cost:
                return _Step(step, candidate, new_residuals, new_cost)
            self.damping *= 4.0
            if self.damping > 1e12 or self.evaluations >= self.settings.max_evaluations:
                return self._end(True, "converged (no step reduces the cost)")

    def _update_damping(
        self, jtj: np.ndarray, jtr: np.ndarray, step: np.ndarray, decrease: float
    ) -> None:
        """Less damping after an accepted step: robust losses by how well the quadratic
        model predicted the ``decrease`` (Nielsen, faster)."""
        if self.loss == "linear":
            self.damping = max(self.damping / 3.0, 1e-12)
            return
        predicted = -(2.0 * jtr @ step + step @ jtj @ step)
        gain = decrease / predicted if predicted > 0 else 0.0
        self.damping = max(self.damping * max(0.1, 1.0 - (2.0 * gain - 1.0) ** 3), 1e-12)

    def _update_scale(self) -> None:
        """A scale from the data: re-estimated at the new x, and the cost at it."""
        tuning = self.settings.tuning
        if tuning is None:
            return
        new_scale = tuning * self.objective.sigma(self.residuals)
        change = abs(new_scale / self.objective.f_scale - 1.0)
        self.stable, self.settled = change < SCALE_TOLERANCE, change < 0.05
        self.objective.f_scale = new_scale
        self.cost = self.objective.value(self.residuals)

    def _converged(self, step: np.ndarray, decrease: float) -> bool:
        """The step or the decrease below tolerance (robust losses: with a stable scale
        and little damping, when the step is nearly the Newton step)."""
        small = decrease <= 1e-10 * self.cost or np.max(np.abs(step)) <= self.settings.xtol
        if self.loss == "linear":
            return bool(small)
        return bool(self.stable and self.damping <= 1e-2 and small)
