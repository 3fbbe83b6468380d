"""Is the calibration good? Held-out error, error by distance and bearing, misplaced markers.

- Held-out validation (:func:`held_out_validation`): a share of the markers
  (or of the neck poses) is left out of the fit; their ground error before
  (x = 0) and after (the offsets fitted without them) says how well the
  calibration predicts detections it has not seen.
- Error tables (:func:`error_by_distance`, :func:`error_by_bearing`): the
  ground error by distance from the robot's feet centre and by bearing, both
  from the marker's layout position.
- Misplaced markers (:func:`misplaced_markers`): markers whose residuals at
  the solution are consistently off from what their neighbours show (a
  printing or placement error).

The rules (split, test statistic, thresholds) are in docs/report.md. The
``poses`` split works on any :class:`~calibrate.solve.problem.Problem`; the rest
needs a :class:`~calibrate.solve.problem.PointProblem` (markers at known positions).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from scipy.spatial import cKDTree

from calibrate.exceptions import CalibrationError
from calibrate.session.binding import BoundDataset
from calibrate.session.dataset import Detections, Placement
from calibrate.solve.outliers import OutlierRule, remove_outliers
from calibrate.solve.problem import PointProblem, Problem
from calibrate.solve.solvers import solve

DISTANCE_EDGES_M = (0.0, 0.5, 1.0, 1.5, 2.0, math.inf)
BEARING_EDGES_DEG = (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)
SPLITS = ("markers", "poses")
#: Consecutive frames share a neck pose: the 'poses' split holds out blocks of them.
POSE_BLOCKS = 20
MIN_DETECTIONS = 10
NEIGHBOURS = 6
MIN_OFFSET_M = 0.02
Z_LIMIT = 5.0
#: A marker's main cluster: its residuals within this many robust sigmas of their median.
CLUSTER_SIGMAS = 5.0
#: sigma of a 2-D Gaussian = median radial distance / RAYLEIGH_MEDIAN.
RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))
#: A shifted marker whose detections land this close to another marker's layout
#: position [m] is read as that marker's detections under a wrong id.
MISREAD_DISTANCE_M = 0.03
#: ... as is one whose residuals spread this many times more than its neighbours'
#: (two clusters: its own detections and another marker's).
MISREAD_SPREAD_RATIO = 3.0


# ----------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class ErrorStats:
    """Ground error distances of a set of detections [m] (NaN when ``count`` is 0)."""

    count: int
    rms_m: float
    mean_m: float
    median_m: float
    p95_m: float
    max_m: float

    def to_mapping(self) -> dict[str, Any]:
        return {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in vars(self).items()
        }


def error_stats(errors: np.ndarray) -> ErrorStats:
    """Statistics of (N, 2) ground errors ``p_hat - p`` [m]."""
    d = np.linalg.norm(np.asarray(errors, float).reshape(-1, 2), axis=1)
    if not len(d):
        nan = math.nan
        return ErrorStats(0, nan, nan, nan, nan, nan)
    return ErrorStats(
        count=int(len(d)),
        rms_m=float(np.sqrt(np.mean(d**2))),
        mean_m=float(d.mean()),
        median_m=float(np.median(d)),
        p95_m=float(np.percentile(d, 95)),
        max_m=float(d.max()),
    )


@dataclass(frozen=True)
class Band:
    """One row of an error table: ``lo <= value < hi`` (the last band includes ``hi``)."""

    label: str
    lo: float
    hi: float
    before: ErrorStats
    after: ErrorStats


def robot_polar(targets: np.ndarray, placement: Placement) -> tuple[np.ndarray, np.ndarray]:
    """(N,) distance [m] and bearing [rad] (0 ahead, + to the left) of (N, 2) carpet points."""
    delta = np.asarray(targets, float).reshape(-1, 2) - (placement.x, placement.y)
    c, s = math.cos(placement.yaw), math.sin(placement.yaw)
    forward = delta[:, 0] * c + delta[:, 1] * s
    left = -delta[:, 0] * s + delta[:, 1] * c
    return np.hypot(forward, left), np.arctan2(left, forward)


def _bands(
    values: np.ndarray,
    edges: Sequence[float],
    before: np.ndarray,
    after: np.ndarray,
    unit: str,
    outside: str | None,
) -> list[Band]:
    bands = []
    last = len(edges) - 2
    inside = np.zeros(len(values), bool)
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        sel = (values >= lo) & ((values <= hi) if i == last else (values < hi))
        inside |= sel
        label = f"> {lo:g} {unit}" if math.isinf(hi) else f"{lo:g}-{hi:g} {unit}"
        bands.append(
            Band(label, float(lo), float(hi), error_stats(before[sel]), error_stats(after[sel]))
        )
    if outside is not None and (~inside).any():
        sel = ~inside
        bands.append(
            Band(outside, math.nan, math.nan, error_stats(before[sel]), error_stats(after[sel]))
        )
    return bands


def error_by_distance(
    targets: np.ndarray,
    errors_before: np.ndarray,
    errors_after: np.ndarray,
    placement: Placement,
    edges_m: Sequence[float] = DISTANCE_EDGES_M,
) -> list[Band]:
    """Error statistics by distance of the marker from the feet centre (bands ``edges_m`` [m])."""
    distance, _ = robot_polar(targets, placement)
    return _bands(distance, edges_m, errors_before, errors_after, "m", None)


def error_by_bearing(
    targets: np.ndarray,
    errors_before: np.ndarray,
    errors_after: np.ndarray,
    placement: Placement,
    edges_deg: Sequence[float] = BEARING_EDGES_DEG,
) -> list[Band]:
    """Error statistics by bearing of the marker [deg, + left]; a last band for the rest."""
    _, bearing = robot_polar(targets, placement)
    return _bands(np.degrees(bearing), edges_deg, errors_before, errors_after, "deg", "outside")


# ----------------------------------------------------------------------------- held out
@dataclass(frozen=True)
class HeldOutValidation:
    """Fit without the held-out detections, then measure them.

    Attributes:
        split: ``"markers"`` or ``"poses"``; held_out: their marker ids or frame ids.
        x_train: (K,) offsets fitted without them [rad].
        train: error of the training inliers at ``x_train``.
        before / after: error of the used held-out detections at x = 0 / ``x_train``.
        targets: (n, 2) layout positions of the used held-out detections [m].
        errors_before / errors_after: (n, 2) their ``p_hat - p`` [m].
        n_total: held-out detections; n_removed: those removed (outliers, no ground).
    """

    split: str
    fraction: float
    held_out: np.ndarray
    x_train: np.ndarray
    train: ErrorStats
    before: ErrorStats
    after: ErrorStats
    targets: np.ndarray
    errors_before: np.ndarray
    errors_after: np.ndarray
    n_total: int
    n_removed: int
    by_distance: list[Band]
    by_bearing: list[Band]

    @property
    def generalisation_ratio(self) -> float:
        """Held-out RMS after / training RMS (about 1: the fit predicts unseen data)."""
        return self.after.rms_m / self.train.rms_m if self.train.rms_m > 0 else math.inf


def _step(fraction: float) -> int:
    if not 0.0 < fraction <= 0.5:
        raise CalibrationError(f"held-out fraction must be in (0, 0.5], got {fraction}")
    return max(2, round(1.0 / fraction))


def held_out_mask(
    problem: Problem, split: str = "markers", fraction: float = 0.2
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) held-out detections and the held-out marker ids / frame ids.

    ``markers`` (a :class:`~calibrate.solve.problem.PointProblem`): the markers
    that were detected, in order of distance from the feet centre; every
    ``round(1/fraction)``-th is held out (so every distance band keeps some).
    ``poses``: the frames in stamp order cut into ``POSE_BLOCKS`` blocks of
    consecutive frames (one stretch of the neck sweep each); every
    ``round(1/fraction)``-th block is held out.
    """
    if split not in SPLITS:
        raise CalibrationError(f"held-out split must be one of {SPLITS}, got {split!r}")
    step = _step(fraction)
    if split == "markers":
        return _held_out_markers(cast(PointProblem, problem), step)
    return _held_out_poses(problem, step)


def _held_out_markers(problem: PointProblem, step: int) -> tuple[np.ndarray, np.ndarray]:
    dataset = problem.bound.dataset
    ids = np.unique(problem.marker_ids_all)
    positions = dataset.carpet.positions[dataset.carpet.index_of(ids)]
    distance, _ = robot_polar(positions, dataset.placement)
    ranked = ids[np.argsort(distance, kind="stable")]
    held = np.sort(ranked[step // 2 :: step])
    return np.isin(problem.marker_ids_all, held), held


def _held_out_poses(problem: Problem, step: int) -> tuple[np.ndarray, np.ndarray]:
    dataset = problem.bound.dataset
    rows = np.unique(problem.pose_index_all)
    rows = rows[np.argsort(dataset.frames.stamps[rows], kind="stable")]
    blocks = np.array_split(rows, min(POSE_BLOCKS, len(rows)))
    held_rows = np.concatenate([b for i, b in enumerate(blocks) if i % step == step // 2])
    return np.isin(problem.pose_index_all, held_rows), np.sort(dataset.frames.frame_ids[held_rows])


def subset_bound(bound: BoundDataset, keep: np.ndarray) -> BoundDataset:
    """The bound dataset with only the detections ``keep`` (N,) (poses and EKF reused)."""
    d = bound.dataset.detections
    detections = Detections(
        frame_ids=d.frame_ids[keep],
        marker_ids=d.marker_ids[keep],
        pixels=d.pixels[keep],
        corners=None if d.corners is None else d.corners[keep],
    )
    dataset = dataclasses.replace(bound.dataset, detections=detections)
    return dataclasses.replace(
        bound, dataset=dataset, detection_frames=bound.detection_frames[keep]
    )


def held_out_validation(
    problem: PointProblem,
    *,
    split: str = "markers",
    fraction: float = 0.2,
    method: str = "lm",
    loss: str = "linear",
    refine: bool | None = None,
    fit_rule: OutlierRule | None = None,
) -> HeldOutValidation:
    """Refit ``problem``'s dataset without a held-out share and measure that share.

    ``fit_rule``: the outlier rule of the training fit (default ``problem``'s;
    ``OutlierRule(passes=0)`` for a robust fit over every detection, as
    calibrate's default); the held-out detections always get ``problem``'s.

    The fit repeats the calibration's procedure (outlier removal at x = 0,
    solve; with ``refine`` (default: as ``problem`` was built) removal again at
    that solution and solve). The held-out detections get the same outlier
    rule, applied per marker to all detections at the training solution; the
    same detections are measured before and after.
    """
    held, ids = held_out_mask(problem, split, fraction)
    if not held.any() or held.all():
        raise CalibrationError(f"held-out split '{split}' leaves no test or no training data")
    refine = bool(np.any(problem.outlier_x != 0)) if refine is None else refine
    train = problem.rebuilt(subset_bound(problem.bound, ~held), rule=fit_rule)
    result = solve(train, method, loss=loss)
    if refine:
        train = train.with_outliers_at(result.x)
        result = solve(train, method, x0=result.x, loss=loss)
    x = result.x
    zero = np.zeros_like(x)
    points_after, valid_after = problem.ground_points(x, inliers_only=False)
    points_before, valid_before = problem.ground_points(zero, inliers_only=False)
    # the rule runs on all detections (a marker's few held-out poses alone cannot
    # expose a false detection), at the training solution
    rule = remove_outliers(
        np.nan_to_num(points_after[:, :2]), problem.marker_ids_all, valid_after, problem.rule
    )
    used = rule.keep & held & valid_before
    targets = problem.targets_all[used]
    before = points_before[used, :2] - targets
    after = points_after[used, :2] - targets
    placement = problem.bound.dataset.placement
    return HeldOutValidation(
        split=split,
        fraction=fraction,
        held_out=ids,
        x_train=x,
        train=error_stats(train.ground_errors(x)),
        before=error_stats(before),
        after=error_stats(after),
        targets=targets,
        errors_before=before,
        errors_after=after,
        n_total=int(held.sum()),
        n_removed=int(held.sum() - used.sum()),
        by_distance=error_by_distance(targets, before, after, placement),
        by_bearing=error_by_bearing(targets, before, after, placement),
    )


# ----------------------------------------------------------------------------- misplaced markers
@dataclass(frozen=True)
class MarkerResidual:
    """One marker's residuals at the solution (ground, [m]).

    The statistics leave out the ``n_misread`` detections that land on
    another marker (:func:`misread_detections`) and are of the main cluster
    of the rest (:func:`main_cluster`: within ``CLUSTER_SIGMAS`` robust sigmas
    of the component-wise median; ``n`` of them, ``n_outside`` beyond), so
    that another marker's detections under its id do not move it. ``mean`` (2,): mean
    ``p_hat - p`` of the cluster; ``spread``: its radial RMS about that mean;
    ``standard_error`` = spread / sqrt(n);
    ``reference`` (2,): component-wise median of its neighbours' means (the
    smooth, systematic part); ``offset`` = mean - reference; ``z`` =
    |offset| / standard_error; ``neighbour_spread``: median spread of the
    neighbours.

    A marker that passes the offset test is ``flagged`` (misplaced) unless its
    detections look like another marker's under a wrong id (``misread``):
    their apparent position is within ``MISREAD_DISTANCE_M`` of another
    marker's layout position (``misread_as``, that marker's id), or their
    spread is more than ``MISREAD_SPREAD_RATIO`` times the neighbours' (two
    clusters).
    """

    marker_id: int
    n: int
    position: np.ndarray
    mean: np.ndarray
    spread: float
    standard_error: float
    reference: np.ndarray
    offset: np.ndarray
    z: float
    flagged: bool
    neighbour_spread: float = math.nan
    misread: bool = False
    misread_as: int | None = None
    n_outside: int = 0
    n_misread: int = 0

    @property
    def apparent_position(self) -> np.ndarray:
        """(2,) where the detections put the marker [m] (layout position + offset)."""
        return self.position + self.offset


@dataclass(frozen=True)
class MisplacedMarkers:
    """Per-marker residual test; ``untested``: ids with fewer than ``min_detections``."""

    markers: tuple[MarkerResidual, ...]
    untested: tuple[int, ...]
    min_detections: int
    neighbours: int
    min_offset_m: float
    z_limit: float

    @property
    def flagged(self) -> list[MarkerResidual]:
        """The misplaced markers, largest offset first."""
        return sorted(
            (m for m in self.markers if m.flagged), key=lambda m: -float(np.linalg.norm(m.offset))
        )

    @property
    def misread(self) -> list[MarkerResidual]:
        """Shifted markers whose detections look like another marker's (wrong ids), largest first."""
        return sorted(
            (m for m in self.markers if m.misread), key=lambda m: -float(np.linalg.norm(m.offset))
        )

    def by_id(self, marker_id: int) -> MarkerResidual:
        for m in self.markers:
            if m.marker_id == marker_id:
                return m
        raise CalibrationError(
            f"marker {marker_id} was not tested (tested: {[m.marker_id for m in self.markers]})"
        )


def misread_detections(
    points: np.ndarray,
    marker_ids: np.ndarray,
    positions: np.ndarray,
    layout_ids: np.ndarray,
    distance_m: float = MISREAD_DISTANCE_M,
) -> np.ndarray:
    """(N,) detections whose ground point (N, 2) [m] lies on another marker of the layout.

    On: within ``distance_m`` of that marker's layout position (M, 2), and
    nearer to it than to the position of the detection's own id: a wrong id
    (a bit error of the decoder) puts a real marker's detection there.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    if not len(points) or len(positions) < 2:
        return np.zeros(len(points), bool)
    own_index = {int(i): k for k, i in enumerate(layout_ids)}
    own = np.array([own_index.get(int(i), -1) for i in marker_ids], int)
    # the two nearest layout positions: the nearest that is not the detection's own id
    distance, index = cKDTree(positions).query(points, k=2)
    first_is_own = index[:, 0] == own
    other = np.where(first_is_own, distance[:, 1], distance[:, 0])
    own_distance = np.where(
        own >= 0, np.linalg.norm(points - positions[np.maximum(own, 0)], axis=1), np.inf
    )
    return (other <= distance_m) & (other < own_distance)


def main_cluster(errors: np.ndarray, sigmas: float = CLUSTER_SIGMAS) -> np.ndarray:
    """(n,) the residuals (n, 2) within ``sigmas`` robust sigmas of their component-wise median.

    sigma = median radial distance from the median / sqrt(2 ln 2) (per axis, for
    2-D Gaussian scatter). A cluster of the marker's own detections is kept
    whole (the outlier rule already cut its tails at about 2.5 sigma); another
    marker's detections under the same id, far away, are not.
    """
    e = np.asarray(errors, float).reshape(-1, 2)
    d = np.linalg.norm(e - np.median(e, axis=0), axis=1)
    sigma = float(np.median(d)) / RAYLEIGH_MEDIAN
    if not sigma > 0:
        return d <= 0.0 if np.sum(d <= 0.0) >= len(d) / 2 else np.ones(len(d), bool)
    return d <= sigmas * sigma


def misplaced_markers(
    problem: PointProblem,
    x: np.ndarray,
    *,
    min_detections: int = MIN_DETECTIONS,
    neighbours: int = NEIGHBOURS,
    min_offset_m: float = MIN_OFFSET_M,
    z_limit: float = Z_LIMIT,
) -> MisplacedMarkers:
    """Markers whose residuals at ``x`` (K,) [rad] are consistently off from their neighbours'.

    Shifted when ``|offset| >= min_offset_m`` (large enough to matter) and
    ``z >= z_limit`` (not chance); then misplaced (``flagged``) or ``misread``
    (another marker's detections under its id); see :class:`MarkerResidual`.
    """
    if min_detections < 2 or neighbours < 1:
        raise CalibrationError(
            f"misplaced markers: min_detections must be >= 2 and neighbours >= 1, "
            f"got {min_detections} and {neighbours}"
        )
    errors = problem.ground_errors(np.asarray(x, float))
    valid = problem.ground_points(np.asarray(x, float))[1]
    ids = problem.marker_ids[valid]
    errors = errors[valid]
    carpet = problem.bound.dataset.carpet
    misread_detection = misread_detections(
        problem.targets[valid] + errors, ids, carpet.positions, carpet.ids
    )
    tested, untested, means, spreads, counts, outside, misreads = [], [], [], [], [], [], []
    for marker_id in np.unique(ids):
        sel = ids == marker_id
        e = errors[sel & ~misread_detection]
        if len(e) < min_detections:
            untested.append(int(marker_id))
            continue
        misreads.append(int(np.sum(sel & misread_detection)))
        main = main_cluster(e)
        mu = e[main].mean(axis=0)
        tested.append(int(marker_id))
        means.append(mu)
        spreads.append(float(np.sqrt(np.mean(np.sum((e[main] - mu) ** 2, axis=1)))))
        counts.append(int(main.sum()))
        outside.append(int((~main).sum()))
    if not tested:
        return MisplacedMarkers(
            (), tuple(untested), min_detections, neighbours, min_offset_m, z_limit
        )
    positions = carpet.positions[carpet.index_of(tested)]
    means_arr = np.array(means)
    gaps = np.linalg.norm(positions[:, None] - positions[None], axis=2)
    np.fill_diagonal(gaps, np.inf)
    spreads_arr = np.array(spreads)
    others = carpet.positions
    result = []
    for i, marker_id in enumerate(tested):
        near = np.argsort(gaps[i], kind="stable")[: min(neighbours, len(tested) - 1)]
        reference = np.median(means_arr[near], axis=0) if len(near) else np.zeros(2)
        neighbour_spread = float(np.median(spreads_arr[near])) if len(near) else math.nan
        offset = means_arr[i] - reference
        se = spreads[i] / math.sqrt(counts[i])
        size = float(np.linalg.norm(offset))
        z = size / se if se > 0 else math.inf
        shifted = bool(size >= min_offset_m and z >= z_limit)
        misread_as = None
        if shifted:
            distance = np.linalg.norm(others - (positions[i] + offset), axis=1)
            distance[carpet.ids == marker_id] = np.inf
            nearest = int(np.argmin(distance))
            if distance[nearest] <= MISREAD_DISTANCE_M:
                misread_as = int(carpet.ids[nearest])
        misread = shifted and (
            misread_as is not None or spreads[i] > MISREAD_SPREAD_RATIO * neighbour_spread
        )
        result.append(
            MarkerResidual(
                marker_id=marker_id,
                n=counts[i],
                position=positions[i].copy(),
                mean=means_arr[i],
                spread=spreads[i],
                standard_error=se,
                reference=reference,
                offset=offset,
                z=z,
                flagged=shifted and not misread,
                neighbour_spread=neighbour_spread,
                misread=misread,
                misread_as=misread_as,
                n_outside=outside[i],
                n_misread=misreads[i],
            )
        )
    return MisplacedMarkers(
        tuple(result), tuple(untested), min_detections, neighbours, min_offset_m, z_limit
    )
