"""The robot's joints as the simulator moves them: its stance, the sweep and waist
joints, joint axes in the torso frame and joint limits."""

from __future__ import annotations

import numpy as np

from calibrate.exceptions import CalibrationError
from robot_description.model import RobotModel

#: A kid-size robot's standing pose: knees bent, feet flat [rad].
STANCES: dict[str, dict[str, float]] = {
    "kidsize": {
        "l_hip_pitch": -0.3, "l_knee": 0.6, "l_ankle_pitch": -0.3,
        "r_hip_pitch": -0.3, "r_knee": 0.6, "r_ankle_pitch": -0.3,
        "l_shoulder_roll": 0.15, "r_shoulder_roll": -0.15,
    },
}  # fmt: skip


def torso_axis(robot: RobotModel, joint_name: str) -> np.ndarray:
    """(3,) the axis of joint ``joint_name`` in the torso frame (at the zero posture)."""
    joint = robot.tree.joints[joint_name]
    rotation, _ = robot.tree.placement_between(robot.config.torso_frame, joint.child)
    return rotation @ joint.axis


def sweep_joints(robot: RobotModel) -> tuple[str, str, tuple[str, ...]]:
    """The joints that point the camera: (yaw, pitch, others).

    The neck joints where the config names them; otherwise, on the path from
    the soles' common ancestor to the camera (waist and head joints, not the
    legs), the joint about the torso's z nearest the camera for yaw and the
    one about y nearest the camera for pitch. ``others`` are the remaining
    revolute joints on that path: the simulator moves them a little too.
    """
    tree, config = robot.tree, robot.config
    ancestor = tree.common_ancestor(*config.sole_frames)
    _, down = tree.joints_between(ancestor, config.camera_frame)
    moving = [j for j in down if j.type in ("revolute", "continuous")]

    def nearest(axis: int) -> str | None:
        names = [j.name for j in moving if abs(torso_axis(robot, j.name)[axis]) > 0.9]
        return names[-1] if names else None

    yaw = config.neck_yaw_joint or nearest(2)
    pitch = config.neck_pitch_joint or nearest(1)
    if yaw is None or pitch is None:
        raise CalibrationError(
            f"simulate: no joints to sweep the camera with: between '{ancestor}' and "
            f"'{config.camera_frame}' the revolute joints are {[j.name for j in moving]} "
            "(a yaw joint about z and a pitch joint about y are needed)"
        )
    others = tuple(j.name for j in moving if j.name not in (yaw, pitch))
    return yaw, pitch, others


def waist_joints(robot: RobotModel) -> list[str]:
    """Moving joints between the soles' common ancestor and the torso (a waist below
    the IMU): when they move, the torso turns while the feet stay flat."""
    tree, config = robot.tree, robot.config
    ancestor = tree.common_ancestor(*config.sole_frames)
    up, down = tree.joints_between(ancestor, config.torso_frame)
    return [j.name for j in up + down if j.type in ("revolute", "continuous", "prismatic")]


def joint_limits(robot: RobotModel, name: str) -> tuple[float, float]:
    """(lower, upper) position limits of joint ``name`` [rad]; +-inf for a continuous
    joint (Pinocchio's limits there bound cos/sin, not the angle)."""
    model = robot.plain_model
    joint = model.joints[model.getJointId(name)]
    if joint.nq == 2:
        return -np.inf, np.inf
    return model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
