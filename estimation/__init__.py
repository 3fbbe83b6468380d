"""Torso orientation from the IMU: log I/O, simulation, EKF and orientation tracks."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .ekf import EkfConfig, OrientationEKF, estimate_orientation, quaternion_from_accel
    from .exceptions import (
        EstimationConfigError,
        EstimationError,
        ImuDataError,
        ImuGapWarning,
        OrientationTrackError,
        OutOfRangeError,
    )
    from .imu_log import IMU_COLUMNS, ImuSamples, read_imu_csv, write_imu_csv
    from .imu_sim import (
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
    from .orientation import (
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


#: Each re-export's module: imported on first use, so that importing the package (or the
#: ``ipmcal`` command line) does not pull in Pinocchio, OpenCV, SciPy and matplotlib.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "estimation.ekf": (
        "EkfConfig",
        "OrientationEKF",
        "estimate_orientation",
        "quaternion_from_accel",
    ),
    "estimation.exceptions": (
        "EstimationConfigError",
        "EstimationError",
        "ImuDataError",
        "ImuGapWarning",
        "OrientationTrackError",
        "OutOfRangeError",
    ),
    "estimation.imu_log": ("IMU_COLUMNS", "ImuSamples", "read_imu_csv", "write_imu_csv"),
    "estimation.imu_sim": (
        "GRAVITY_WORLD",
        "STANDARD_GRAVITY",
        "ImuSpec",
        "ImuTruth",
        "MountedOrientation",
        "PivotAcceleration",
        "SwayMotion",
        "angular_velocity",
        "mounted",
        "pivot_acceleration",
        "simulate_imu",
        "simulate_imu_with_truth",
        "standing_sway",
    ),
    "estimation.orientation": (
        "OrientationTrack",
        "frames_orientation_table",
        "roll_pitch",
        "roll_pitch_jacobian",
    ),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})
