"""Inverse perspective mapping: camera models, pixel <-> ground, the runtime mapper."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
