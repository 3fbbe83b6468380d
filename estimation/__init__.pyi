"""Torso orientation from the IMU: log I/O, simulation, EKF and orientation tracks."""

from estimation.ekf import EkfConfig, OrientationEKF, estimate_orientation, quaternion_from_accel
from estimation.exceptions import (
    EstimationConfigError,
    EstimationError,
    ImuDataError,
    ImuGapWarning,
    OrientationTrackError,
    OutOfRangeError,
)
from estimation.imu_log import IMU_COLUMNS, ImuSamples, read_imu_csv, write_imu_csv
from estimation.imu_sim import (
    GRAVITY_WORLD,
    STANDARD_GRAVITY,
    ImuSpec,
    ImuTruth,
    MountedOrientation,
    PivotAcceleration,
    SwayMotion,
    angular_velocity,
    mounted,
    pivot_acceleration,
    simulate_imu,
    simulate_imu_with_truth,
    standing_sway,
)
from estimation.orientation import (
    OrientationTrack,
    frames_orientation_table,
    roll_pitch,
    roll_pitch_jacobian,
)

__all__ = [
    "GRAVITY_WORLD",
    "IMU_COLUMNS",
    "STANDARD_GRAVITY",
    "EkfConfig",
    "EstimationConfigError",
    "EstimationError",
    "ImuDataError",
    "ImuGapWarning",
    "ImuSamples",
    "ImuSpec",
    "ImuTruth",
    "MountedOrientation",
    "OrientationEKF",
    "OrientationTrack",
    "OrientationTrackError",
    "OutOfRangeError",
    "PivotAcceleration",
    "SwayMotion",
    "angular_velocity",
    "estimate_orientation",
    "frames_orientation_table",
    "mounted",
    "pivot_acceleration",
    "quaternion_from_accel",
    "read_imu_csv",
    "roll_pitch",
    "roll_pitch_jacobian",
    "simulate_imu",
    "simulate_imu_with_truth",
    "standing_sway",
    "write_imu_csv",
]
