"""Errors of the calibration layer (carpet, datasets, problem, solvers)."""

from __future__ import annotations

from robot_description.plumbing.errors import IpmcalError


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


class BagError(CalibrationError):
    """A ROS 2 bag that cannot be turned into a dataset (``ipmcal from-bag``)."""


class BagReadError(BagError):
    """A bag (or one of its messages) that cannot be opened or decoded."""


class BagTopicError(BagError):
    """A topic that is missing or ambiguous; the message lists the topics in the bag."""


class BagMessageError(BagError):
    """Message content that cannot be used (image encoding, sizes, stamps, array lengths)."""


class BagMessageTypeError(BagMessageError):
    """A topic whose message type is not the one its role needs."""


class BagJointError(BagError):
    """JointState names that do not match the robot's URDF (unknown or missing joints)."""


class BagPairingError(BagError):
    """Images without joint states or IMU samples close enough in time."""
