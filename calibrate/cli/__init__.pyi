"""The ``ipmcal`` command line."""

from calibrate.cli.main import COMMANDS, build_parser, main

__all__ = ["COMMANDS", "build_parser", "main"]
