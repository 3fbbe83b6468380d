"""How well the data determine the offsets: standard errors, correlations, warnings.

At the solution x* of the problem's objective ``sum_n s^2 rho(|r_n|^2 / s^2)``
(least squares: ``rho(z) = z``; robust fits: the solver's loss and scale s)
with residuals r_n (2,) and Jacobians J_n (2, K) of the detections n, the
estimating equation is ``sum_n w_n J_n^T r_n = 0`` with the IRLS weights
``w_n = rho'(z_n)``. The covariance of x* is estimated two ways:

- ``naive``: every detection independent:
  ``s_psi^2 A^-1 (sum_n w_n^2 J_n^T J_n) A^-1``, ``s_psi^2 = sum w_n^2 |r_n|^2 /
  sum w_n^2 * 2N / (2N - K)``; for least squares ``sigma^2 (J^T J)^-1``.
- ``frames`` (default): the frame-clustered M-estimator sandwich with a
  small-sample correction that keeps its promise with few frames:

  * bread ``A = sum_n [w_n J_n^T J_n + 2 rho''(z_n) / s^2 J_n^T r_n r_n^T J_n]``
    (the derivative of the estimating equation; ``J^T W J`` when that is not
    positive definite), per frame ``A_f``;
  * the score of frame f, ``g_f = sum over its detections of w_n J_n^T r_n``,
    and its leave-one-frame-out shift ``d_f = (A - A_f)^-1 g_f`` (CR3, the
    jackknife form of the clustered sandwich: the plain ``A^-1 g_f`` is too
    small when single frames carry much of the information);
  * ``V = sum_f d_f d_f^T``;
  * per offset k, the Satterthwaite degrees of freedom ``nu_k`` of ``V_kk``
    under independent detection errors, and the standard error reported as
    ``sqrt(V_kk) * t_nu_k(Phi(3)) / 3``: +-3 s.e. is then a 99.73 % interval
    under the t distribution with nu_k degrees of freedom.

  Encoder and IMU errors are per frame, so all detections of a frame err
  together (with several cameras, the clusters are robot states: the frames
  that share a stamp); the naive formula counts them as independent and underestimates
  the spread of x* over noise seeds several times (tests/calibrate/assess/test_uncertainty.py).
  When the orientation comes from imu.csv through the EKF (``orientation:
  imu``) its roll/pitch error is correlated over about a second
  (autocorrelation 0.4 at 1 s, below 0.1 at 2 s), so the clusters are time
  blocks of :data:`EKF_BLOCK_SECONDS` of consecutive robot states
  (:func:`cluster_labels`); robot-state clusters gave spread / s.e. up to
  1.35 there, 2-s blocks 0.93-1.16 (kidsize, OP3; tools/se_honesty.py,
  docs/report.md).
  With 40 frames the plain clustered sandwich covers the truth (every offset
  within 3 s.e.) in 84-90 % of seeds; with CR3 and the t factor in 96-98 %
  (tests/calibrate/assess/test_short_sessions.py, docs/report.md).

:meth:`Uncertainty.frames_needed` says how many frames of the same sweep
would bring every offset's 3 s.e. below 0.02 deg.

Which detections: :func:`reported_uncertainty` (what calibrate reports) takes
a robust fit's standard errors over every detection with a ground point,
the detections calibrate's default robust fit uses (calibrate/pipeline.py), so
the estimate and its s.e. belong together. Over the outlier rule's inliers
they would be too small: the rule cuts each marker's cluster at 2 radial
s.d. of what it keeps, so the kept residuals are tighter than the errors
that move x* (1.1-1.4x, tools/se_honesty.py, docs/report.md). A robust fit
on the rule's inliers (``rule_in_fit``) gets the same s.e. over every
detection, though it scatters 5-10 % more than they say. A least-squares
fit (``--loss linear``, ``--paper``) has no protection against far
detections: its s.e. stay over the inliers, and are as small as that makes them.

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
from scipy import stats

from calibrate.exceptions import CalibrationError
from calibrate.solve import solvers
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.problem import (
    IMAGE_MISS_PENALTY_PX,
    PAIR_CORRELATION_LIMIT,
    WEAK_SINGULAR_VALUE,
    Problem,
)
from robot_description.plumbing.values import yaml_number

ESTIMATORS = ("frames", "naive")
#: Share of the weak direction an offset must carry to be named in a warning.
INVOLVED_SHARE = 0.3
#: The reported s.e. makes +-COVERAGE_SIGMAS s.e. a Phi(COVERAGE_SIGMAS) interval.
COVERAGE_SIGMAS = 3.0
#: Time block [s] of the clusters when the orientation comes from the EKF (see
#: :func:`resolve_block_seconds`; docs/report.md has the measurement).
EKF_BLOCK_SECONDS = 2.0
#: Accuracy aimed at by :meth:`Uncertainty.frames_needed`: TARGET_SIGMAS s.e. <= TARGET_DEG.
TARGET_DEG = 0.02
TARGET_SIGMAS = 3.0
#: Below this many clusters the sandwich's standard errors are themselves too uncertain to
#: trust (the t factor of one or two degrees of freedom), and the summary says so.
MIN_CLUSTERS = 10


def default_scale(residual_kind: str) -> float:
    """The solvers' default robust scale: 0.05 m for ground residuals, 2 px for image ones."""
    return 0.05 if residual_kind == "ground" else 2.0


def loss_derivatives(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """rho'(z) (the IRLS weights) and rho''(z) of a solver loss (``calibrate.solve.solvers.LOSSES``).

    rho'' by central differences of rho' (exact 0 for ``linear``), so every loss
    the solver knows works here.
    """
    if loss == "auto":
        loss = solvers.resolve_loss(loss)
    if loss not in solvers.LOSSES:
        raise CalibrationError(f"loss must be one of {solvers.LOSSES}, got {loss!r}")
    rho = solvers._rho  # noqa: SLF001 - the solvers' own losses, so the weights are theirs
    w = rho(z, loss)[1]
    if loss == "linear":
        return w, np.zeros_like(z)
    h = 1e-4 * np.maximum(z, 1.0)
    lo = np.maximum(z - h, 0.0)
    second = (rho(z + h, loss)[1] - rho(lo, loss)[1]) / (z + h - lo)
    return w, second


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
class FramesNeeded:
    """How many frames of the same sweep would bring every offset to the target accuracy.

    Rule (docs/report.md): at fixed geometry the s.e. without the small-sample
    factor scales as ``1/sqrt(frames)`` and the degrees of freedom grow in
    proportion to the frames; ``frames`` is the smallest count at which every
    offset's ``sigmas`` x reported s.e. would be <= ``target`` (solved per
    offset by fixed-point iteration).

    Attributes:
        offset: the offset with the largest s.e.; standard_error: its s.e. [rad].
        target: [rad]; sigmas: how many s.e. must fit in the target.
        n_frames: frames recorded now; frames: frames needed in all (None:
            an offset is not determined by this sweep at all).
    """

    offset: str
    standard_error: float
    target: float
    sigmas: float
    n_frames: int
    frames: int | None
    #: the sandwich's clusters and their time block [s] (0: robot states)
    clusters: int = MIN_CLUSTERS
    block_seconds: float = 0.0

    @property
    def met(self) -> bool:
        return self.frames is not None and self.frames <= self.n_frames

    @property
    def more(self) -> int | None:
        """Frames to add (0 when the target is met; None when more frames cannot help)."""
        return None if self.frames is None else max(0, self.frames - self.n_frames)

    @property
    def message(self) -> str:
        """One line: the largest s.e. and how many more frames would be needed."""
        target = f"{math.degrees(self.target):g} deg ({self.sigmas:g} s.e.)"
        if self.frames is None:
            return (
                f"standard errors: {self.offset} is not determined by this data; more frames "
                "of the same sweep will not help (see the warnings)"
            )
        head = (
            f"standard errors: {self.offset} {math.degrees(self.standard_error):.3f} deg "
            "is the largest"
        )
        if self.met:
            return f"{head}; every offset is within {target}{self._few_clusters}"
        return (
            f"{head}; about {_round_up(self.more)} more frames (same sweep, {self.n_frames} now) "
            f"would bring every offset below {target}{self._few_clusters}"
        )

    @property
    def _few_clusters(self) -> str:
        """The caveat of a sandwich over fewer than MIN_CLUSTERS clusters ('' otherwise)."""
        if self.clusters >= MIN_CLUSTERS:
            return ""
        what = (
            f"time blocks of {self.block_seconds:g} s (the EKF's orientation errors are "
            "correlated over seconds)"
            if self.block_seconds > 0
            else "robot states"
        )
        record = (
            f"{MIN_CLUSTERS * self.block_seconds:g} s" if self.block_seconds > 0
            else f"{MIN_CLUSTERS} robot states"
        )  # fmt: skip
        return (
            f"; but these standard errors rest on only {self.clusters} {what}, so they are "
            f"themselves uncertain several times over: record at least {record}"
        )

    def to_mapping(self) -> dict[str, Any]:
        return {
            "largest_offset": self.offset,
            "largest_standard_error_deg": yaml_number(math.degrees(self.standard_error)),
            "target_deg": math.degrees(self.target),
            "target_sigmas": self.sigmas,
            "frames_now": self.n_frames,
            "frames_needed": self.frames,
            "more_frames": self.more,
            "message": self.message,
        }


def _round_up(n: int | None) -> int:
    """``n`` rounded up to two significant digits (an estimate, not a count)."""
    if not n:
        return 0
    step = 10 ** max(0, len(str(int(n))) - 2)
    return int(math.ceil(n / step) * step)


@dataclass(frozen=True)
class Uncertainty:
    """Standard errors and correlations of the offsets at a solution.

    Attributes:
        offsets: (K,) names, the order of every array.
        x: (K,) the solution [rad].
        covariance: (K, K) covariance of x by ``estimator`` [rad^2] (for
            ``frames`` with the small-sample factor: its diagonal gives the
            reported s.e.).
        sandwich_covariance: (K, K) the clustered (CR3) sandwich without the
            t factor [rad^2]; it scales as 1/frames.
        degrees_of_freedom: (K,) Satterthwaite degrees of freedom of each variance.
        naive_covariance: (K, K) every detection independent [rad^2].
        residual_variance: sigma^2 per residual component ([m^2] or [px^2]).
        design_correlation: (K, K) correlation of ``(J^T J)^-1`` (noise-free geometry).
        singular_values: (K,) descending, of J with unit-norm columns.
        weak_direction: (K,) right singular vector of the smallest one.
        n_residuals: 2N residual components used; n_frames: frames (clusters)
            with detections; n_frames_recorded: frames in the dataset.
        loss, scale: the objective's loss and scale s ([m] or [px]).
        downweighted: detections with IRLS weight < 0.5.
        block_seconds: the clusters' time block [s] (0: robot states).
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
    sandwich_covariance: np.ndarray | None = None
    degrees_of_freedom: np.ndarray | None = None
    n_frames_recorded: int = 0
    loss: str = "linear"
    scale: float = 0.0
    downweighted: int = 0
    block_seconds: float = 0.0

    @property
    def standard_errors(self) -> np.ndarray:
        """(K,) standard errors [rad] (inf for offsets the data do not determine)."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    @property
    def naive_standard_errors(self) -> np.ndarray:
        """(K,) standard errors of the naive formula [rad]."""
        return np.sqrt(np.clip(np.diag(self.naive_covariance), 0.0, None))

    @property
    def sandwich_standard_errors(self) -> np.ndarray:
        """(K,) s.e. of the clustered sandwich without the small-sample t factor [rad]."""
        cov = self.covariance if self.sandwich_covariance is None else self.sandwich_covariance
        return np.sqrt(np.clip(np.diag(cov), 0.0, None))

    @property
    def correlation(self) -> np.ndarray:
        """(K, K) correlation matrix of the estimates (from ``covariance``)."""
        return _correlation(self.covariance)

    @property
    def condition(self) -> float:
        """Condition number of the column-normalised Jacobian."""
        s = self.singular_values
        return float(s[0] / s[-1]) if s[-1] > 0 else math.inf

    def frames_needed(
        self, target_deg: float = TARGET_DEG, sigmas: float = TARGET_SIGMAS
    ) -> FramesNeeded:
        """Frames of the same sweep for ``sigmas`` s.e. <= ``target_deg`` on every offset.

        See :class:`FramesNeeded` for the rule.
        """
        if not target_deg > 0 or not sigmas > 0:
            raise CalibrationError(
                f"frames needed: target and sigmas must be > 0, got {target_deg}, {sigmas}"
            )
        se = self.standard_errors
        worst = int(np.argmax(np.where(np.isfinite(se), se, np.inf)))
        n = self.n_frames_recorded or self.n_frames
        target = math.radians(target_deg)
        few = {"clusters": self.n_frames, "block_seconds": self.block_seconds}
        if not np.all(np.isfinite(se)):
            return FramesNeeded(
                self.offsets[worst], float(se[worst]), target, sigmas, n, None, **few
            )
        base = self.sandwich_standard_errors
        dof = (
            np.full(len(se), math.inf)
            if self.degrees_of_freedom is None or self.estimator != "frames"
            else self.degrees_of_freedom
        )
        if self.estimator != "frames":
            base = se
        needed = n
        for k in range(len(se)):
            if sigmas * se[k] <= target:
                continue
            frames = float(n)
            for _ in range(50):  # the t factor shrinks as the frames (and dof) grow
                factor = _t_factor(dof[k] * frames / n)
                new = n * (sigmas * factor * base[k] / target) ** 2
                if abs(new - frames) < 0.5:
                    frames = new
                    break
                frames = new
            needed = max(needed, int(math.ceil(frames)), n + 1)
        return FramesNeeded(self.offsets[worst], float(se[worst]), target, sigmas, n, needed, **few)

    def to_mapping(self) -> dict[str, Any]:
        """Plain data for YAML/JSON, angles in degrees."""
        se = np.degrees(self.standard_errors)
        out: dict[str, Any] = {
            "estimator": self.estimator,
            "cluster_block_s": self.block_seconds,
            "loss": self.loss,
            "standard_errors_deg": {
                n: yaml_number(v) for n, v in zip(self.offsets, se, strict=True)
            },
            "naive_standard_errors_deg": {
                n: yaml_number(v)
                for n, v in zip(self.offsets, np.degrees(self.naive_standard_errors), strict=True)
            },
        }
        if self.degrees_of_freedom is not None:
            out["degrees_of_freedom"] = {
                n: yaml_number(v)
                for n, v in zip(self.offsets, self.degrees_of_freedom, strict=True)
            }
        out.update(
            {
                "correlation": _rows(self.correlation),
                "design_correlation": _rows(self.design_correlation),
                "singular_values": [float(v) for v in self.singular_values],
                "condition": yaml_number(self.condition),
                "frames_needed": self.frames_needed().to_mapping(),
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
        )
        return out


def _t_factor(dof: float) -> float:
    """``t_dof(Phi(3)) / 3``: how much wider a t interval with ``dof`` is than the normal one."""
    if not dof > 0:
        return math.inf
    if not math.isfinite(dof) or dof > 1e6:
        return 1.0
    q = stats.norm.cdf(COVERAGE_SIGMAS)
    return float(stats.t.ppf(q, dof) / COVERAGE_SIGMAS)


def covariance_deg2(
    names: tuple[str, ...], covariance: np.ndarray, keep: set[str] | None = None
) -> dict[str, dict[str, Any]]:
    """calibration.yaml's ``covariance_deg2``: {offset: {offset: covariance [deg^2]}} of
    the parameters ``names`` (covariance (K, K) [rad^2] in that order), those in
    ``keep`` only (default all); an undetermined one is 'inf' on its diagonal."""
    scale = (180.0 / math.pi) ** 2
    chosen = [i for i, n in enumerate(names) if keep is None or n in keep]
    return {
        names[i]: {names[j]: yaml_number(float(covariance[i, j]) * scale) for j in chosen}
        for i in chosen
    }


def _rows(matrix: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.nan_to_num(matrix, nan=0.0)]


def _correlation(covariance: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = covariance / np.outer(d, d)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, 1.0)
    return corr


def _used(problem: Problem, x: np.ndarray) -> np.ndarray:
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


def _positive_definite(matrix: np.ndarray) -> bool:
    d = np.sqrt(np.abs(np.diag(matrix)))
    if not np.all(d > 0):
        return False
    eigenvalues = np.linalg.eigvalsh(matrix / np.outer(d, d))
    return bool(eigenvalues[0] > 1e-10 * eigenvalues[-1])


def resolve_block_seconds(problem: Problem, block_seconds: float | None) -> float:
    """The clusters' time block [s]: ``block_seconds``, or by default
    :data:`EKF_BLOCK_SECONDS` when the orientation comes from imu.csv through
    the EKF (its errors are correlated over seconds) and 0 (one robot state
    per cluster) otherwise."""
    if block_seconds is None:
        orientation = problem.bound.dataset.orientation
        return EKF_BLOCK_SECONDS if orientation == "imu" else 0.0
    if not (math.isfinite(block_seconds) and block_seconds >= 0):
        raise CalibrationError(f"block_seconds must be >= 0 and finite, got {block_seconds}")
    return float(block_seconds)


def cluster_labels(problem: Problem, block_seconds: float) -> np.ndarray:
    """(N,) the cluster of each inlier detection of ``problem``.

    ``block_seconds`` 0: its robot state (the frame; with several cameras, the
    frames that share a stamp). Otherwise the time block of that length its
    frame's stamp falls in (blocks counted from the first stamp): every state
    of a block errs together.
    """
    state = problem.state
    if block_seconds <= 0:
        return problem.pose_index if state is None else state
    stamps = np.asarray(problem.bound.dataset.frames.stamps, dtype=float)[problem.pose_index]
    return np.floor((stamps - stamps.min()) / block_seconds).astype(int)


def offset_uncertainty(
    problem: Problem,
    x: np.ndarray,
    *,
    estimator: str = "frames",
    loss: str = "linear",
    scale: float | None = None,
    pair_limit: float = PAIR_CORRELATION_LIMIT,
    weak_singular_value: float = WEAK_SINGULAR_VALUE,
    block_seconds: float | None = None,
) -> Uncertainty:
    """Standard errors, correlations and observability warnings at the solution ``x`` (K,) [rad].

    ``loss`` and ``scale`` (default :func:`default_scale`): the objective the
    solver minimised (its IRLS weights enter the sandwich). ``estimator``:
    ``"frames"`` (frame-clustered CR3 sandwich with the small-sample t factor,
    default) or ``"naive"``; both covariances are returned either way.
    """
    x, scale = _checked_solution(problem, x, estimator, scale)
    k = len(problem.offsets)
    used = _used(problem, x)
    if used.sum() * 2 <= k:
        raise CalibrationError(
            f"only {int(used.sum())} detections have a ground point at the solution: "
            f"too few to estimate the uncertainty of {k} offsets"
        )
    jac = problem.jacobian(x).reshape(-1, 2, k)[used]  # (n, 2, K)
    res = problem.residuals(x).reshape(-1, 2)[used]  # (n, 2)
    block = resolve_block_seconds(problem, block_seconds)
    _, cluster = np.unique(cluster_labels(problem, block)[used], return_inverse=True)
    w, w2 = loss_derivatives(np.sum(res**2, axis=1) / scale**2, loss)
    design = _design(jac.reshape(-1, k))
    spread = _covariances(jac, res, w, w2, scale, cluster, design.bread)
    warnings = observability_warnings(
        problem,
        design.correlation,
        design.singular_values,
        design.weak_direction,
        design.column_norms,
        pair_limit=pair_limit,
        weak_singular_value=weak_singular_value,
    )
    return Uncertainty(
        offsets=problem.offsets,
        x=x.copy(),
        covariance=spread.reported if estimator == "frames" else spread.naive,
        naive_covariance=spread.naive,
        residual_variance=spread.residual_variance,
        design_correlation=design.correlation,
        singular_values=design.singular_values,
        weak_direction=design.weak_direction,
        n_residuals=2 * len(res),
        n_frames=spread.n_clusters,
        estimator=estimator,
        residual_kind=problem.residual_kind,
        warnings=tuple(warnings),
        sandwich_covariance=spread.sandwich,
        degrees_of_freedom=spread.degrees_of_freedom,
        n_frames_recorded=len(problem.bound.dataset.frames),
        loss=loss,
        scale=scale,
        downweighted=int(np.sum(w < 0.5)),
        block_seconds=block,
    )


def _checked_solution(
    problem: Problem, x: np.ndarray, estimator: str, scale: float | None
) -> tuple[np.ndarray, float]:
    """x (K,) as floats and the loss scale (default :func:`default_scale`); raises on a
    bad estimator, x or scale."""
    if estimator not in ESTIMATORS:
        raise CalibrationError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    x = np.asarray(x, dtype=float)
    k = len(problem.offsets)
    if x.shape != (k,) or not np.all(np.isfinite(x)):
        raise CalibrationError(f"x must be {k} finite values for {list(problem.offsets)}")
    scale = default_scale(problem.residual_kind) if scale is None else float(scale)
    if not scale > 0:
        raise CalibrationError(f"scale must be > 0, got {scale}")
    return x, scale


@dataclass(frozen=True)
class _Design:
    """The data's geometry, noise aside: of the flattened Jacobian J (2n, K), the
    ``column_norms`` (K,), ``bread`` = (J^T J)^-1 (K, K) (inf where undetermined), its
    ``correlation`` (K, K), and the ``singular_values`` (K,) of J with unit-norm
    columns with the right singular vector of the smallest (``weak_direction``)."""

    column_norms: np.ndarray
    bread: np.ndarray
    correlation: np.ndarray
    singular_values: np.ndarray
    weak_direction: np.ndarray


def _design(flat_jac: np.ndarray) -> _Design:
    information = flat_jac.T @ flat_jac
    norms = np.sqrt(np.diag(information))
    bread = _inverse(information, norms)
    scaled = flat_jac / np.where(norms > 0, norms, 1.0)
    _, singular, vt = np.linalg.svd(scaled, full_matrices=False)
    return _Design(norms, bread, _correlation(bread), singular, vt[-1])


@dataclass(frozen=True)
class _Covariances:
    """The covariances of x [rad^2] (K, K): ``naive`` (detections independent),
    ``sandwich`` (clustered CR3), ``reported`` (the sandwich with the t factor);
    the Satterthwaite ``degrees_of_freedom`` (K,), the ``residual_variance`` sigma^2
    per residual component and the number of clusters."""

    naive: np.ndarray
    sandwich: np.ndarray
    reported: np.ndarray
    degrees_of_freedom: np.ndarray
    residual_variance: float
    n_clusters: int


def _covariances(
    jac: np.ndarray,
    res: np.ndarray,
    w: np.ndarray,
    w2: np.ndarray,
    scale: float,
    cluster: np.ndarray,
    design_bread: np.ndarray,
) -> _Covariances:
    """The covariances of x from the used detections' Jacobians ``jac`` (n, 2, K),
    residuals ``res`` (n, 2), loss weights ``w``, ``w2`` (n,) at ``scale`` and clusters
    ``cluster`` (n,) 0..F-1 (module docstring); offsets the data or the design leave
    undetermined (``design_bread`` (K, K) inf on its diagonal) get inf."""
    k = jac.shape[-1]
    n_clusters = int(cluster.max()) + 1
    bread_f, g = _cluster_terms(jac, res, w, w2, scale, cluster, n_clusters)
    squared_f = np.zeros((n_clusters, k, k))  # per frame w^2 J^T J
    np.add.at(squared_f, cluster, np.einsum("n,nik,nil->nkl", w**2, jac, jac))
    bread_total = bread_f.sum(axis=0)
    bread = _inverse(bread_total, np.sqrt(np.abs(np.diag(bread_total))))
    finite = np.isfinite(np.diag(bread)) & np.isfinite(np.diag(design_bread))

    # naive: detections independent
    n_res = 2 * len(res)
    psi2 = float(np.sum(w**2 * np.sum(res**2, axis=1)))
    sigma2 = psi2 / max(2.0 * float(np.sum(w**2)), 1e-300) * n_res / max(n_res - k, 1)
    naive = np.full((k, k), np.inf)
    sandwich = np.full((k, k), np.inf)
    dof = np.full(k, math.nan)
    ix = np.ix_(finite, finite)
    if finite.any():
        b = bread[ix]
        naive[ix] = sigma2 * b @ squared_f.sum(axis=0)[ix] @ b
        sandwich[ix], dof[finite] = _cr3(bread_total[ix], bread_f, g, squared_f, b, finite)
    factor = np.array([_t_factor(v) if np.isfinite(v) else 1.0 for v in dof])
    reported = sandwich.copy()
    reported[ix] = sandwich[ix] * np.outer(factor[finite], factor[finite])
    return _Covariances(naive, sandwich, reported, dof, sigma2, n_clusters)


def _cr3(
    bread_total: np.ndarray,
    bread_f: np.ndarray,
    g: np.ndarray,
    squared_f: np.ndarray,
    bread: np.ndarray,
    finite: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The CR3 sandwich (k', k') over the ``finite`` (K,) offsets and its Satterthwaite
    degrees of freedom (k',): the leave-one-cluster-out shifts ``d_f = (A - A_f)^-1
    g_f`` from the bread ``bread_total`` A (k', k'), the clusters' breads ``bread_f``
    (F, K, K), scores ``g`` (F, K) and ``w^2 J^T J`` ``squared_f`` (F, K, K); ``bread``
    (k', k') = A^-1 where A - A_f is not positive definite."""
    ix = np.ix_(finite, finite)
    n_clusters = len(bread_f)
    shifts = np.empty((n_clusters, int(finite.sum())))
    working = np.empty_like(shifts)
    for f in range(n_clusters):
        rest = bread_total - bread_f[f][ix]
        try:
            inv = np.linalg.inv(rest) if _positive_definite(rest) else bread
        except np.linalg.LinAlgError:
            inv = bread
        shifts[f] = inv @ g[f][finite]
        working[f] = np.einsum("kl,lm,km->k", inv, squared_f[f][ix], inv)
    total = working.sum(axis=0)
    squares = np.sum(working**2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = np.clip(
            np.where(squares > 0, total**2 / squares, n_clusters - 1),
            1.0,
            max(n_clusters - 1, 1),
        )
    return shifts.T @ shifts, dof


def _cluster_terms(
    jac: np.ndarray,
    res: np.ndarray,
    w: np.ndarray,
    w2: np.ndarray,
    scale: float,
    cluster: np.ndarray,
    n_clusters: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Per cluster the bread A_f (F, K, K) (the IRLS part and the rho'' part) and the
    score g_f (F, K) of the detections' Jacobians ``jac`` (N, 2, K), residuals ``res``
    (N, 2) and loss weights ``w``, ``w2`` (N,)."""
    k = jac.shape[-1]
    jr = np.einsum("nik,ni->nk", jac, res)  # J_n^T r_n
    irls_f = np.zeros((n_clusters, k, k))
    np.add.at(irls_f, cluster, np.einsum("n,nik,nil->nkl", w, jac, jac))
    curvature_f = np.zeros((n_clusters, k, k))
    if np.any(w2):
        np.add.at(curvature_f, cluster, np.einsum("n,nk,nl->nkl", 2.0 * w2 / scale**2, jr, jr))
    bread_f = irls_f + curvature_f
    if not _positive_definite(bread_f.sum(axis=0)):
        bread_f = irls_f  # far outliers can make the exact Hessian indefinite: J^T W J
    g = np.zeros((n_clusters, k))
    np.add.at(g, cluster, w[:, None] * jr)
    return bread_f, g


def _influence(
    problem: Problem,
    x: np.ndarray,
    loss: str,
    scale: float,
    used: np.ndarray,
    cluster: np.ndarray,
    n_clusters: int,
) -> np.ndarray:
    """(F, K) per cluster the shift ``A^-1 g_f`` of the fit at x (``loss``, ``scale``) over
    the detections ``used`` (the plain clustered sandwich's terms)."""
    k = len(problem.offsets)
    jac = problem.jacobian(x).reshape(-1, 2, k)
    res = problem.residuals(x).reshape(-1, 2)
    w, w2 = loss_derivatives(np.sum(res**2, axis=1) / scale**2, loss)
    w, w2 = np.where(used, w, 0.0), np.where(used, w2, 0.0)
    bread_f, g = _cluster_terms(jac, res, w, w2, scale, cluster, n_clusters)
    bread = bread_f.sum(axis=0)
    return g @ _inverse(bread, np.sqrt(np.abs(np.diag(bread))))


def difference_standard_errors(
    problem: Problem,
    x_a: np.ndarray,
    x_b: np.ndarray,
    *,
    loss_a: str = "linear",
    loss_b: str = "cauchy",
    scale_a: float | None = None,
    scale_b: float | None = None,
    used_a: np.ndarray | None = None,
) -> np.ndarray:
    """(K,) standard errors of ``x_a - x_b``: two fits of the same detections (``x_a`` with
    ``loss_a`` over ``used_a`` (N,) bool, default all; ``x_b`` with ``loss_b``), as the
    frame-clustered sandwich of the pair (the Hausman comparison): per cluster the
    difference of the two fits' shifts ``A_a^-1 g_a,f - A_b^-1 g_b,f``, summed in
    outer product, times F / (F - 1).

    Why: on heavy-tailed residuals (a field's far line points: pixel noise grows with
    range squared on the ground) least squares scatters more than the robust fit, and
    their difference by several of the robust fit's s.e. on clean data; this is the
    difference's own spread.
    """
    block = resolve_block_seconds(problem, None)
    _, cluster = np.unique(cluster_labels(problem, block), return_inverse=True)
    n = len(cluster)
    used_a = np.ones(n, bool) if used_a is None else np.asarray(used_a, bool)
    n_clusters = int(cluster.max()) + 1
    default = default_scale(problem.residual_kind)
    shifts = _influence(
        problem, x_a, loss_a, default if scale_a is None else scale_a, used_a, cluster, n_clusters
    ) - _influence(
        problem, x_b, loss_b, default if scale_b is None else scale_b, np.ones(n, bool), cluster,
        n_clusters,
    )  # fmt: skip
    variance = np.sum(shifts**2, axis=0) * n_clusters / max(n_clusters - 1, 1)
    return np.sqrt(variance)


def untrimmed(problem: Problem, x: np.ndarray) -> Problem:
    """``problem`` with every detection that has a ground point at ``x`` (no outlier rule)."""
    return problem.with_outliers_at(x, OutlierRule(passes=0))


def reported_uncertainty(
    problem: Problem,
    x: np.ndarray,
    *,
    loss: str,
    scale: float | None,
    block_seconds: float | None = None,
) -> Uncertainty:
    """:func:`offset_uncertainty` as calibrate reports it (see the module docstring):
    a robust ``loss`` over every detection with a ground point at ``x`` (the
    trimmed clusters of the outlier rule understate the errors), least squares
    over ``problem``'s inliers."""
    if loss != "linear" and problem.n_removed:
        problem = untrimmed(problem, x)
    return offset_uncertainty(problem, x, loss=loss, scale=scale, block_seconds=block_seconds)


def _joint_range_deg(problem: Problem, joint: str) -> tuple[float, float] | None:
    """(min, max) of a recorded joint over the frames with inlier detections [deg]."""
    joints = problem.bound.joints
    column = (problem.bound.dataset.frames.joints if joints is None else joints).get(joint)
    if column is None:
        fixed = problem.bound.robot.config.fixed_joints.get(joint)
        return None if fixed is None else (math.degrees(fixed), math.degrees(fixed))
    rows = np.unique(problem.pose_index)
    values = np.degrees(column[rows]) if len(rows) else np.degrees(column)
    return float(values.min()), float(values.max())


def advice_for(problem: Problem, offsets: tuple[str, ...]) -> str:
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
    problem: Problem,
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


@dataclass(frozen=True)
class ScoreTest:
    """The score (Lagrange multiplier) test of parameters fixed at zero, at a fit of the
    others: ``statistic`` (chi-square with ``len(new)`` dof under zero), the one-step
    ``estimate`` of the parameters [x units] and its clustered ``standard_errors``, and
    the data's geometry with them (``design_correlation`` (K, K), ``singular_values``
    (K,), ``weak_direction`` (K,): as :class:`Uncertainty`'s)."""

    statistic: float
    estimate: np.ndarray
    standard_errors: np.ndarray
    design_correlation: np.ndarray
    singular_values: np.ndarray
    weak_direction: np.ndarray


def score_test(
    problem: Problem,
    x: np.ndarray,
    new: list[int],
    *,
    loss: str,
    scale: float | None,
    block_seconds: float | None = None,
) -> ScoreTest:
    """Do the parameters ``new`` (indices into x, zero in ``x``) of ``problem`` move the
    robust objective at ``x`` (the fit of the others) by more than noise? No refit: the
    efficient score ``U = sum_i s_i`` with ``s_i = g_i,new - H_new,old H_old^-1 g_i,old``
    (``g_i`` a detection's gradient of the robust objective, ``H`` its Gauss-Newton
    Hessian with the loss's curvature), its
    variance clustered as the reported covariance is (by robot state or time block),
    ``statistic = U^T V^-1 U``; one-step estimate ``H_s^-1 U`` with ``H_s`` the Schur
    complement. Asymptotically the Wald test of the refit: a cheap screen before it."""
    x = np.asarray(x, dtype=float)
    if loss != "linear" and problem.n_removed:
        problem = untrimmed(problem, x)
    scale = default_scale(problem.residual_kind) if scale is None else float(scale)
    k = len(problem.offsets)
    used = _used(problem, x)
    jac = problem.jacobian(x).reshape(-1, 2, k)[used]  # (n, 2, K)
    res = problem.residuals(x).reshape(-1, 2)[used]  # (n, 2)
    block = resolve_block_seconds(problem, block_seconds)
    _, cluster = np.unique(cluster_labels(problem, block)[used], return_inverse=True)
    w, w2 = loss_derivatives(np.sum(res**2, axis=1) / scale**2, loss)
    design = _design(jac.reshape(-1, k))
    old = [i for i in range(k) if i not in new]
    jr = np.einsum("nik,ni->nk", jac, res)
    gradient = w[:, None] * jr  # (n, K): each detection's score
    # the robust objective's Gauss-Newton Hessian with the loss's curvature (rho'')
    hessian = np.einsum("n,nik,nil->kl", w, jac, jac) + (2.0 / scale**2) * np.einsum(
        "n,nk,nl->kl", w2, jr, jr
    )
    projection = np.linalg.solve(hessian[np.ix_(old, old)], hessian[np.ix_(old, new)])  # (Ko, k)
    efficient = gradient[:, new] - gradient[:, old] @ projection  # (n, k)
    per_cluster = np.zeros((int(cluster.max()) + 1, len(new)))
    np.add.at(per_cluster, cluster, efficient)
    g = len(per_cluster)
    variance = per_cluster.T @ per_cluster * g / max(g - 1, 1)
    total = per_cluster.sum(axis=0)
    schur = hessian[np.ix_(new, new)] - hessian[np.ix_(new, old)] @ projection
    try:
        statistic = float(total @ np.linalg.solve(variance, total))
        inverse = np.linalg.inv(schur)
    except np.linalg.LinAlgError:
        statistic, inverse = math.inf, np.full((len(new), len(new)), np.inf)
    # the objective is sum rho(r^2 / s^2) s^2 / 2: the step is -H^-1 grad, grad = J^T w r
    estimate = -inverse @ total
    spread = np.sqrt(np.abs(np.diag(inverse @ variance @ inverse)))
    return ScoreTest(
        statistic, estimate, spread, design.correlation, design.singular_values,
        design.weak_direction,
    )  # fmt: skip
