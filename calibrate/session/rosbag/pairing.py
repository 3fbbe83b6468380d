"""Stamp pairing: where image stamps fall among the samples of a series, and the
samples interpolated there (linearly, or by SLERP for orientations)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True, eq=False)
class Pairing:
    """Where query stamps fall in a series of sample stamps.

    Attributes:
        left: (N,) index of the last sample at or before each query.
        right: (N,) index of the first sample after it (``left`` on an exact hit).
        weight: (N,) interpolation weight of ``right`` in [0, 1].
        before: (N,) [s] query - left sample (inf without one).
        after: (N,) [s] right sample - query (0 on an exact hit, inf without one).
        paired: (N,) True where both samples are within ``max_gap`` (or one hits exactly).
    """

    left: np.ndarray
    right: np.ndarray
    weight: np.ndarray
    before: np.ndarray
    after: np.ndarray
    paired: np.ndarray

    @property
    def nearest(self) -> np.ndarray:
        """(N,) [s] distance from each query to its nearest sample (the pairing error)."""
        return np.minimum(self.before, self.after)


def pair_stamps(samples: np.ndarray, queries: np.ndarray, max_gap: float) -> Pairing:
    """Pair each query stamp with the samples around it.

    Args:
        samples: (M,) [s] strictly increasing sample stamps, M >= 1.
        queries: (N,) [s] query stamps (image stamps).
        max_gap: [s] largest distance to the sample on either side.
    """
    samples = np.asarray(samples, dtype=float)
    queries = np.asarray(queries, dtype=float).reshape(-1)
    count = samples.shape[0]
    index = np.searchsorted(samples, queries, side="right") - 1
    has_left = index >= 0
    left = np.clip(index, 0, count - 1)
    right = np.clip(index + 1, 0, count - 1)
    has_right = index + 1 < count
    exact = has_left & (samples[left] == queries)
    right = np.where(exact, left, right)
    before = np.where(has_left, queries - samples[left], np.inf)
    after = np.where(exact, 0.0, np.where(has_right, samples[right] - queries, np.inf))
    paired = exact | ((before <= max_gap) & (after <= max_gap))
    span = samples[right] - samples[left]
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(paired & ~exact & (span > 0), before / span, 0.0)
    return Pairing(left, right, weight, before, after, paired)


def interpolate(pairing: Pairing, values: np.ndarray) -> np.ndarray:
    """(N, ...) values linearly interpolated at the paired stamps; ``values`` is (M, ...)."""
    values = np.asarray(values, dtype=float)
    w = pairing.weight.reshape((-1,) + (1,) * (values.ndim - 1))
    return values[pairing.left] + w * (values[pairing.right] - values[pairing.left])


def slerp(pairing: Pairing, quaternions: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw orientations by SLERP at the paired stamps; ``quaternions`` is (M, 4)."""
    quaternions = np.asarray(quaternions, dtype=float)
    start = Rotation.from_quat(quaternions[pairing.left])
    end = Rotation.from_quat(quaternions[pairing.right])
    step = (start.inv() * end).as_rotvec()  # shortest arc
    out = (start * Rotation.from_rotvec(pairing.weight[:, None] * step)).as_quat()
    # keep the sign of the samples so that a column does not flip hemispheres
    flip = np.einsum("ij,ij->i", out, quaternions[pairing.left]) < 0
    out[flip] *= -1.0
    return out


def sorted_unique(stamps: np.ndarray) -> tuple[np.ndarray, int]:
    """Row order sorting ``stamps``, keeping the last of equal stamps; how many were dropped."""
    order = np.argsort(stamps, kind="stable")
    ordered = stamps[order]
    keep = np.append(ordered[1:] != ordered[:-1], True)
    return order[keep], int((~keep).sum())
