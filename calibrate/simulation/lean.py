"""The lean protocol: the torso bows forward and leans sideways at the hips (or the
waist), feet flat, while the neck sweeps (docs/field.md)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.simulation.joints import (
    STANCES,
    joint_limits,
    sweep_joints,
    torso_axis,
    waist_joints,
)
from calibrate.simulation.settings import SimulationSettings
from robot_description.model import RobotModel

#: Periods of the lean protocol's forward bow and side lean [s]: slow against the
#: neck's rows, and not in step with each other.
LEAN_PERIODS_S = (17.0, 11.0)


def lean_joints(
    robot: RobotModel, stance: Mapping[str, float] | None = None
) -> dict[str, tuple[float, float]]:
    """The joints that lean the torso, feet flat: joint -> (angle per radian of forward
    bow, angle per radian of side lean toward +y).

    A robot with a waist below the torso (:func:`calibrate.simulation.joints.waist_joints`)
    leans with the waist joints about the torso's y (bow) and x (side), the legs unmoved.
    Any other robot leans at the hips: on each leg the first joint from the torso
    about its y (hip pitch) and about its x (hip roll); the leg below the hip,
    and so the foot, keeps its attitude in the world while the torso turns
    above it. Both hips rolling alike turn the torso about two parallel axes a
    hip width apart, so the side lean leaves one sole above the other (by hip
    width x sin(lean)); the simulator stands the robot on its feet centre, as
    calibration does, so both agree. The gains (about +-1) and their signs are
    measured on the model at ``stance`` (default the robot's standing pose):
    the torso's z axis in the sole frame moves toward +x per bow, +y per side.
    """
    stance = dict(STANCES.get(robot.tree.name, {}) if stance is None else stance)
    return _lean_gains(robot, stance, _leaning_joints(robot))


def _leaning_joints(robot: RobotModel) -> list[tuple[str, int, int]]:
    """The joints that lean the torso: (joint, sole whose frame measures it, the torso
    axis it turns about: 1 y for the bow, 0 x for the side lean)."""
    tree, config = robot.tree, robot.config

    def aligned(joint_name: str, axis: int) -> float:
        return abs(torso_axis(robot, joint_name)[axis])

    waist = [n for n in waist_joints(robot) if tree.joints[n].type in ("revolute", "continuous")]
    chosen: list[tuple[str, int, int]] = []  # (joint, sole, axis)
    if waist:
        for axis in (1, 0):
            names = [n for n in waist if aligned(n, axis) > 0.9]
            if names:
                chosen.append((names[-1], 0, axis))
    else:
        for s, sole in enumerate(config.sole_frames):
            _, down = tree.joints_between(config.torso_frame, sole)
            moving = [j.name for j in down if j.type in ("revolute", "continuous")]
            for axis in (1, 0):
                names = [n for n in moving if aligned(n, axis) > 0.9]
                if names:
                    chosen.append((names[0], s, axis))
    axes = {axis for _, _, axis in chosen}
    if axes != {0, 1}:
        raise CalibrationError(
            f"simulate: --lean: no {'hip' if not waist else 'waist'} joints about the torso's "
            f"{' and '.join('xy'[a] for a in (0, 1) if a not in axes)} axis to lean with "
            f"(looked at {waist or 'the joints from the torso to the soles'})"
        )
    return chosen


def _lean_gains(
    robot: RobotModel, stance: Mapping[str, float], chosen: list[tuple[str, int, int]]
) -> dict[str, tuple[float, float]]:
    """Each leaning joint's (per bow, per side) gain, measured by a small step of it."""
    config = robot.config
    base = {n: stance.get(n, 0.0) for n in robot.joint_names if n not in config.fixed_joints}
    step = 1e-3
    columns = {n: np.full(1 + len(chosen), v) for n, v in base.items()}
    for k, (name, _, _) in enumerate(chosen):
        columns[name][1 + k] += step
    soles = robot.torso_kinematics(robot.configuration(columns)).sole_rotations  # R_torso_sole
    gains: dict[str, tuple[float, float]] = {}
    for k, (name, s, axis) in enumerate(chosen):
        z0, z1 = soles[s, 0, 2, :], soles[s, 1 + k, 2, :]  # the torso's z in the sole frame
        moved = 0 if axis == 1 else 1  # a turn about y moves it along x (bow), about x along y
        rate = (z1[moved] - z0[moved]) / step
        if abs(rate) < 0.5:
            raise CalibrationError(
                f"simulate: --lean: joint '{name}' hardly leans the torso ({rate:.2f} per rad)"
            )
        bow, side = gains.get(name, (0.0, 0.0))
        gains[name] = (1.0 / rate, side) if axis == 1 else (bow, 1.0 / rate)
    return {name: (float(b), float(d)) for name, (b, d) in gains.items()}


def lean_angles(
    settings: SimulationSettings, since_first: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(forward bow, side lean) [rad] of the lean protocol at ``since_first`` (T,) seconds
    after the first frame: 0 before it (the robot settles upright), then the bow
    ``B (1 - cos(2 pi t / 17 s)) / 2`` (0..B, forward only, as a robot bows) and the
    side lean ``S sin(2 pi t / 11 s)`` (+-S)."""
    t = np.clip(np.asarray(since_first, dtype=float), 0.0, None)
    if settings.lean_sweep_deg is None:
        return np.zeros_like(t), np.zeros_like(t)
    bow, side = (math.radians(v) for v in settings.lean_sweep_deg)
    bow_period, side_period = LEAN_PERIODS_S
    return (
        bow * 0.5 * (1.0 - np.cos(2.0 * np.pi * t / bow_period)),
        side * np.sin(2.0 * np.pi * t / side_period),
    )


def add_lean(
    robot: RobotModel,
    settings: SimulationSettings,
    joints: dict[str, np.ndarray],
    since_first: np.ndarray,
) -> None:
    """Move ``joints`` ((T,) true angles at ``since_first``) by the lean protocol, in place
    (within the joints' limits: the torso then leans less, as the FK says)."""
    if settings.lean_sweep_deg is None:
        return
    bow, side = lean_angles(settings, since_first)
    gains = lean_joints(robot)
    for name, (per_bow, per_side) in gains.items():
        joints[name] = np.clip(
            joints[name] + per_bow * bow + per_side * side, *joint_limits(robot, name)
        )
    # the head takes the bow back (as much of it as lies along the head's yaw): the camera
    # keeps about the standing sweep's view of the ground (a 30 deg bow on a 60 deg look
    # down would see the robot's own feet)
    yaw_name, pitch_name, _ = sweep_joints(robot)
    if pitch_name not in gains and pitch_name in joints:
        about_y = float(torso_axis(robot, pitch_name)[1])
        along = np.cos(joints[yaw_name]) if yaw_name in joints and yaw_name not in gains else 1.0
        joints[pitch_name] = np.clip(
            joints[pitch_name] - along * bow / about_y, *joint_limits(robot, pitch_name)
        )
