"""Tests of robot_description.virtual_joints: where an offset may act, and where not."""

from __future__ import annotations

import pytest

from robot_description.exceptions import OffsetError
from robot_description.model import RobotModel


def test_offset_on_a_fixed_joint_is_refused() -> None:
    with pytest.raises(
        OffsetError, match="joint 'camera_joint' is fixed; offsets apply to revolute joints only"
    ):
        RobotModel.load("kidsize", offsets=["joint:camera_joint"])


def test_offset_off_the_torso_camera_path_is_refused() -> None:
    with pytest.raises(
        OffsetError, match="joint 'l_elbow' is not between the torso and the camera"
    ):
        RobotModel.load("kidsize", offsets=["joint:l_elbow"])


def test_two_offsets_on_one_joint_are_refused() -> None:
    with pytest.raises(
        OffsetError, match="'neck_yaw' and 'joint:neck_yaw' both act on joint 'neck_yaw'"
    ):
        RobotModel.load("kidsize", offsets=["neck_yaw", "joint:neck_yaw"])
