"""Every robot-description error is raised with a message that says what and where."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robot_description.config import load_config, resolve_config
from robot_description.exceptions import (
    JointVectorError,
    OffsetError,
    RobotConfigError,
    UnknownNameError,
    UrdfParseError,
)
from robot_description.model import RobotModel
from robot_description.offsets import read_offsets, write_offsets
from robot_description.urdf import parse_urdf_text, read_urdf


def test_malformed_xml_names_file_and_line(tmp_path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(UrdfParseError, match=r"bad\.urdf:4: malformed XML"):
        read_urdf(path)


def test_not_a_robot() -> None:
    with pytest.raises(UrdfParseError, match="expected <robot>"):
        parse_urdf_text("<sdf/>", "x.urdf")


def test_external_entities_are_refused() -> None:
    text = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY e SYSTEM "file:///etc/passwd">]><robot name="r">&e;</robot>'
    with pytest.raises(UrdfParseError, match="ENTITY"):
        parse_urdf_text(text, "evil.urdf")


def test_unknown_frame_lists_close_names(tmp_path) -> None:
    config = resolve_config("kidsize")
    bad = dataclasses.replace(config, camera_frame="camera_optcal")
    with pytest.raises(
        UnknownNameError, match=r"frame 'camera_optcal' does not exist; close names: camera_optical"
    ):
        RobotModel(bad)
    model = RobotModel(config)
    with pytest.raises(UnknownNameError, match="close names: .*l_sole"):
        model.frame_id("l_sol")


def test_unknown_joint_in_config_file(tmp_path) -> None:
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


def test_config_key_errors(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(
        "format: ipm-calibration-robot\nversion: 1\nurdf: kidsize\ntorso_frame: torso\n"
    )
    with pytest.raises(RobotConfigError, match=r"robot\.yaml: missing key 'sole_frames'"):
        load_config(path)
    path.write_text("format: something-else\nversion: 1\n")
    with pytest.raises(RobotConfigError, match="key 'format' must be 'ipm-calibration-robot'"):
        load_config(path)


def test_unknown_joint_in_joint_table() -> None:
    model = RobotModel.load("kidsize")
    joints = {name: np.zeros(3) for name in model.joint_names}
    joints["neck_yav"] = np.zeros(3)
    with pytest.raises(
        UnknownNameError, match="joint 'neck_yav' does not exist; close names: neck_yaw"
    ):
        model.configuration(joints)


def test_missing_joint_says_how_to_fix() -> None:
    model = RobotModel.load("kidsize")
    joints = {name: np.zeros(3) for name in model.joint_names if name != "l_elbow"}
    with pytest.raises(JointVectorError, match=r"missing joint\(s\) \['l_elbow'\].*fixed_joints"):
        model.configuration(joints)
    fixed = RobotModel(dataclasses.replace(model.config, fixed_joints={"l_elbow": -0.5}))
    assert fixed.configuration(joints).shape == (3, fixed.model.nq)


def test_wrong_length_and_non_finite_joint_vectors() -> None:
    model = RobotModel.load("kidsize")
    joints = {name: np.zeros(3) for name in model.joint_names}
    joints["neck_pitch"] = np.zeros(2)
    with pytest.raises(
        JointVectorError, match=r"joint 'neck_pitch' has \(2,\) values, expected \(3,\)"
    ):
        model.configuration(joints)
    joints["neck_pitch"] = np.array([0.0, np.nan, 0.0])
    with pytest.raises(JointVectorError, match="joint 'neck_pitch' has non-finite values"):
        model.configuration(joints)
    joints["neck_pitch"] = np.zeros(3)
    with pytest.raises(JointVectorError, match=r"offsets: expected 5 finite values"):
        model.configuration(joints, offsets=[0.0, 0.0])
    with pytest.raises(JointVectorError, match=r"imu_quaternions: expected shape \(3, 4\)"):
        model.camera_poses(joints, np.zeros((2, 4)))


def test_offset_on_non_revolute_joint() -> None:
    with pytest.raises(
        OffsetError, match="joint 'camera_joint' is fixed; offsets apply to revolute joints only"
    ):
        RobotModel.load("kidsize", offsets=["joint:camera_joint"])


def test_offset_on_unconstrained_joint() -> None:
    with pytest.raises(
        OffsetError, match="joint 'l_elbow' is not between the torso and the camera"
    ):
        RobotModel.load("kidsize", offsets=["joint:l_elbow"])


def test_unknown_and_duplicate_offsets() -> None:
    with pytest.raises(OffsetError, match="unknown offset 'neck_twist'; valid: torso_roll"):
        RobotModel.load("kidsize", offsets=["neck_twist"])
    with pytest.raises(
        OffsetError, match="'neck_yaw' and 'joint:neck_yaw' both act on joint 'neck_yaw'"
    ):
        RobotModel.load("kidsize", offsets=["neck_yaw", "joint:neck_yaw"])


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
