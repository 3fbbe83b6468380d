"""How well the data determine the offsets: standard errors, correlations, warnings.

At the solution x* of a least-squares problem with residuals r (2N,) and
Jacobian J (2N, K), the covariance of x* is estimated two ways:

- ``naive``: ``sigma^2 (J^T J)^-1`` with ``sigma^2 = r^T r / (2N - K)``: right
  only when every residual component is independent noise.
- ``frames`` (default): the frame-clustered sandwich
  ``c (J^T J)^-1 (sum_f g_f g_f^T) (J^T J)^-1`` with ``g_f = J_f^T r_f`` summed
  over the detections of frame f and ``c = G/(G-1) (2N-1)/(2N-K)`` (G frames).
  Encoder and IMU errors are per frame, so all detections of a frame err
  together; the naive formula counts them as independent and underestimates
  the spread of x* over noise seeds several times (tests/test_uncertainty.py).

Whether two offsets can be told apart is a property of the data's geometry,
not of its noise, so the warnings use the design matrix: the correlation of
``(J^T J)^-1`` and the singular values of J with unit-norm columns. See
docs/report.md for the thresholds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.problem import IMAGE_MISS_PENALTY_PX, CalibrationProblem

ESTIMATORS = ("frames", "naive")
#: |design correlation| at or above which two offsets "cannot be told apart".
PAIR_CORRELATION_LIMIT = 0.99
#: Smallest singular value of the column-normalised Jacobian below which a
#: combination of offsets is weakly determined (its error inflated > 10x).
WEAK_SINGULAR_VALUE = 0.1
#: Share of the weak direction an offset must carry to be named in a warning.
INVOLVED_SHARE = 0.3


@dataclass(frozen=True)
class OffsetWarning:
    """A plain-language warning about offsets the data cannot separate.

    ``kind``: ``"dead"`` (an offset changes no residual), ``"pair"`` (two
    offsets with |design correlation| >= the limit) or ``"combination"`` (a
    weak direction of several offsets). ``value``: the correlation, or the
    singular value.
    """

    kind: str
    offsets: tuple[str, ...]
    value: float
    message: str
    advice: str


@dataclass(frozen=True)
class Uncertainty:
    """Standard errors and correlations of the offsets at a solution.

    Attributes:
        offsets: (K,) names, the order of every array.
        x: (K,) the solution [rad].
        covariance: (K, K) covariance of x by ``estimator`` [rad^2].
        naive_covariance: (K, K) ``sigma^2 (J^T J)^-1`` [rad^2].
        residual_variance: sigma^2 per residual component ([m^2] or [px^2]).
        design_correlation: (K, K) correlation of ``(J^T J)^-1`` (noise-free geometry).
        singular_values: (K,) descending, of J with unit-norm columns.
        weak_direction: (K,) right singular vector of the smallest one.
        n_residuals: 2N residual components used; n_frames: frames (clusters) with detections.
        warnings: what cannot be told apart, with advice.
    """

    offsets: tuple[str, ...]
    x: np.ndarray
    covariance: np.ndarray
    naive_covariance: np.ndarray
    residual_variance: float
    design_correlation: np.ndarray
    singular_values: np.ndarray
    weak_direction: np.ndarray
    n_residuals: int
    n_frames: int
    estimator: str
    residual_kind: str
    warnings: tuple[OffsetWarning, ...]

    @property
    def standard_errors(self) -> np.ndarray:
        """(K,) standard errors [rad] (inf for offsets the data do not determine)."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    @property
    def naive_standard_errors(self) -> np.ndarray:
        """(K,) standard errors of the naive formula [rad]."""
        return np.sqrt(np.clip(np.diag(self.naive_covariance), 0.0, None))

    @property
    def correlation(self) -> np.ndarray:
        """(K, K) correlation matrix of the estimates (from ``covariance``)."""
        return _correlation(self.covariance)

    @property
    def condition(self) -> float:
        """Condition number of the column-normalised Jacobian."""
        s = self.singular_values
        return float(s[0] / s[-1]) if s[-1] > 0 else math.inf

    def to_mapping(self) -> dict[str, Any]:
        """Plain data for YAML/JSON, angles in degrees."""
        se = np.degrees(self.standard_errors)
        return {
            "estimator": self.estimator,
            "standard_errors_deg": {n: _finite(v) for n, v in zip(self.offsets, se, strict=True)},
            "naive_standard_errors_deg": {
                n: _finite(v)
                for n, v in zip(self.offsets, np.degrees(self.naive_standard_errors), strict=True)
            },
            "correlation": _rows(self.correlation),
            "design_correlation": _rows(self.design_correlation),
            "singular_values": [float(v) for v in self.singular_values],
            "condition": _finite(self.condition),
            "warnings": [
                {
                    "kind": w.kind,
                    "offsets": list(w.offsets),
                    "message": w.message,
                    "advice": w.advice,
                }
                for w in self.warnings
            ],
        }


def _finite(value: float) -> float | str:
    return float(value) if math.isfinite(value) else "inf"


def _rows(matrix: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.nan_to_num(matrix, nan=0.0)]


def _correlation(covariance: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = covariance / np.outer(d, d)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, 1.0)
    return corr


def _used(problem: CalibrationProblem, x: np.ndarray) -> np.ndarray:
    """(N,) inlier detections whose residual is defined at x (no miss penalty)."""
    if problem.residual_kind == "ground":
        return problem.ground_points(x)[1]
    errors = problem.residuals(x).reshape(-1, 2)
    return ~np.any(errors == IMAGE_MISS_PENALTY_PX, axis=1)


def _inverse(information: np.ndarray, norms: np.ndarray) -> np.ndarray:
    """(J^T J)^-1 via the column-scaled matrix; inf where the data give no information."""
    scale = np.where(norms > 0, norms, 1.0)
    scaled = information / np.outer(scale, scale)
    eigenvalues, vectors = np.linalg.eigh(scaled)
    good = eigenvalues > 1e-12 * max(eigenvalues.max(), 1e-300)
    if good.all():
        inverse = (vectors / eigenvalues) @ vectors.T
    else:
        inverse = (vectors[:, good] / eigenvalues[good]) @ vectors[:, good].T
        # offsets touched by a null direction are undetermined
        null = np.abs(vectors[:, ~good]).max(axis=1) > 1e-6
        inverse[null, :] = inverse[:, null] = np.inf
    inverse[norms == 0, :] = inverse[:, norms == 0] = np.inf
    return inverse / np.outer(scale, scale)


def offset_uncertainty(
    problem: CalibrationProblem,
    x: np.ndarray,
    *,
    estimator: str = "frames",
    pair_limit: float = PAIR_CORRELATION_LIMIT,
    weak_singular_value: float = WEAK_SINGULAR_VALUE,
) -> Uncertainty:
    """Standard errors, correlations and observability warnings at the solution ``x`` (K,) [rad].

    ``estimator``: ``"frames"`` (frame-clustered sandwich, default) or
    ``"naive"`` (``sigma^2 (J^T J)^-1``); both covariances are returned either way.
    """
    if estimator not in ESTIMATORS:
        raise CalibrationError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    x = np.asarray(x, dtype=float)
    k = len(problem.offsets)
    if x.shape != (k,) or not np.all(np.isfinite(x)):
        raise CalibrationError(f"x must be {k} finite values for {list(problem.offsets)}")
    used = _used(problem, x)
    if used.sum() * 2 <= k:
        raise CalibrationError(
            f"only {int(used.sum())} detections have a ground point at the solution: "
            f"too few to estimate the uncertainty of {k} offsets"
        )
    jac = problem.jacobian(x).reshape(-1, 2, k)[used]  # (n, 2, K)
    res = problem.residuals(x).reshape(-1, 2)[used]  # (n, 2)
    frames = problem.pose_index[used]
    n_res = 2 * len(res)
    flat_jac = jac.reshape(-1, k)
    information = flat_jac.T @ flat_jac
    norms = np.sqrt(np.diag(information))
    bread = _inverse(information, norms)

    sigma2 = float(np.sum(res**2) / max(n_res - k, 1))
    naive = sigma2 * bread
    # sum over frames of g_f g_f^T, g_f = sum of J_n^T r_n over the frame's detections
    per_detection = np.einsum("nik,ni->nk", jac, res)
    _, cluster = np.unique(frames, return_inverse=True)
    g = np.zeros((cluster.max() + 1, k))
    np.add.at(g, cluster, per_detection)
    n_frames = len(g)
    correction = (n_frames / max(n_frames - 1, 1)) * ((n_res - 1) / max(n_res - k, 1))
    finite = np.isfinite(np.diag(bread))
    sandwich = np.full((k, k), np.inf)
    b = bread[np.ix_(finite, finite)]
    gf = g[:, finite]
    sandwich[np.ix_(finite, finite)] = correction * b @ (gf.T @ gf) @ b
    covariance = sandwich if estimator == "frames" else naive

    scaled = flat_jac / np.where(norms > 0, norms, 1.0)
    _, singular, vt = np.linalg.svd(scaled, full_matrices=False)
    design = _correlation(bread)
    warnings = observability_warnings(
        problem,
        design,
        singular,
        vt[-1],
        norms,
        pair_limit=pair_limit,
        weak_singular_value=weak_singular_value,
    )
    return Uncertainty(
        offsets=problem.offsets,
        x=x.copy(),
        covariance=covariance,
        naive_covariance=naive,
        residual_variance=sigma2,
        design_correlation=design,
        singular_values=singular,
        weak_direction=vt[-1],
        n_residuals=n_res,
        n_frames=n_frames,
        estimator=estimator,
        residual_kind=problem.residual_kind,
        warnings=tuple(warnings),
    )


def _joint_range_deg(problem: CalibrationProblem, joint: str) -> tuple[float, float] | None:
    """(min, max) of a recorded joint over the frames with inlier detections [deg]."""
    dataset = problem.bound.dataset
    column = dataset.frames.joints.get(joint)
    if column is None:
        fixed = problem.bound.robot.config.fixed_joints.get(joint)
        return None if fixed is None else (math.degrees(fixed), math.degrees(fixed))
    rows = np.unique(problem.pose_index)
    values = np.degrees(column[rows]) if len(rows) else np.degrees(column)
    return float(values.min()), float(values.max())


def advice_for(problem: CalibrationProblem, offsets: tuple[str, ...]) -> str:
    """What to record so that ``offsets`` become distinguishable, with this data's neck ranges."""
    config = problem.bound.robot.config
    yaw = _joint_range_deg(problem, config.neck_yaw_joint)
    pitch = _joint_range_deg(problem, config.neck_pitch_joint)
    yaw_text = f" (neck yaw spans {yaw[0]:.0f}..{yaw[1]:.0f} deg here)" if yaw else ""
    pitch_text = f" (neck pitch spans {pitch[0]:.0f}..{pitch[1]:.0f} deg here)" if pitch else ""
    names = set(offsets)
    parts = []
    if {"torso_pitch", "neck_pitch"} <= names:
        parts.append(
            "turn the head left and right at every pitch level, +-60 deg or more"
            f"{yaw_text}: at one neck yaw the neck pitch axis and the torso pitch axis coincide"
        )
    roll_like = {"torso_roll", "neck_roll", "neck_yaw"}
    if len(names & roll_like) >= 2:
        parts.append(
            "look both far (head level) and down near the feet"
            f"{pitch_text}: looking level, camera roll acts like torso roll; looking down, "
            "like neck yaw"
        )
    if not parts:
        parts.append(
            f"record more varied neck poses over the whole carpet{yaw_text}{pitch_text}, "
            "or drop one of these offsets (--offsets)"
        )
    return "; ".join(parts)


def observability_warnings(
    problem: CalibrationProblem,
    design_correlation: np.ndarray,
    singular_values: np.ndarray,
    weak_direction: np.ndarray,
    column_norms: np.ndarray,
    *,
    pair_limit: float = PAIR_CORRELATION_LIMIT,
    weak_singular_value: float = WEAK_SINGULAR_VALUE,
) -> list[OffsetWarning]:
    """Warnings for dead offsets, inseparable pairs and weak combinations (see module doc)."""
    names = problem.offsets
    warnings: list[OffsetWarning] = []
    scale = column_norms.max() if column_norms.size else 0.0
    dead = tuple(n for n, v in zip(names, column_norms, strict=True) if v <= 1e-9 * scale)
    if dead:
        warnings.append(
            OffsetWarning(
                "dead",
                dead,
                0.0,
                f"{', '.join(dead)}: no residual of this data changes with "
                f"{'it' if len(dead) == 1 else 'them'}; the value is arbitrary",
                "remove it from --offsets or record data it affects",
            )
        )
    paired: set[str] = set()
    k = len(names)
    for i in range(k):
        for j in range(i + 1, k):
            rho = design_correlation[i, j]
            if np.isfinite(rho) and abs(rho) >= pair_limit:
                pair = (names[i], names[j])
                paired.update(pair)
                sign = "sum" if rho < 0 else "difference"
                warnings.append(
                    OffsetWarning(
                        "pair",
                        pair,
                        float(rho),
                        f"{pair[0]} and {pair[1]} cannot be told apart by this data "
                        f"(correlation {rho:+.3f}): only their {sign} is determined, each "
                        f"alone is uncertain by {1 / math.sqrt(max(1 - rho * rho, 1e-300)):.0f}x "
                        "more than with the other fixed",
                        advice_for(problem, pair),
                    )
                )
    if len(singular_values) and singular_values[-1] < weak_singular_value:
        share = np.abs(weak_direction)
        involved = tuple(n for n, s in zip(names, share, strict=True) if s >= INVOLVED_SHARE)
        if not set(involved) <= paired or len(involved) > 2:
            combo = " ".join(
                f"{v:+.2f} {n}" for n, v in zip(names, weak_direction, strict=True) if abs(v) >= 0.1
            )
            warnings.append(
                OffsetWarning(
                    "combination",
                    involved,
                    float(singular_values[-1]),
                    f"the combination {combo} is weakly determined (singular value "
                    f"{singular_values[-1]:.3f} < {weak_singular_value:g} of the column-normalised "
                    f"Jacobian): {', '.join(involved)} trade off against each other",
                    advice_for(problem, involved),
                )
            )
    return warnings
