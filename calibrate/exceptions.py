"""Errors of the calibration layer (carpet, datasets, problem, solvers)."""

from __future__ import annotations

from robot_description.exceptions import IpmcalError


class CalibrationError(IpmcalError):
    """Base class of errors in calibration data and calibration runs."""


class CarpetError(CalibrationError):
    """A carpet layout that is malformed."""


class DatasetError(CalibrationError):
    """A dataset that breaks the dataset v1 contract; the message names file, line or key."""


class DetectionError(CalibrationError):
    """Marker detection cannot run (missing images, unreadable files)."""


class RenderError(CalibrationError):
    """Rendering parameters that cannot work (pose, supersampling, texel size)."""


class ObservabilityError(CalibrationError):
    """An offset set that the data cannot constrain."""


class ImplausibleResultError(CalibrationError):
    """A calibration whose offsets are beyond the plausibility limit."""
