"""The library's import graph: no cycles, the packages in their order, commands that do
not import each other, targets that live in their own folders.

The graph is read from the source with ``ast``: every import a module makes when it
runs (at the top or inside a function; not those under ``if TYPE_CHECKING:``, which
never run), with ``from package import Name`` resolved through the package's face
(its ``__init__.pyi``) to the module that defines ``Name``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import pytest

from tests.conftest import REPO

PACKAGES = ("robot_description", "ipm", "estimation", "calibrate")
#: Which packages each may import (data flows robot_description -> ipm -> calibrate;
#: estimation feeds orientation in).
ALLOWED = {
    "robot_description": set(),
    "ipm": {"robot_description"},
    "estimation": {"robot_description"},
    "calibrate": {"robot_description", "ipm", "estimation"},
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def _modules() -> dict[str, Path]:
    return {
        _module_name(p): p
        for package in PACKAGES
        for p in (REPO / package).rglob("*.py")
        if "__pycache__" not in p.parts
    }


@cache
def _face(package: str) -> dict[str, str]:
    """{public name: defining module} of a package's ``__init__.pyi`` (empty: none)."""
    modules = _modules()
    path = modules.get(package)
    stub = None if path is None else path.with_suffix(".pyi")
    if stub is None or not stub.is_file():
        return {}
    names = {}
    for node in ast.parse(stub.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                names[alias.asname or alias.name] = node.module
    return names


def _runtime_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements of ``tree`` that run (not under ``if TYPE_CHECKING:``)."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _resolve(module: str, importer: str, level: int) -> str:
    if not level:
        return module
    base = importer.rsplit(".", level - (1 if _modules()[importer].name == "__init__.py" else 0))
    return ".".join([base[0], module] if module else [base[0]])


@cache
def import_graph() -> dict[str, set[str]]:
    """{module: the library modules it imports when it runs}."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        edges: set[str] = set()
        for node in _runtime_imports(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                source = _resolve(node.module or "", name, node.level)
                targets = []
                for alias in node.names:
                    inner = f"{source}.{alias.name}"
                    if inner in modules:  # a submodule
                        targets.append(inner)
                    elif alias.name in _face(source):  # a name of the package's face
                        targets.append(_face(source)[alias.name])
                    else:
                        targets.append(source)
            edges |= {t for t in targets if t in modules and t != name}
        graph[name] = edges
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_is_read() -> None:
    graph = import_graph()
    assert len(graph) > 100
    assert "calibrate.solve.solvers" in graph["calibrate.pipeline"]
    # a name taken from a face is an edge to the module that defines it
    assert "robot_description.plumbing.errors" in graph["calibrate.exceptions"]


def test_no_import_cycles() -> None:
    assert _cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("package", PACKAGES)
def test_packages_import_only_those_below_them(package: str) -> None:
    bad = sorted(
        (module, target)
        for module, targets in import_graph().items()
        if module.split(".")[0] == package
        for target in targets
        if target.split(".")[0] not in {package, *ALLOWED[package]}
    )
    assert bad == []


def test_no_command_imports_another() -> None:
    prefix = "calibrate.cli.commands."
    bad = sorted(
        (module, target)
        for module, targets in import_graph().items()
        if module.startswith(prefix)
        for target in targets
        if target.startswith(prefix)
    )
    assert bad == []


def test_the_library_does_not_import_the_command_line() -> None:
    bad = sorted(
        (module, target)
        for module, targets in import_graph().items()
        if not module.startswith("calibrate.cli")
        for target in targets
        if target.startswith("calibrate.cli")
    )
    assert bad == []


def test_the_field_lives_in_its_own_folder() -> None:
    """Only the field's own modules import it (the registry names it by a string)."""
    folder = "calibrate.targets.field"
    outside = sorted(
        (module, imported)
        for module, targets in import_graph().items()
        if not module.startswith(folder)
        for imported in targets
        if imported.startswith(folder)
    )
    assert outside == []


def test_targets_are_peers() -> None:
    """No target imports another target's modules."""

    def target_of(module: str) -> str | None:
        parts = module.split(".")
        is_target = parts[:2] == ["calibrate", "targets"] and len(parts) > 3
        return parts[2] if is_target else None

    bad = sorted(
        (module, imported)
        for module, targets in import_graph().items()
        if target_of(module)
        for imported in targets
        if target_of(imported) not in (None, target_of(module))
    )
    assert bad == []


def test_nothing_outside_the_targets_asks_which_target() -> None:
    """No ``if target == "field"`` outside calibrate/targets/: the registry decides."""
    asks = []
    for module, path in _modules().items():
        if module.startswith("calibrate.targets.") or not module.startswith("calibrate"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Compare) or "target" not in ast.unparse(node):
                continue
            names = [c.value for c in (node.left, *node.comparators) if isinstance(c, ast.Constant)]
            if any(name in ("carpet", "field") for name in names):
                asks.append(f"{module}:{node.lineno}: {ast.unparse(node)}")
    assert asks == []


def test_the_session_imports_no_target() -> None:
    """The session's modules name their target through the registry only: the target
    reads and writes its part of a dataset, a bag import is given its point layout."""
    allowed = "calibrate.targets.registry"
    bad = sorted(
        (module, imported)
        for module, targets in import_graph().items()
        if module == "calibrate.session" or module.startswith("calibrate.session.")
        for imported in targets
        if imported.startswith("calibrate.targets") and imported != allowed
    )
    assert bad == []
