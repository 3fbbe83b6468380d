"""Errors of the orientation estimation layer."""

from __future__ import annotations

from robot_description.plumbing.errors import IpmcalError


class EstimationError(IpmcalError):
    """Base class of errors in IMU data and orientation estimation."""


class ImuDataError(EstimationError):
    """IMU samples that cannot be used: non-monotonic stamps, bad columns, bad file."""


class OutOfRangeError(EstimationError):
    """A requested stamp outside the time span the IMU covers."""


class EstimationConfigError(EstimationError):
    """A filter or sensor setting that is out of range (negative noise, bad shape, ...)."""


class ImuGapWarning(UserWarning):
    """The IMU log has gaps longer than the allowed limit (the filter coasts on the gyro)."""


class OrientationTrackError(EstimationError):
    """An orientation track or quaternion table with bad shape or values."""
