"""A problem on fewer detections: without some used ones, or on some frames only.

Every problem holds candidate detections and a selection of them it uses.
:class:`DetectionSubsets` derives the problems of :meth:`excluding` and
:meth:`frame_subset` the same way for every problem; each problem says what
its selection is and how to restrict its candidates to some frames.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Self

import numpy as np

from calibrate.solve.outliers import OutlierRule


class DetectionSubsets(ABC):
    """``excluding`` and ``frame_subset`` of a problem, from the problem's own steps.

    A problem using this provides ``pose_index_all`` (the frame row of each
    candidate), ``outlier_x``, ``rule`` and the steps :meth:`_selection`,
    :meth:`_use`, :meth:`_keep_frames` and :meth:`_select`.
    """

    pose_index_all: np.ndarray
    outlier_x: np.ndarray
    rule: OutlierRule

    @abstractmethod
    def _selection(self) -> tuple[np.ndarray, np.ndarray]:
        """The (S,) bool mask of the used detections over the detections it selects from,
        and (N,) the positions in that mask of the used ones, in the residuals' order."""

    @abstractmethod
    def _use(self, mask: np.ndarray) -> None:
        """Use the detections of ``mask`` (S,) bool (the per-detection arrays follow)."""

    @abstractmethod
    def _keep_frames(self, rows: np.ndarray, keep: np.ndarray) -> None:
        """Keep only the candidates ``keep`` (M,) bool, those of the frames ``rows``
        (sorted, unique); the selection is redone after this."""

    @abstractmethod
    def _select(self, outlier_x: np.ndarray | Sequence[float]) -> None:
        """Select the used detections among the candidates at ``outlier_x`` (K,)."""

    def excluding(self, rows: np.ndarray | Sequence[int]) -> Self:
        """The same problem without the used detections ``rows`` (positions in the
        residuals' order, e.g. those a robust fit ignores); the selection is not redone."""
        used, order = self._selection()
        mask = used.copy()
        mask[order[np.asarray(rows, dtype=int)]] = False
        problem = copy.copy(self)
        problem._use(mask)
        return problem

    def frame_subset(
        self,
        rows: np.ndarray | Sequence[int],
        *,
        rule: OutlierRule | None = None,
        outlier_x: np.ndarray | Sequence[float] | None = None,
    ) -> Self:
        """The same problem on the candidates of the frames ``rows`` only (rows of the
        dataset's frame table), with ``rule`` (default: this problem's) applied at
        ``outlier_x`` (default: this problem's)."""
        rows = np.unique(np.asarray(rows, dtype=int))
        subset = copy.copy(self)
        subset._keep_frames(rows, np.isin(self.pose_index_all, rows))
        if rule is not None:
            subset.rule = rule
        subset._select(self.outlier_x if outlier_x is None else outlier_x)
        return subset
