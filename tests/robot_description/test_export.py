"""Tests of robot_description.export: the calibrated URDF reproduces the augmented model
(in Pinocchio and yourdfpy) and keeps everything else."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from robot_description.export import calibrated_urdf_text, export_calibrated_urdf
from robot_description.model import RobotModel
from tests.robot_description.helpers import load_yourdfpy, random_joints


def test_export_reproduces_augmented_model(robot_spec, tmp_path) -> None:
    model = RobotModel.load(*robot_spec)
    rng = np.random.default_rng(2)
    for trial in range(5):
        x = rng.uniform(-0.2, 0.2, len(model.offsets))
        path = tmp_path / f"calibrated_{trial}.urdf"
        export_calibrated_urdf(model, dict(zip(model.offsets, x, strict=True)), path)
        exported = RobotModel(
            dataclasses.replace(model.config, urdf=path, imu_frame=model.imu_frame), offsets=()
        )
        reference = load_yourdfpy(path)  # loads in yourdfpy too
        for _ in range(10):
            joints = {k: float(v[0]) for k, v in random_joints(model, rng).items()}
            pin.framesForwardKinematics(model.model, model.data, model.configuration(joints, x)[0])
            pin.framesForwardKinematics(
                exported.model, exported.data, exported.configuration(joints)[0]
            )
            reference.update_cfg(joints)
            for frame in (model.config.camera_frame, model.imu_frame):
                expected = model.data.oMf[model.frame_id(frame)].homogeneous
                np.testing.assert_allclose(
                    exported.data.oMf[exported.frame_id(frame)].homogeneous, expected, atol=1e-9
                )
                np.testing.assert_allclose(
                    reference.get_transform(frame, reference.base_link), expected, atol=1e-9
                )


def test_export_keeps_everything_else(tmp_path) -> None:
    model = RobotModel.load("kidsize")
    text = calibrated_urdf_text(model, {"neck_yaw": 0.01})
    assert "<visual>" in text and "<inertial>" in text
    assert "ipmcal bundled kid-size humanoid" in text  # comments are kept
    before = {j.name: j for j in model.tree.joints.values()}
    exported_path = tmp_path / "c.urdf"
    exported_path.write_text(text)
    after = RobotModel(
        dataclasses.replace(model.config, urdf=exported_path), offsets=()
    ).tree.joints
    assert set(after) == set(before)
    changed = [n for n in after if not np.allclose(after[n].rotation, before[n].rotation)]
    assert changed == ["neck_yaw"]


def test_calibrated_urdf_without_imu_link_is_used_as_is(tmp_path) -> None:
    """An exported URDF gets ipmcal_imu_link; loading it with the robot's own config uses it."""
    model = RobotModel.load("kidsize")
    no_imu = dataclasses.replace(model.config, imu_frame=None)
    robot = RobotModel(no_imu)
    assert robot.imu_frame == "ipmcal_imu_link"
    x = np.radians([7.0, -1.2, 0.6, 0.9, 1.4])
    path = tmp_path / "calibrated.urdf"
    export_calibrated_urdf(robot, dict(zip(robot.offsets, x, strict=True)), path)
    calibrated = RobotModel(dataclasses.replace(no_imu, urdf=path), offsets=())
    assert calibrated.config.imu == "ipmcal_imu_link"
    rng = np.random.default_rng(9)
    joints = random_joints(model, rng, 5)
    quats = Rotation.from_euler("xy", rng.normal(0, 0.05, (5, 2))).as_quat()
    a = robot.camera_poses(joints, quats, offsets=x)
    b = calibrated.camera_poses(joints, quats)
    np.testing.assert_allclose(b.R_world_camera, a.R_world_camera, atol=1e-9)
    np.testing.assert_allclose(b.t_world_camera, a.t_world_camera, atol=1e-9)
