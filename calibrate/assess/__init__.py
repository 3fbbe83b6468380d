"""The assess room: standard errors, held-out validation, the self-check, per-camera results."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
