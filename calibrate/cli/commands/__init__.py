"""The ``ipmcal`` subcommands: each provides ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``; none imports another."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
