"""Calibration targets: what the robot's camera sees, with known geometry."""

from calibrate.registry import DEFAULT_TARGET, get, names, register, unregister
from calibrate.targets.base import Calibrated, Outcome, Session, SimulationRequest, Target

__all__ = [
    "DEFAULT_TARGET",
    "Calibrated",
    "Outcome",
    "Session",
    "SimulationRequest",
    "Target",
    "get",
    "names",
    "register",
    "unregister",
]
