"""Argument helpers shared by subcommands."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def add_robot_arguments(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """``--robot URDF|NAME`` and ``--config FILE``."""
    parser.add_argument(
        "--robot",
        required=required,
        default=None if required else "kidsize",
        help="URDF path or bundled robot name (kidsize)",
    )
    parser.add_argument("--config", default=None, help="robot config YAML (robot-config v1)")


def print_json(value: Any) -> None:
    """Print ``value`` as indented JSON on stdout."""
    json.dump(value, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")
