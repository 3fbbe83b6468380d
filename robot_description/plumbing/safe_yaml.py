"""YAML read safely: bounded in size, nodes and depth, no duplicate keys, one-line errors."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from robot_description.plumbing.text import read_text

#: Largest YAML file [bytes] (configs, dataset.yaml, carpet.yaml, camera files).
MAX_YAML_BYTES = 32 << 20
#: Most YAML nodes a document may expand to (aliases counted at every use): a
#: 120-marker carpet has about 600; "billion laughs" would have 10^9.
MAX_YAML_NODES = 200_000
#: Deepest YAML nesting accepted (real files nest 3 or 4 levels).
MAX_YAML_DEPTH = 64


def _one_line(text: str) -> str:
    return " ".join(text.replace("\t", "\\t").split())


def yaml_error_message(exc: Exception, name: str, text: str | None = None) -> str:
    """One line for a PyYAML error: ``NAME: not valid YAML at line L, column C: what``."""
    import yaml

    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    where = f"{name}: not valid YAML{where}"
    problem = str(getattr(exc, "problem", None) or exc)
    if problem.startswith("could not determine a constructor for the tag"):
        tag = problem.split("'")[1] if "'" in problem else problem
        tag = tag.replace("tag:yaml.org,2002:", "!!")
        return f"{where}: tag '{tag}' is not allowed (plain YAML only; nothing is run)"
    detail = _one_line(problem)
    if mark is not None and text is not None:
        lines = text.split("\n")
        line = lines[mark.line] if mark.line < len(lines) else ""
        if "\t" in line[: mark.column + 1]:
            detail += " (a tab: YAML indents with spaces, not tabs)"
    elif "\\t" in detail:
        detail += " (YAML indents with spaces, not tabs)"
    context = getattr(exc, "context", None)
    context_mark = getattr(exc, "context_mark", None)
    if context and isinstance(exc, yaml.MarkedYAMLError):
        at = f" at line {context_mark.line + 1}" if context_mark is not None else ""
        detail += f" ({_one_line(context)}{at})"
    return f"{where}: {detail}"


def _check_yaml_size(node: Any, name: str, error: Callable[[str], Exception]) -> None:
    """Refuse documents whose aliases expand beyond MAX_YAML_NODES, recursive aliases
    and nesting deeper than MAX_YAML_DEPTH (before anything is constructed)."""
    import yaml

    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(node: Any, depth: int) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        line = node.start_mark.line + 1
        if key in active:
            raise error(f"{name}:{line}: recursive YAML alias (a node containing itself)")
        if depth > MAX_YAML_DEPTH:
            raise error(f"{name}:{line}: YAML nested deeper than {MAX_YAML_DEPTH} levels")
        active.add(key)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            total += sum(size(child, depth + 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            total += sum(size(k, depth + 1) + size(v, depth + 1) for k, v in node.value)
        active.discard(key)
        if total > MAX_YAML_NODES:
            raise error(
                f"{name}:{line}: YAML expands to more than {MAX_YAML_NODES} values "
                f"(anchors/aliases '&'/'*' repeating data: an alias bomb?)"
            )
        sizes[key] = total
        return total

    size(node, 0)


def _flow_depth(text: str) -> int:
    """The deepest nesting of '[' / '{' in ``text`` (brackets in strings count too: an
    upper bound). libyaml's parser crashes on ~100000 nested '['; PyYAML's
    pure-Python parser raises RecursionError, slowly."""
    if text.count("[") + text.count("{") <= MAX_YAML_DEPTH:
        return 0
    import numpy as np

    codes = np.frombuffer(text.encode("utf-32-le"), dtype=np.uint32)
    step = np.isin(codes, (ord("["), ord("{"))).astype(np.int64)
    step -= np.isin(codes, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


def _loader_class(fast: bool) -> type:
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader) if fast else yaml.SafeLoader
    if base in _LOADERS:
        return _LOADERS[base]

    class Loader(base):  # type: ignore[misc,valid-type]
        """Safe YAML (no tags beyond plain YAML), unique and hashable keys, bounded size."""

        ipmcal_name = "<yaml>"
        ipmcal_error: Callable[[str], Exception] = ValueError

        def get_single_data(self) -> Any:
            node = self.get_single_node()
            if node is None:
                return None
            _check_yaml_size(node, self.ipmcal_name, self.ipmcal_error)
            return self.construct_document(node)

        def construct_object(self, node: Any, deep: bool = False) -> Any:
            # typed scalars (``!!float abc``, ``!!int abc``, ``!!timestamp 2001-13-45``,
            # ``!!bool maybe``) raise plain ValueError/KeyError in PyYAML's constructors
            try:
                return super().construct_object(node, deep=deep)
            except _YAMLNamedError:
                raise  # already named: an inner node, or a duplicate key
            except _CONSTRUCTOR_ERRORS as exc:
                raise _YAMLValueError(self.ipmcal_name, node, exc) from None

    def construct_mapping(loader: Any, node: Any, deep: bool = False) -> Any:
        # PyYAML keeps the last of duplicate keys silently
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=True)
            where = f"{loader.ipmcal_name}:{key_node.start_mark.line + 1}"
            try:
                duplicate = key in seen
            except TypeError:
                raise _YAMLNamedError(
                    f"{where}: a {type(key).__name__} cannot be a mapping key"
                ) from None
            if duplicate:
                raise _YAMLNamedError(f"{where}: duplicate key {key!r}")
            seen.add(key)
        return yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep=deep)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping)
    _LOADERS[base] = Loader
    return Loader


_LOADERS: dict[type, type] = {}


#: What PyYAML's constructors raise on a typed value they cannot build.
_CONSTRUCTOR_ERRORS = (ValueError, KeyError, TypeError, AttributeError, IndexError, ArithmeticError)


class _YAMLNamedError(Exception):
    """A problem found while constructing, with its one-line message (internal: parse_yaml
    raises the caller's error class with it)."""


class _YAMLValueError(_YAMLNamedError):
    """A typed YAML value that its tag's constructor cannot build (internal)."""

    def __init__(self, name: str, node: Any, exc: Exception) -> None:
        tag = str(node.tag).replace("tag:yaml.org,2002:", "!!")
        value = node.value if isinstance(node.value, str) else type(node.value).__name__
        value = value if len(value) <= 40 else f"{value[:20]}...({len(value)} characters)"
        # PyYAML's own failures (a regex that did not match) say nothing to a user
        plain = isinstance(exc, ValueError | ArithmeticError) and not isinstance(exc, KeyError)
        reason = _one_line(str(exc)) if plain else "not a value of that type"
        reason = reason if len(reason) <= 120 else reason[:117] + "..."
        super().__init__(
            f"{name}:{node.start_mark.line + 1}: value {value!r} is not a valid {tag} ({reason})"
        )


def parse_yaml(
    text: str, error: Callable[[str], Exception], name: str = "<yaml>", fast: bool = False
) -> Any:
    """Parse YAML text safely: plain YAML only (no ``!!python/...`` tags, nothing runs),
    unique keys, aliases bounded (MAX_YAML_NODES), nesting bounded (MAX_YAML_DEPTH).

    ``fast`` uses libyaml's parser when PyYAML has it (several times faster on big
    files). Every problem raises ``error`` with one line naming ``name``, line and column.
    """
    import yaml

    depth = _flow_depth(text)
    if depth > 16 * MAX_YAML_DEPTH:
        raise error(f"{name}: YAML nested deeper than {MAX_YAML_DEPTH} levels ('[' / '{{')")
    if depth > MAX_YAML_DEPTH:
        fast = False  # libyaml recurses on the C stack: let the Python parser refuse it
    loader = None
    try:
        loader = _loader_class(fast)(text)  # the reader checks the characters here
        loader.ipmcal_name = name
        loader.ipmcal_error = error
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise error(yaml_error_message(exc, name, text)) from None
    except _YAMLNamedError as exc:
        raise error(str(exc)) from None
    except RecursionError:
        raise error(f"{name}: YAML nested deeper than {MAX_YAML_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(
    path: str | os.PathLike[str],
    error: Callable[[str], Exception],
    name: str | None = None,
    fast: bool = False,
) -> Any:
    """Read and parse a YAML file (:func:`read_text` + :func:`parse_yaml`).

    Unreadable or non-UTF-8 files, files over MAX_YAML_BYTES and malformed,
    unsafe or oversized YAML raise ``error`` with one line naming the file
    (``name``, default the path) and, for YAML problems, the line and column.
    """
    name = str(path) if name is None else name
    text = read_text(path, error, name, max_bytes=MAX_YAML_BYTES)
    return parse_yaml(text, error, name, fast=fast)
