"""The solve room: the Problem protocol, outlier rule, solvers, offset selection, latency."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
