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


def offsets_json(offsets: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """Offsets (code units) -> ``{"offsets_deg": {angle: deg}}``, plus ``"offsets_m":
    {length: m}`` when there are camera position offsets, for JSON."""
    from robot_description.offsets import split_by_unit

    angles, lengths = split_by_unit(offsets)
    return {"offsets_deg": angles, **({"offsets_m": lengths} if lengths else {})}


def print_json(value: Any) -> None:
    """Print ``value`` as indented JSON on stdout."""
    json.dump(value, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


def show(outcome: Any, as_json: bool) -> None:
    """Print a target step's :class:`~calibrate.targets.base.Outcome`: its lines, or its
    mapping as JSON."""
    if as_json:
        print_json(dict(outcome.mapping))
    else:
        for line in outcome.lines:
            print(line)


def fixed_offsets(text: str | None, path: str | None) -> dict[str, float] | None:
    """``--fix`` / ``--fix-from`` -> offset name -> held value [rad], lengths [m] (None:
    none held); ``--fix NAME=VALUE`` gives degrees, or metres for a length."""
    from robot_description.exceptions import OffsetError
    from robot_description.offsets import (
        check_offset_names,
        from_file_unit,
        is_length,
        read_offsets,
    )

    if text is None and path is None:
        return None
    known = read_offsets(path) if path is not None else {}
    if text is None:
        return known
    fixed: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        name, _, value = part.partition("=")
        name = name.strip()
        if value.strip():
            try:
                number = float(value)
            except ValueError:
                number = math.nan
            if not math.isfinite(number):
                unit = "METRES" if is_length(name) else "DEGREES"
                raise OffsetError(f"--fix {part}: expected NAME={unit}, got {value.strip()!r}")
            fixed[name] = from_file_unit(name, number)
        elif path is not None:
            if name not in known:
                raise OffsetError(
                    f"--fix {name}: not in --fix-from {path} (it has {', '.join(known)})"
                )
            fixed[name] = known[name]
        else:
            fixed[name] = 0.0
    check_offset_names(fixed, "--fix")
    if not fixed:
        raise OffsetError("--fix: no offset named")
    return fixed


def refuse_foreign_options(
    args: argparse.Namespace,
    target: str,
    groups: Mapping[str, tuple[tuple[str, ...], list[argparse.Action]]],
) -> None:
    """Refuse the options given of the groups ``target`` does not take (``groups``: each
    group's targets and argparse actions): they would be ignored."""
    from calibrate.exceptions import CalibrationError

    foreign = [(names, actions) for names, actions in groups.values() if target not in names]
    given = [
        _shown(action, getattr(args, action.dest))
        for _, actions in foreign
        for action in actions
        if getattr(args, action.dest, action.default) != action.default
    ]
    if given:
        others = [name for names, actions in foreign for name in names]
        raise CalibrationError(
            f"{args.dataset}: a {target} dataset (target: {target}); {', '.join(given)} "
            f"apply to {' and '.join(others)} datasets only"
        )


def _shown(action: argparse.Action, value: Any) -> str:
    """An option as given: ``--paper``, ``--residual image``, ``--refine/--no-refine``."""
    if isinstance(action, argparse.BooleanOptionalAction):
        return "/".join(action.option_strings)
    if action.nargs == 0:
        return action.option_strings[0]
    return f"{action.option_strings[0]} {value}"
