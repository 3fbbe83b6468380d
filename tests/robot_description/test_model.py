"""Tests of robot_description.model: FK against yourdfpy, zero offsets, derivatives, the
camera pose chain, and errors naming the frame or joint."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from robot_description.config import resolve_config
from robot_description.exceptions import JointVectorError, UnknownNameError
from robot_description.model import RobotModel
from tests.robot_description.helpers import load_yourdfpy, random_joints


def test_fk_matches_yourdfpy(robot_spec) -> None:
    model = RobotModel.load(*robot_spec)
    reference = load_yourdfpy(model.config.urdf)
    frames = [model.config.camera_frame, model.config.imu, *model.config.sole_frames]
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        joints = {k: float(v[0]) for k, v in random_joints(model, rng).items()}
        q = model.configuration(joints)[0]
        reference.update_cfg(joints)
        pin.framesForwardKinematics(model.model, model.data, q)
        for frame in frames:
            expected = reference.get_transform(frame, reference.base_link)
            actual = model.data.oMf[model.frame_id(frame)].homogeneous
            worst = max(worst, float(np.abs(actual - expected).max()))
    assert worst < 1e-9


def test_zero_offsets_equal_plain_model(robot_spec) -> None:
    model = RobotModel.load(*robot_spec)
    rng = np.random.default_rng(1)
    plain_data = model.plain_model.createData()
    for _ in range(20):
        joints = {k: float(v[0]) for k, v in random_joints(model, rng).items()}
        q_aug = model.configuration(joints)[0]
        q_plain = pin.neutral(model.plain_model)
        for name, value in joints.items():
            q_plain[model.plain_model.joints[model.plain_model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model.model, model.data, q_aug)
        pin.framesForwardKinematics(model.plain_model, plain_data, q_plain)
        for frame in [model.config.camera_frame, model.config.imu, *model.config.sole_frames]:
            a = model.data.oMf[model.frame_id(frame)].homogeneous
            b = plain_data.oMf[model.plain_model.getFrameId(frame)].homogeneous
            np.testing.assert_allclose(a, b, atol=1e-12)


def _pose_fd(function, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    jac = np.zeros((function.n_frames, len(x), 6))
    for k in range(len(x)):
        step = np.zeros_like(x)
        step[k] = eps
        plus, minus = function(x + step), function(x - step)
        delta = plus.R_world_camera @ np.swapaxes(minus.R_world_camera, -1, -2)
        jac[:, k, :3] = Rotation.from_matrix(delta).as_rotvec() / (2 * eps)
        jac[:, k, 3:] = (plus.t_world_camera - minus.t_world_camera) / (2 * eps)
    return jac


@pytest.mark.parametrize("extra", [(), ("joint:{knee}",)], ids=["paper5", "with-leg-joint"])
def test_pose_derivatives_match_finite_differences(robot_spec, extra) -> None:
    base = RobotModel.load(*robot_spec)
    knee = next(n for n in base.joint_names if "knee" in n.lower())
    offsets = [*base.config.offsets, *(e.format(knee=knee) for e in extra)]
    model = RobotModel.load(*robot_spec, offsets=offsets)
    rng = np.random.default_rng(3)
    n = 30
    joints = random_joints(model, rng, n)
    quats = Rotation.from_euler("xyz", rng.normal(0, 0.08, (n, 3))).as_quat()
    function = model.pose_function(joints, quats, (0.1, -0.2, 0.3))
    x = rng.uniform(-0.15, 0.15, len(offsets))
    poses, jac = function.with_jacobian(x)
    reference = model.camera_poses(joints, quats, (0.1, -0.2, 0.3), x)
    np.testing.assert_allclose(poses.R_world_camera, reference.R_world_camera, atol=1e-12)
    np.testing.assert_allclose(poses.t_world_camera, reference.t_world_camera, atol=1e-12)
    fd = _pose_fd(function, x)
    scale = np.abs(jac).max(axis=(0, 2), keepdims=True)
    assert np.abs(jac - fd).max() / scale.min() < 1e-6
    assert np.all(scale > 1e-3)  # every offset moves the camera


def test_fast_derivatives_equal_pinocchio_frame_jacobians(robot_spec) -> None:
    model = RobotModel.load(*robot_spec)
    rng = np.random.default_rng(4)
    joints = random_joints(model, rng, 10)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (10, 1))
    x = rng.uniform(-0.1, 0.1, len(model.offsets))
    function = model.pose_function(joints, quats)
    _, fast = function.torso_kinematics(x, with_derivative=True)
    _, reference = model.torso_kinematics(model.configuration(joints, x), with_derivative=True)
    for field in dataclasses.fields(reference):
        np.testing.assert_allclose(
            getattr(fast, field.name),
            getattr(reference, field.name),
            atol=1e-12,
            err_msg=field.name,
        )


def test_camera_pose_follows_design_note() -> None:
    """Standing straight, level IMU: the camera is above the feet at the URDF height."""
    model = RobotModel.load("kidsize")
    joints = {name: np.zeros(1) for name in model.joint_names}
    poses = model.camera_poses(joints, np.array([[0.0, 0.0, 0.3, 0.9539392]]), (0.5, 0.2, 0.0))
    # kidsize: camera 0.03 m ahead of the torso, soles 0.01 m ahead, 0.51 m up
    np.testing.assert_allclose(poses.t_world_camera[0], [0.52, 0.2, 0.51], atol=1e-12)
    # optical z looks along world x (IMU yaw is ignored), optical x to the right (-y)
    np.testing.assert_allclose(poses.R_world_camera[0][:, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(poses.R_world_camera[0][:, 0], [0, -1, 0], atol=1e-12)


def test_torso_offset_tilts_camera_like_imu_error() -> None:
    """A torso pitch offset acts exactly like the IMU reading that much less pitch."""
    model = RobotModel.load("kidsize", offsets=["torso_pitch"])
    joints = {name: np.zeros(1) for name in model.joint_names}
    level = np.array([[0.0, 0.0, 0.0, 1.0]])
    pitched = Rotation.from_euler("y", 0.05).as_quat()[None]
    a = model.camera_poses(joints, level, offsets=[0.05])
    b = model.camera_poses(joints, pitched, offsets=[0.0])
    np.testing.assert_allclose(a.R_world_camera, b.R_world_camera, atol=1e-12)
    np.testing.assert_allclose(a.t_world_camera, b.t_world_camera, atol=1e-12)


def test_continuous_joint(tmp_path) -> None:
    model = RobotModel.load("kidsize")
    text = model.urdf_text.replace(
        '<joint name="neck_yaw" type="revolute">', '<joint name="neck_yaw" type="continuous">'
    )
    path = tmp_path / "continuous.urdf"
    path.write_text(text)
    continuous = RobotModel(dataclasses.replace(model.config, urdf=path))
    assert continuous.model.joints[continuous.model.getJointId("neck_yaw")].nq == 2
    rng = np.random.default_rng(5)
    joints = random_joints(model, rng, 8)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (8, 1))
    x = rng.uniform(-0.1, 0.1, 5)
    a = model.camera_poses(joints, quats, offsets=x)
    b = continuous.camera_poses(joints, quats, offsets=x)
    np.testing.assert_allclose(a.R_world_camera, b.R_world_camera, atol=1e-12)
    np.testing.assert_allclose(a.t_world_camera, b.t_world_camera, atol=1e-12)
    f = continuous.pose_function(joints, quats)
    np.testing.assert_allclose(f(x).t_world_camera, a.t_world_camera, atol=1e-12)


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
