"""Solvers for a :class:`~calibrate.problem.CalibrationProblem`.

- ``lm`` (default): Levenberg-Marquardt with the analytic Jacobian, on the
  normal equations the problem assembles frame by frame (robust losses by
  iteratively reweighted least squares).
- ``nelder-mead``: the paper's default, on the sum of squared residuals.
- ``cma-es``: CMA-ES (the ``cmaes`` package), the paper's alternative.

All three minimise the same objective: ``sum_i rho(|r_i|^2 / s^2) s^2`` over
the detections' 2-D residuals r_i (``rho`` the identity for ``loss='linear'``,
which makes it the paper's J for ground residuals; s = ``f_scale``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from calibrate.exceptions import CalibrationError
from calibrate.problem import CalibrationProblem

METHODS = ("lm", "nelder-mead", "cma-es")
LOSSES = ("linear", "soft_l1", "huber", "cauchy")


@dataclass(frozen=True)
class SolverResult:
    """What a solver found; angles [rad], J [m^2], seconds of wall time."""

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


def _rho(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """scipy's robust losses rho(z) and rho'(z)."""
    if loss == "linear":
        return z, np.ones_like(z)
    if loss == "soft_l1":
        root = np.sqrt(1.0 + z)
        return 2.0 * (root - 1.0), 1.0 / root
    if loss == "huber":
        big = z > 1.0
        root = np.sqrt(np.where(big, z, 1.0))
        return np.where(big, 2.0 * root - 1.0, z), np.where(big, 1.0 / root, 1.0)
    if loss == "cauchy":
        return np.log1p(z), 1.0 / (1.0 + z)
    raise CalibrationError(f"loss must be one of {LOSSES}, got {loss!r}")


def robust_sum(residuals: np.ndarray, loss: str, f_scale: float) -> float:
    """``sum_i rho(|r_i|^2 / s^2) s^2`` over (N, 2) (or flattened (2N,)) residuals."""
    z = np.sum(residuals.reshape(-1, 2) ** 2, axis=1) / f_scale**2
    return float(np.sum(_rho(z, loss)[0]) * f_scale**2)


class _Counter:
    def __init__(self, problem: CalibrationProblem, loss: str, f_scale: float) -> None:
        self.problem, self.loss, self.f_scale = problem, loss, f_scale
        self.evaluations = 0

    def __call__(self, x: np.ndarray) -> float:
        self.evaluations += 1
        return robust_sum(self.problem.residuals(x), self.loss, self.f_scale)


def solve(
    problem: CalibrationProblem,
    method: str = "lm",
    *,
    x0: np.ndarray | None = None,
    loss: str = "linear",
    f_scale: float | None = None,
    seed: int = 0,
    max_evaluations: int = 20000,
) -> SolverResult:
    """Minimise the problem's objective from ``x0`` (default zeros) with ``method``.

    ``f_scale``: the robust loss's inlier scale (default 0.05 m for ground
    residuals, 2 px for image residuals).
    """
    if method not in METHODS:
        raise CalibrationError(f"method must be one of {METHODS}, got {method!r}")
    if loss not in LOSSES:
        raise CalibrationError(f"loss must be one of {LOSSES}, got {loss!r}")
    k = len(problem.offsets)
    x0 = np.zeros(k) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape != (k,) or not np.all(np.isfinite(x0)):
        raise CalibrationError(f"x0 must be {k} finite values for {list(problem.offsets)}")
    if f_scale is None:
        f_scale = 0.05 if problem.residual_kind == "ground" else 2.0
    objective = _Counter(problem, loss, f_scale)
    start = time.perf_counter()
    before = objective(x0)
    objective.evaluations = 0
    if method == "lm":
        iterations = evaluations = 0
        start_x = x0
        if problem.residual_kind == "ground" and not problem.ground_points(x0)[1].all():
            # Rays above the horizon at x0: ground errors explode near the horizon and
            # give no gradient past it. Reprojection errors stay bounded there, so
            # they bring x into the basin first.
            image = problem.with_residual("image")
            image_cost = robust_sum(image.residuals(x0), loss, 2.0)
            start_x, iterations, evaluations, _, _ = _levenberg_marquardt(
                image, x0, loss, 2.0, max_evaluations, image_cost
            )
            before_stage = robust_sum(problem.residuals(start_x), loss, f_scale)
        else:
            before_stage = before
        x, more_iterations, more_evaluations, success, message = _levenberg_marquardt(
            problem, start_x, loss, f_scale, max_evaluations, before_stage
        )
        iterations += more_iterations
        evaluations += more_evaluations
    elif method == "nelder-mead":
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
        x, iterations, evaluations = result.x, int(result.nit), objective.evaluations
        success, message = bool(result.success), str(result.message)
    else:
        x, iterations, success, message = _cma_es(objective, x0, seed, max_evaluations)
        evaluations = objective.evaluations
    seconds = time.perf_counter() - start
    return SolverResult(
        method=method,
        x=np.asarray(x, dtype=float),
        offsets=dict(zip(problem.offsets, (float(v) for v in x), strict=True)),
        J_before=problem.cost(x0),
        J_after=problem.cost(x),
        objective_before=before,
        objective_after=robust_sum(problem.residuals(x), loss, f_scale),
        iterations=iterations,
        evaluations=evaluations,
        seconds=seconds,
        success=success,
        message=message,
    )


def _cma_es(objective: _Counter, x0: np.ndarray, seed: int, max_evaluations: int):  # noqa: ANN202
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
        if spread <= 1e-13 * max(best_value, 1e-12) or optimizer.should_stop():
            return best_x, generation, True, "converged (population spread below tolerance)"
    return best_x, generation, False, f"stopped after {objective.evaluations} evaluations"


def _levenberg_marquardt(
    problem: CalibrationProblem,
    x0: np.ndarray,
    loss: str,
    f_scale: float,
    max_evaluations: int,
    cost: float,
):  # noqa: ANN202
    """LM with Marquardt's diagonal scaling; robust losses by IRLS weights rho'(z).

    ``cost`` is the objective at x0. Stops when a step lowers the cost by less
    than 1e-10 of itself or moves no offset by more than 1e-11 rad.
    """
    x = x0.copy()
    residuals = None
    damping, evaluations, iterations = 1e-3, 0, 0
    while evaluations < max_evaluations:
        if loss == "linear":
            jtj, jtr, residuals = problem.normal_equations(x)
        else:
            if residuals is None:
                residuals = problem.residuals(x).reshape(-1, 2)
            z = np.sum(residuals**2, axis=1) / f_scale**2
            jtj, jtr, residuals = problem.normal_equations(x, _rho(z, loss)[1])
        iterations += 1
        if not (np.all(np.isfinite(jtj)) and np.all(np.isfinite(jtr))):
            return x, iterations, evaluations, False, "stopped: non-finite Jacobian"
        diagonal = np.diag(jtj).copy()
        diagonal[diagonal <= 0] = 1.0
        while True:
            try:
                step = np.linalg.solve(jtj + damping * np.diag(diagonal), -jtr)
            except np.linalg.LinAlgError:
                damping *= 10.0
                if damping > 1e12:
                    return x, iterations, evaluations, False, "stopped: singular normal equations"
                continue
            candidate = x + step
            new_residuals = problem.residuals(candidate).reshape(-1, 2)
            new_cost = robust_sum(new_residuals, loss, f_scale)
            evaluations += 1
            if new_cost < cost:
                break
            damping *= 4.0
            if damping > 1e12 or evaluations >= max_evaluations:
                return x, iterations, evaluations, True, "converged (no step reduces the cost)"
        decrease = cost - new_cost
        x, residuals, cost = candidate, new_residuals, new_cost
        damping = max(damping / 3.0, 1e-12)
        if decrease <= 1e-10 * cost or np.max(np.abs(step)) <= 1e-11:
            return x, iterations, evaluations, True, "converged (cost and step below tolerance)"
    return x, iterations, evaluations, False, f"stopped after {evaluations} evaluations"
