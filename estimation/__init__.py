"""Torso orientation from the IMU: log I/O, simulation, EKF and orientation tracks."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
