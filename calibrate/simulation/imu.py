"""The IMU of a simulated robot: mounted on the torso at the true offsets, and what
the dataset records of it (per-frame orientations with a filter's error, or raw
gyro and accelerometer samples for the EKF)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.torso import Track
from estimation.imu_log import ImuSamples
from estimation.imu_sim import ImuSpec, mounted, simulate_imu
from robot_description.model import RobotModel


def imu_track(
    robot: RobotModel, clean: dict[str, np.ndarray], x: np.ndarray, torso: Track
) -> Track:
    """``t -> R_world_imu(t) = R_world_torso(t) R_torso_imu``: the IMU frame of the
    augmented model at the offsets ``x`` [rad] (its mounting does not move with the
    joints: the first frame's noise-free readings ``clean`` place it)."""
    q_mount = robot.configuration({k: v[:1] for k, v in clean.items()}, x)
    kin = robot.torso_kinematics(q_mount)
    R_torso_imu = Rotation.from_matrix(kin.R_torso_imu[0])
    return mounted(torso, R_torso_imu)


def record_imu(
    settings: SimulationSettings,
    imu: Track,
    clean_quaternions: np.ndarray,
    duration: float,
    rng: np.random.Generator,
) -> tuple[ImuSamples | None, np.ndarray | None]:
    """What the dataset holds of the IMU: (raw samples, None) with ``orientation='imu'``
    (a BMI088 at ``imu_rate`` over ``duration`` [s]), else (None, (F, 4) per-frame
    orientations): the true ``clean_quaternions`` (F, 4) (x, y, z, w) with an error
    of ``orientation_noise_deg`` in roll and pitch, as a robot's filter gives."""
    if settings.orientation == "imu":
        imu_stamps = np.arange(0.0, duration, 1.0 / settings.imu_rate)
        return simulate_imu(imu, imu_stamps, ImuSpec(), rng), None
    n = len(clean_quaternions)
    error = Rotation.from_euler(
        "xy", rng.normal(0.0, math.radians(settings.orientation_noise_deg), (n, 2))
    )
    return None, (Rotation.from_quat(clean_quaternions) * error).as_quat()
