"""The ``ipmcal`` command line."""

from calibrate.cli.program import COMMANDS, build_parser, main

__all__ = ["COMMANDS", "build_parser", "main"]
