"""Argument helpers shared by subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping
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


def add_json_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--json``: print ``what`` as one JSON object on stdout instead of the text lines."""
    parser.add_argument("--json", action="store_true", help=f"print {what} as JSON")


def degrees(offsets: Mapping[str, float]) -> dict[str, float]:
    """Offsets [rad] -> {name: degrees} for printing and JSON."""
    return {name: math.degrees(float(value)) for name, value in offsets.items()}


def print_json(value: Any) -> None:
    """Print ``value`` as indented JSON on stdout."""
    json.dump(value, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")
