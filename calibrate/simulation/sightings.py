"""Sightings: the detections of known points a simulated camera makes, before they
become a dataset's :class:`calibrate.session.dataset.Detections`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calibrate.session.dataset import Detections

#: The kind of a detection that is what it says (the false ones: FALSE_KINDS but "mix").
TRUE_KIND = "true"


@dataclass(frozen=True)
class Sightings:
    """Detections of known points in a camera's frames.

    ``frame_rows`` (N,) int: the frame (row of the camera's poses) of each;
    ``ids`` (N,) int: the point's id; ``pixels`` (N, 2) [px]: where it is seen;
    ``corners`` (N, 4, 2) [px] or None: its outline (a marker's quad, in ArUco
    order); ``kinds`` (N,) str: :data:`TRUE_KIND` or the kind of false detection.
    """

    frame_rows: np.ndarray
    ids: np.ndarray
    pixels: np.ndarray
    corners: np.ndarray | None
    kinds: np.ndarray

    @classmethod
    def true(
        cls,
        frame_rows: np.ndarray,
        ids: np.ndarray,
        pixels: np.ndarray,
        corners: np.ndarray | None,
    ) -> Sightings:
        """True sightings (every kind :data:`TRUE_KIND`)."""
        return cls(frame_rows, ids, pixels, corners, np.full(len(frame_rows), TRUE_KIND, "<U9"))

    def __len__(self) -> int:
        return len(self.frame_rows)

    def in_rows(self, rows: np.ndarray) -> Sightings:
        """The same sightings with ``frame_rows`` mapped through ``rows`` (the camera's
        frames among all of a session's)."""
        return dataclasses.replace(self, frame_rows=rows[self.frame_rows])

    @property
    def n_false(self) -> int:
        """How many are false."""
        return int(np.count_nonzero(self.kinds != TRUE_KIND))


def merge_sightings(parts: Sequence[Sightings]) -> Sightings:
    """Every camera's sightings (frame rows of the whole session) in one, ordered by
    frame row (stable: a frame's detections keep their order)."""
    frame_rows = np.concatenate([p.frame_rows for p in parts])
    order = np.argsort(frame_rows, kind="stable")
    corners = [p.corners for p in parts]
    return Sightings(
        frame_rows=frame_rows[order],
        ids=np.concatenate([p.ids for p in parts])[order],
        pixels=np.concatenate([p.pixels for p in parts])[order],
        corners=None if any(c is None for c in corners) else np.concatenate(corners)[order],
        kinds=np.concatenate([p.kinds for p in parts])[order],
    )


def detections_of(sightings: Sightings, frame_ids: np.ndarray) -> Detections:
    """The dataset's detections of ``sightings``; ``frame_ids`` (R,): the id of each frame row."""
    return Detections(
        frame_ids=frame_ids[sightings.frame_rows],
        marker_ids=sightings.ids.astype(np.int64),
        pixels=sightings.pixels,
        corners=sightings.corners,
    )
