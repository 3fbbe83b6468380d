"""The dataset types: copies of their inputs, integer ids, frame and marker lookups, paths
and joints."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calibrate.exceptions import DatasetError
from calibrate.session.dataset import Detections, FrameTable
from calibrate.session.reader import load_dataset
from tests.calibrate.session.datasets import make_dataset


def test_inputs_are_copied_not_shared(rng) -> None:
    joint = np.zeros(3)
    table = FrameTable(np.arange(3), np.arange(3.0), {"j": joint})
    joint[0] = 5.0
    assert table.joints["j"][0] == 0.0
    with pytest.raises(ValueError):
        table.stamps[0] = 1.0


def test_fractional_ids_are_refused() -> None:
    with pytest.raises(DatasetError, match="FrameTable.frame_ids: ids must be integers"):
        FrameTable([1.0, 2.5], [0.0, 1.0], {})
    with pytest.raises(DatasetError, match="Detections.marker_ids: ids must be integers"):
        Detections([1, 2], [3.0, np.nan], np.zeros((2, 2)))
    assert FrameTable([1.0, 2.0], [0.0, 1.0], {}).frame_ids.dtype == np.int64


def test_helpers_index_frames_and_markers(rng) -> None:
    dataset = make_dataset(rng)
    rows = dataset.detection_frame_index()
    np.testing.assert_array_equal(dataset.frames.frame_ids[rows], dataset.detections.frame_ids)
    positions = dataset.marker_positions()
    for marker_id, position in zip(dataset.detections.marker_ids, positions, strict=True):
        marker = dataset.carpet.marker(int(marker_id))
        assert (marker.x, marker.y) == tuple(position)


def test_resolve(written: Path) -> None:
    dataset = load_dataset(written)
    assert dataset.resolve("images/a.png") == written / "images" / "a.png"
    assert dataset.resolve("/abs/x") == Path("/abs/x")
    with pytest.raises(DatasetError, match="no directory"):
        replace(dataset, root=None).resolve("x")


def test_require_joints(written: Path) -> None:
    dataset = load_dataset(written)
    dataset.require_joints(["neck_yaw", "neck_pitch"], {})
    dataset.require_joints(["neck_yaw", "knee"], {"knee": 0.3})
    with pytest.raises(
        DatasetError,
        match=r"frames.csv: missing joint column\(s\) knee, hip; the robot has joints "
        r"neck_yaw, knee, hip; fix them with fixed_joints in the robot config",
    ):
        dataset.require_joints(["neck_yaw", "knee", "hip"], {})
