"""Errors of the robot description layer.

Every error carries its context (file, key, the bad name and the valid ones) in
its message, so the CLI can print it as it is, without a traceback.
"""

from __future__ import annotations

from collections.abc import Iterable

from robot_description.plumbing.errors import IpmcalError, close_names


class RobotDescriptionError(IpmcalError):
    """Base class of errors about a robot description (URDF, robot config, offsets)."""


class UrdfParseError(RobotDescriptionError):
    """The URDF text is not well-formed XML, or not a URDF."""

    def __init__(self, source: str, detail: str, line: int | None = None) -> None:
        self.source = source
        self.line = line
        where = f"{source}:{line}" if line is not None else source
        super().__init__(f"{where}: {detail}")


class UnknownNameError(RobotDescriptionError):
    """A frame, link or joint name that does not exist in the robot."""

    def __init__(self, kind: str, name: str, valid: Iterable[str], where: str = "") -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        hint = ", ".join(close_names(name, self.valid))
        prefix = f"{where}: " if where else ""
        super().__init__(f"{prefix}{kind} '{name}' does not exist; close names: {hint}")


class JointVectorError(RobotDescriptionError):
    """A joint vector or joint table with the wrong length, or non-finite values."""


class OffsetError(RobotDescriptionError):
    """An offset that cannot be applied (unknown name, non-revolute joint, bad file)."""


class RobotConfigError(RobotDescriptionError):
    """A robot config that is malformed, or a role that cannot be detected."""
