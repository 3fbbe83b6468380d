"""Simulated sessions shared by every target: robot motion, IMU and joint streams,
projection of known ground points, false detections, the dataset and its writer."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
