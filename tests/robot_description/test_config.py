"""Tests of robot_description.config: robot config files, errors naming the file and key."""

from __future__ import annotations

import pytest

from robot_description.config import load_config, resolve_config
from robot_description.exceptions import RobotConfigError, UnknownNameError


def test_unknown_joint_in_config_file_lists_close_names(tmp_path) -> None:
    config = resolve_config("kidsize")
    text = (
        (config.urdf.with_suffix(".yaml"))
        .read_text()
        .replace("neck_yaw_joint: neck_yaw", "neck_yaw_joint: neck_yav")
    )
    path = tmp_path / "robot.yaml"
    path.write_text(text.replace("urdf: kidsize.urdf", f"urdf: {config.urdf}"))
    with pytest.raises(
        UnknownNameError,
        match=r"robot\.yaml: key 'neck_yaw_joint': joint 'neck_yav' does not exist; close names: neck_yaw",
    ):
        load_config(path)


def test_missing_key_and_wrong_format_name_the_file(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(
        "format: ipm-calibration-robot\nversion: 1\nurdf: kidsize\ntorso_frame: torso\n"
    )
    with pytest.raises(RobotConfigError, match=r"robot\.yaml: missing key 'sole_frames'"):
        load_config(path)
    path.write_text("format: something-else\nversion: 1\n")
    with pytest.raises(RobotConfigError, match="key 'format' must be 'ipm-calibration-robot'"):
        load_config(path)
