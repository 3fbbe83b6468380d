"""A package's public face, read from its ``__init__.pyi`` and imported on first use.

Every ipmcal package lists its public names once, as explicit imports plus
``__all__`` in ``__init__.pyi`` (what readers and type checkers see). Its
``__init__.py`` is the same three lines::

    from robot_description.plumbing.faces import attach_stub

    __getattr__, __dir__, __all__ = attach_stub(__name__, __file__)

A name is imported from its module the first time it is asked for, so
importing a package (or starting the ``ipmcal`` command line) does not pull in
Pinocchio, OpenCV, SciPy or matplotlib.
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _names(stub: Path, package: str) -> tuple[dict[str, tuple[str, str]], list[str] | None]:
    """{public name: (module, name there)} and ``__all__`` of a face stub."""
    origin: dict[str, tuple[str, str]] = {}
    listed: list[str] | None = None
    for node in ast.parse(stub.read_text(encoding="utf-8"), str(stub)).body:
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{module}" if module else base
            for alias in node.names:
                origin[alias.asname or alias.name] = (module, alias.name)
        elif isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            listed = list(ast.literal_eval(node.value))
    return origin, listed


def attach_stub(
    package: str, init_file: str
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package`` from the ``__init__.pyi`` beside
    ``init_file``; ``__all__`` is the stub's, else every name it imports."""
    origin, listed = _names(Path(init_file).with_suffix(".pyi"), package)
    missing = sorted(set(listed or ()) - set(origin))
    if missing:
        raise ImportError(f"{package}: __all__ names {missing}, which __init__.pyi does not import")

    def __getattr__(name: str) -> Any:
        if name not in origin:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, attribute = origin[name]
        value = getattr(importlib.import_module(module), attribute)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *origin})

    return __getattr__, __dir__, list(listed if listed is not None else origin)
