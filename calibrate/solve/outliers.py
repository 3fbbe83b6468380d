"""The paper's per-marker outlier removal (section 3.2), as a documented rule.

For each marker id, take the ground positions ``p_hat`` of its detections at
zero offsets; compute their mean ``mu`` and their radial RMS spread
``sigma = sqrt(mean(|p_hat - mu|^2))``; drop detections with
``|p_hat - mu| > k * sigma`` (k = 2, the paper's choice). The paper applies
this once (``passes=1``). By default we repeat it on the kept detections until
nothing changes (at most ``max_passes``): false detections far from a marker
inflate ``sigma`` so much that one pass leaves the nearer of them in. The
removed detections are kept and reported, with the pass that removed them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import CalibrationError


@dataclass(frozen=True)
class OutlierRule:
    """k-sigma outlier removal per marker: ``sigmas`` = k, ``passes`` None = until stable."""

    sigmas: float = 2.0
    passes: int | None = None
    max_passes: int = 50

    def __post_init__(self) -> None:
        if not self.sigmas > 0:
            raise CalibrationError(f"outlier rule: sigmas must be > 0, got {self.sigmas}")
        if self.passes is not None and self.passes < 0:
            raise CalibrationError(f"outlier rule: passes must be >= 0, got {self.passes}")


@dataclass(frozen=True)
class OutlierResult:
    """``keep`` (N,) bool; ``removed_in_pass`` (N,) int (0 = kept or never a candidate)."""

    keep: np.ndarray
    removed_in_pass: np.ndarray
    passes: int
    means: dict[int, np.ndarray]  # marker id -> (2,) final mean of its kept detections
    spreads: dict[int, float]  # marker id -> final radial RMS spread [m]


def remove_outliers(
    points: np.ndarray, marker_ids: np.ndarray, candidate: np.ndarray, rule: OutlierRule
) -> OutlierResult:
    """Apply ``rule`` to (N, 2) ground points grouped by (N,) marker ids.

    ``candidate`` (N,) marks detections that take part (e.g. rays that hit the
    ground); the others are never kept.
    """
    keep = candidate.copy()
    removed_in_pass = np.zeros(len(points), dtype=int)
    limit = rule.max_passes if rule.passes is None else rule.passes
    order = np.argsort(marker_ids, kind="stable")
    ids_sorted = marker_ids[order]
    starts = np.flatnonzero(np.r_[True, ids_sorted[1:] != ids_sorted[:-1]])
    groups = np.split(order, starts[1:])
    passes = 0
    for pass_number in range(1, limit + 1):
        changed = False
        for group in groups:
            kept = group[keep[group]]
            if len(kept) < 2:
                continue
            mu = points[kept].mean(axis=0)
            r = np.linalg.norm(points[kept] - mu, axis=1)
            sigma = np.sqrt(np.mean(r**2))
            out = kept[r > rule.sigmas * sigma]
            if len(out):
                keep[out] = False
                removed_in_pass[out] = pass_number
                changed = True
        passes = pass_number
        if not changed:
            break
    means: dict[int, np.ndarray] = {}
    spreads: dict[int, float] = {}
    for group in groups:
        kept = group[keep[group]]
        if len(kept):
            mu = points[kept].mean(axis=0)
            means[int(marker_ids[group[0]])] = mu
            spreads[int(marker_ids[group[0]])] = float(
                np.sqrt(np.mean(np.sum((points[kept] - mu) ** 2, axis=1)))
            )
    return OutlierResult(keep, removed_in_pass, passes, means, spreads)
