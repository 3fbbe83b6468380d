"""A problem on fewer detections (``excluding``, ``frame_subset``): one implementation,
the same properties for the point targets' problem and the field's."""

from __future__ import annotations

import numpy as np


def test_excluding_drops_exactly_those_detections(problem) -> None:  # noqa: ANN001
    x = np.zeros(len(problem.offsets))
    residuals = problem.residuals(x).reshape(-1, 2)
    n = problem.n_detections
    rows = np.arange(0, n, 5)
    fewer = problem.excluding(rows)
    kept = np.delete(np.arange(n), rows)
    assert fewer.n_detections == n - len(rows)
    assert np.array_equal(fewer.residuals(x).reshape(-1, 2), residuals[kept])
    assert np.array_equal(fewer.pose_index, problem.pose_index[kept])
    assert problem.n_detections == n  # the problem itself is untouched


def test_frame_subset_keeps_the_detections_of_those_frames(problem) -> None:  # noqa: ANN001
    x = np.radians(np.linspace(-0.5, 0.5, len(problem.offsets)))
    residuals = problem.residuals(x).reshape(-1, 2)
    frames = np.unique(problem.pose_index)
    rows = frames[::2]
    subset = problem.frame_subset(rows)
    inside = np.isin(problem.pose_index, rows)
    assert subset.n_detections == int(inside.sum())
    np.testing.assert_allclose(subset.residuals(x).reshape(-1, 2), residuals[inside], atol=1e-12)
    # the subset's frames are numbered anew, in the same order
    assert np.array_equal(np.unique(subset.pose_index), np.arange(len(rows)))
    assert subset.bound.dataset is problem.bound.dataset
    assert problem.n_detections == len(residuals)  # the problem itself is untouched
