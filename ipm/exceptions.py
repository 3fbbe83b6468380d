"""Errors of the inverse perspective mapping layer."""

from __future__ import annotations

from robot_description.plumbing.errors import IpmcalError


class IpmError(IpmcalError):
    """Base class of errors in camera models and pixel <-> ground mapping."""


class CameraModelError(IpmError):
    """A camera model that is malformed: missing key, wrong shape, non-finite value."""


class RayMissesGroundError(IpmError):
    """A pixel whose ray does not hit the ground plane in front of the camera."""


class UndistortionError(IpmError):
    """A pixel with no undistorted ray in the valid domain of the distortion model."""


class IpmInputError(IpmError):
    """An argument array with the wrong shape, dtype, index range or non-finite values."""
