"""The neck sweep: a serpentine of the camera over the ground ahead, row by row at
fixed depressions of its optical axis, within the joints' limits."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calibrate.simulation.joints import joint_limits, sweep_joints
from robot_description.model import RobotModel


def feet_level_quaternions(robot: RobotModel, joints: dict[str, np.ndarray]) -> np.ndarray:
    """(F, 4) IMU orientations (x, y, z, w) of a robot standing with its left sole level."""
    kinematics = robot.torso_kinematics(robot.configuration(joints))
    R_sole_torso = np.swapaxes(kinematics.sole_rotations[0], -1, -2)
    return Rotation.from_matrix(R_sole_torso @ kinematics.R_torso_imu).as_quat()


def camera_depression(
    robot: RobotModel, joints: dict[str, np.ndarray], camera: int = 0
) -> np.ndarray:
    """(F,) angle of camera ``camera``'s optical axis below the horizon [rad], feet level."""
    n = len(next(iter(joints.values())))
    poses = robot.camera_poses(
        joints, feet_level_quaternions(robot, joints), cameras=np.full(n, camera)
    )
    return -np.arcsin(np.clip(poses.R_world_camera[:, 2, 2], -1.0, 1.0))


def neck_sweep(
    robot: RobotModel,
    n_frames: int,
    rng: np.random.Generator,
    stance: dict[str, np.ndarray],
    progress: np.ndarray | None = None,
    jitter: float = 0.01,
    cameras: tuple[int, ...] = (0,),
) -> dict[str, np.ndarray]:
    """(F,) sweep joint angles [rad]: a serpentine over the carpet, within joint limits.

    Yaw runs across +-72 deg (or the joint's limits) in rows; each row holds the
    camera's optical axis at one depression between 17 and 60 deg below the
    horizon, whatever the camera's mounting (the pitch joint's zero and sign
    are measured on the model). Other waist and head joints on the way to the
    camera wander slowly by a few degrees.

    ``progress`` (S,): where along the sweep, 0 .. 1, to sample it (default
    ``n_frames`` even steps); ``stance`` values then have S entries. ``jitter``
    [rad]: independent noise on every sample of yaw and pitch (0 for a
    continuous trajectory: the rows become a back-and-forth sweep at constant
    speed, as a joint stream records it). With several ``cameras`` (indices
    into ``robot.camera_names``) the rows cover each camera's 17..60 deg in
    turn (up to 6 rows per camera): a camera mounted lower looks at the carpet
    in the rows where the first one looks far.
    """
    yaw_name, pitch_name, others = sweep_joints(robot)
    yaw_limit = _yaw_amplitude(robot, yaw_name)
    probe = {k: v[:2] for k, v in stance.items()}
    probe[pitch_name] = np.array([0.0, 0.1])
    at_zero, at_probe = camera_depression(robot, probe, cameras[0])
    slope = (at_probe - at_zero) / 0.1  # depression per pitch angle, about +-1
    rows = max(len(cameras), min(6 * len(cameras), n_frames // 20))
    lo, hi = joint_limits(robot, pitch_name)
    depression_levels = _depression_levels(robot, probe, cameras, rows, at_zero, slope, (lo, hi))
    s, t = _sweep_positions(n_frames, rows, progress)
    count = len(s)
    row = np.minimum(s.astype(int), rows - 1)
    phase = s - row
    phase = np.where(row % 2 == 0, phase, 1.0 - phase)
    yaw = (2.0 * phase - 1.0) * yaw_limit + rng.normal(0.0, jitter, count)
    depression = depression_levels[row]
    if progress is not None:  # continuous: to the next row's level in the first tenth of it
        blend = np.clip((s - row) / 0.1, 0.0, 1.0)
        previous = depression_levels[np.maximum(row - 1, 0)]
        depression = previous + blend * (depression - previous)
    pitch = (depression - at_zero) / slope + rng.normal(0.0, jitter, count)
    if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
        pitch = np.clip(pitch, lo, hi)
    sweep = {yaw_name: yaw, pitch_name: pitch}
    sweep.update(_wander(robot, others, stance, t, rng))
    return sweep


def _yaw_amplitude(robot: RobotModel, yaw_name: str) -> float:
    """The yaw's half range [rad]: 1.25 rad (72 deg), or less within the joint's limits."""
    yaw_lo, yaw_hi = joint_limits(robot, yaw_name)
    return min(1.25, -yaw_lo if yaw_lo < 0 else 1.25, yaw_hi if yaw_hi > 0 else 1.25)


def _depression_levels(
    robot: RobotModel,
    probe: dict[str, np.ndarray],
    cameras: tuple[int, ...],
    rows: int,
    at_zero: float,
    slope: float,
    limits: tuple[float, float],
) -> np.ndarray:
    """(rows,) depressions of the first camera's optical axis, one per row [rad]: every
    camera's 0.3..1.05 rad in turn, as far as the pitch joint's ``limits`` reach."""
    lo, hi = limits
    low, high = 0.3, 1.05
    if len(cameras) > 1:  # in the first camera's depression: every camera's 0.3..1.05 rad
        shifts = [float(camera_depression(robot, probe, c)[0] - at_zero) for c in cameras]
        low, high = low - max(shifts), high - min(shifts)
    if np.isfinite(lo) and np.isfinite(hi) and hi > lo:  # rows the joint can reach
        reach = sorted((at_zero + slope * lo, at_zero + slope * hi))
        low, high = max(low, reach[0]), min(high, reach[1])
        if high <= low:
            low = high = float(np.clip(0.5 * (low + high), *reach))
    return np.linspace(low, high, rows)


def _sweep_positions(
    n_frames: int, rows: int, progress: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """(S,) position along the rows (row index + phase within the row) and (S,) the
    sweep's progress 0..1 of each sample."""
    if progress is None:
        return np.linspace(0.0, rows, n_frames, endpoint=False), np.linspace(0.0, 1.0, n_frames)
    t = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)
    return np.minimum(t * rows, rows - 1e-9), t


def _wander(
    robot: RobotModel,
    names: tuple[str, ...],
    stance: dict[str, np.ndarray],
    t: np.ndarray,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """The other joints' slow wander about the stance at progress ``t``: a few sines of
    random phase, +-0.1 rad, within the joints' limits."""
    wandering = {}
    for name in names:
        phases = rng.uniform(0.0, 2.0 * np.pi, 3)
        wander = sum(np.sin(2.0 * np.pi * (k + 1) * t + p) for k, p in enumerate(phases)) / 3.0
        lo, hi = joint_limits(robot, name)
        wandering[name] = np.clip(stance[name] + 0.1 * wander, lo, hi)
    return wandering
