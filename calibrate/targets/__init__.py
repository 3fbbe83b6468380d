"""Calibration targets: what the robot's camera sees, with known geometry.

Each target is a folder (``carpet/``, ``field/``) behind one protocol
(:mod:`calibrate.targets.base`) and one registry line (:mod:`calibrate.registry`).
"""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
