"""The calibration targets by name: ``dataset.yaml``'s ``target:`` -> the target object.

Each target is one line of :data:`TARGETS` (its name and where its object lives);
it is imported the first time it is asked for, so listing the names (the
``--target`` choices) costs nothing at the command line's start.
:func:`register` adds a target at run time (a plug-in, a test's toy target).
"""

from __future__ import annotations

import importlib
from typing import Any

from calibrate.exceptions import CalibrationError

#: A target object (:class:`calibrate.targets.base.Target`; the registry knows none of them).
Target = Any

#: name -> "module:attribute" of the target object
TARGETS: dict[str, str] = {
    "carpet": "calibrate.targets.carpet.target:CARPET",
    "field": "calibrate.targets.field.target:FIELD",
}
#: targets given as objects (:func:`register`), and the built-in ones once imported
_LOADED: dict[str, Target] = {}

#: The target of a dataset whose dataset.yaml names none.
DEFAULT_TARGET = "carpet"


def names() -> tuple[str, ...]:
    """Every target's name, the built-in ones first."""
    return (*TARGETS, *(n for n in _LOADED if n not in TARGETS))


def get(name: str) -> Target:
    """The target called ``name``; :class:`CalibrationError` naming the valid ones."""
    if name in _LOADED:
        return _LOADED[name]
    if name not in TARGETS:
        raise CalibrationError(f"target {name!r} unknown; valid: {', '.join(names())}")
    module, _, attribute = TARGETS[name].partition(":")
    target = getattr(importlib.import_module(module), attribute)
    _LOADED[name] = target
    return target


def register(target: Target) -> None:
    """Add ``target`` under its ``name`` (replacing a registered one of that name)."""
    _LOADED[target.name] = target


def unregister(name: str) -> None:
    """Remove a target added by :func:`register` (a built-in one is only forgotten)."""
    _LOADED.pop(name, None)
