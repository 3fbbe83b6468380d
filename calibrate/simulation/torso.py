"""The torso's true orientation in the world over a session: standing sway, a mean
lean, and the turn of the joints between the feet and the torso (a waist, or the
lean protocol's hips)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from calibrate.simulation.joints import STANCES, waist_joints
from calibrate.simulation.lean import add_lean
from calibrate.simulation.settings import SimulationSettings
from estimation.imu_sim import standing_sway
from robot_description.model import RobotModel

#: ``t -> R`` (scipy Rotation) at the (T,) stamps ``t`` [s].
Track = Callable[[np.ndarray], Rotation]


def torso_track(
    robot: RobotModel,
    settings: SimulationSettings,
    clean: dict[str, np.ndarray],
    x: np.ndarray,
    stamps: np.ndarray,
    rng: np.random.Generator,
) -> tuple[Track, float]:
    """``t -> R_world_torso(t)`` of a session whose noise-free joint readings at the (F,)
    frame ``stamps`` are ``clean`` (offsets ``x`` [rad]), and the session's duration [s].

    The feet sway on the ground (:func:`estimation.imu_sim.standing_sway`, its seed
    drawn from ``rng``) with a mean lean; joints between the feet and the torso turn
    the torso above them (:func:`feet_to_torso_track`); without such joints the lean
    protocol's hips do (:func:`lean_torso_track`).
    """
    n = len(stamps)
    duration = float(stamps[-1] + 1.0)
    sway = standing_sway(
        duration, settings.sway_deg, int(rng.integers(2**31)), bumps=max(1, n // 50)
    )
    lean = Rotation.from_euler("xy", np.radians(settings.lean_deg))

    feet_to_torso = feet_to_torso_track(robot, clean, x, stamps)

    lean_track = None
    if feet_to_torso is None and settings.lean_sweep_deg is not None:
        lean_track = lean_torso_track(robot, settings, stamps[0], duration)

    def torso(t: np.ndarray) -> Rotation:
        # the feet sway on the ground; joints between them and the torso turn the torso
        if feet_to_torso is not None:
            return sway(t) * lean * feet_to_torso(t)
        return sway(t) * lean if lean_track is None else sway(t) * lean * lean_track(t)

    return torso, duration


def lean_torso_track(
    robot: RobotModel,
    settings: SimulationSettings,
    first: float,
    duration: float,
) -> Track:
    """``t -> R_stance_torso(t)``: the torso's turn by the lean at the hips (stamps t
    [s]), from the FK of the noise-free stance with the lean's joints, relative to the
    stance itself (so a robot standing still keeps its attitude). The legs' attitude in
    the world stays: ``R_world_torso = R_world_torso0 R_stance_torso``."""
    stance_values = STANCES.get(robot.tree.name, {})
    grid = np.arange(0.0, duration + 0.05, 0.05)
    joints = {
        n: np.full(len(grid), stance_values.get(n, 0.0))
        for n in robot.joint_names
        if n not in robot.config.fixed_joints
    }
    add_lean(robot, settings, joints, grid - first)
    soles = robot.torso_kinematics(robot.configuration(joints)).sole_rotations[0]
    R_sole_torso = Rotation.from_matrix(np.swapaxes(soles, -1, -2))
    track = Slerp(grid, R_sole_torso[0].inv() * R_sole_torso)
    return lambda t: track(np.clip(t, grid[0], grid[-1]))


def feet_to_torso_track(
    robot: RobotModel, joints: dict[str, np.ndarray], x: np.ndarray, stamps: np.ndarray
) -> Track | None:
    """``t -> R_sole_torso(t)`` (scipy Rotation) interpolated between frames, or None
    when no joint lies between the feet and the torso (the torso is the legs' root)."""
    if not waist_joints(robot):
        return None
    kinematics = robot.torso_kinematics(robot.configuration(joints, x))
    R_sole_torso = Rotation.from_matrix(np.swapaxes(kinematics.sole_rotations[0], -1, -2))
    if len(stamps) == 1:
        return lambda t: Rotation.from_quat(np.tile(R_sole_torso.as_quat(), (np.size(t), 1)))
    slerp = Slerp(stamps, R_sole_torso)
    return lambda t: slerp(np.clip(t, stamps[0], stamps[-1]))
