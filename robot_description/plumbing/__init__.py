"""Shared plumbing of every ipmcal package: the error base class, atomic file output,
text and YAML read safely, numbers in files and messages."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
