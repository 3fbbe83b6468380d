"""Tests of robot_description.offsets: offset names and the offsets.yaml file."""

from __future__ import annotations

import pytest

from robot_description.exceptions import OffsetError
from robot_description.model import RobotModel
from robot_description.offsets import read_offsets, write_offsets


def test_unknown_offset_lists_the_valid_ones() -> None:
    with pytest.raises(OffsetError, match="unknown offset 'neck_twist'; valid: torso_roll"):
        RobotModel.load("kidsize", offsets=["neck_twist"])


def test_offsets_file_round_trip_and_errors(tmp_path) -> None:
    path = tmp_path / "offsets.yaml"
    values = {"torso_roll": 0.12, "neck_yaw": -0.024}
    write_offsets(path, values)
    assert read_offsets(path) == pytest.approx(values, abs=1e-15)
    path.write_text(
        "format: ipm-calibration-offsets\nversion: 1\noffsets_deg: {torso_roll: .nan}\n"
    )
    with pytest.raises(
        OffsetError, match=r"offsets\.yaml: key 'offsets_deg\.torso_roll' must be a finite number"
    ):
        read_offsets(path)
