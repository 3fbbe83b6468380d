"""Xacro expansion without a ROS install, and the package path behind ``$(find)``.

Most robot descriptions are xacro (``*.urdf.xacro``). :func:`expand_xacro`
expands one with the ``xacro`` package from PyPI. That package resolves
``$(find pkg)`` through ``ament_index_python``, which PyPI does not have, so
this module swaps in its own package search (:func:`find_package`), over, in
this order:

1. the directories given by :func:`set_package_paths` (``ipmcal --package-path``);
2. ``ROS_PACKAGE_PATH`` (ROS 1 semantics: each entry is searched recursively
   for ``package.xml``, without descending into a package found);
3. ``AMENT_PREFIX_PATH`` (ROS 2 install prefixes: package ``p`` is ``<prefix>/share/p``).

``package://pkg/...`` is resolved the same way where xacro opens a file
(``<xacro:include>``, ``xacro.load_yaml``). A ``$(find)`` of a package that
is not found only fails where xacro needs the file; elsewhere (mesh paths,
plugin parameters) it is written back as ``package://pkg`` and never stops a
model from loading: ipmcal needs the kinematics only.

Why ``xacro`` plus this resolver and not ``xacrodoc``: xacrodoc resolves
relative ``<xacro:include>`` files against the working directory instead of
the including file, fails on mesh ``package://`` URLs of unknown packages
unless told not to, cannot read ``AMENT_PREFIX_PATH`` without
``ament_index_python``, keeps a process-wide package cache that grows with
every file, and pulls ``rospkg``/``catkin_pkg`` in (see docs/robot-config.md).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import threading
import xml.etree.ElementTree as ET
import xml.parsers.expat
from collections.abc import Iterator, Sequence
from pathlib import Path

import xacro
from xacro import substitution_args

from robot_description.exceptions import UrdfParseError
from robot_description.plumbing.text import TextDecodeError, decode_text

log = logging.getLogger(__name__)

#: Directories set by the CLI (``--package-path``), searched before the environment.
_package_paths: tuple[Path, ...] = ()

#: Stands in for the path of a package ``$(find)`` could not find; written back
#: as ``package://<pkg>`` when the document expands without needing the file.
_MISSING = "ipmcal-unknown-package://"
_MISSING_RE = re.compile(r"(?:file://)?" + re.escape(_MISSING) + r"([^/\s\"'<>]+)")

#: Files that make ROS tools skip a directory (and everything below it).
_IGNORE_MARKERS = ("CATKIN_IGNORE", "COLCON_IGNORE", "AMENT_IGNORE")

#: xacro keeps its state (file stack, patched functions) in module globals.
_lock = threading.Lock()


class XacroError(UrdfParseError):
    """A xacro file that cannot be expanded (syntax, undefined name, missing file or package)."""


class UnexpandedXacroError(XacroError):
    """A file not named ``*.xacro`` that holds xacro (``${...}``, ``$(...)``, ``<xacro:...>``)."""

    def __init__(self, source: str, line: int, snippet: str) -> None:
        self.source = source
        self.line = line
        # not UrdfParseError's "file:line: detail" layout: the message leads with what it is
        Exception.__init__(
            self,
            f"this looks like xacro: {source}: line {line} has '{snippet}'; "
            "give the .xacro file (ipmcal expands it) or expand it first",
        )


def set_package_paths(paths: Sequence[str | Path]) -> None:
    """Set the directories searched first for ROS packages (process-wide; the CLI sets it).

    Each directory is a package itself or holds packages anywhere below it.
    """
    resolved = []
    for entry in paths:
        path = Path(entry).expanduser()
        if not path.is_dir():
            raise XacroError(str(entry), "--package-path: no such directory")
        resolved.append(path.resolve())
    global _package_paths
    _package_paths = tuple(resolved)


def package_paths() -> tuple[Path, ...]:
    """The directories set by :func:`set_package_paths`."""
    return _package_paths


def is_xacro_file(path: str | Path) -> bool:
    """True for a file that ipmcal expands with xacro (named ``*.xacro``)."""
    return str(path).endswith(".xacro")


def _env_paths(name: str) -> list[Path]:
    return [Path(p) for p in os.environ.get(name, "").split(os.pathsep) if p]


def _package_name(directory: Path) -> str:
    """A package's name: ``<name>`` of its package.xml, else the directory's basename."""
    try:
        name = (ET.parse(directory / "package.xml").getroot().findtext("name") or "").strip()
    except (OSError, ET.ParseError):
        name = ""
    return name or directory.name


def _crawl(root: Path) -> dict[str, Path]:
    """Packages at or below ``root``, by name (ROS_PACKAGE_PATH semantics; first one wins)."""
    if (root / "package.xml").is_file():
        return {_package_name(root): root}
    found: dict[str, Path] = {}
    seen: set[str] = set()  # real paths walked: symlink loops end here
    for dirpath, dirnames, filenames in os.walk(root, followlinks=True):
        real = os.path.realpath(dirpath)
        if real in seen or any(marker in filenames for marker in _IGNORE_MARKERS):
            dirnames.clear()
            continue
        seen.add(real)
        if "package.xml" in filenames and Path(dirpath) != root:
            found.setdefault(_package_name(Path(dirpath)), Path(dirpath))
            dirnames.clear()  # a package's subdirectories are not packages
            continue
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
    return found


class PackageFinder:
    """Finds ROS packages on the package path; crawls each root once, when first needed."""

    def __init__(self) -> None:
        self.roots: list[Path] = [*_package_paths, *_env_paths("ROS_PACKAGE_PATH")]
        self.prefixes: list[Path] = _env_paths("AMENT_PREFIX_PATH")
        self._crawled: dict[Path, dict[str, Path]] = {}

    def find(self, name: str) -> Path | None:
        """The directory of package ``name``, or None."""
        for root in self.roots:
            if root not in self._crawled:
                self._crawled[root] = _crawl(root) if root.is_dir() else {}
            if name in self._crawled[root]:
                return self._crawled[root][name]
        for prefix in self.prefixes:
            share = prefix / "share" / name
            if share.is_dir():
                return share
        return None

    def searched(self) -> str:
        """Where packages were looked for, for error messages."""

        def listing(paths: Sequence[Path]) -> str:
            return ", ".join(str(p) for p in paths) if paths else "none"

        env_roots = _env_paths("ROS_PACKAGE_PATH")
        return (
            f"--package-path: {listing(_package_paths)}; ROS_PACKAGE_PATH: {listing(env_roots)}; "
            f"AMENT_PREFIX_PATH: {listing(self.prefixes)}"
        )


def _not_found_detail(name: str, finder: PackageFinder, near: Path | None = None) -> str:
    hint = "add --package-path DIR (the package's directory or one above it)"
    if near is not None:
        # the usual case: the .xacro lies inside the very package it looks for
        for parent in near.resolve().parents:
            if (parent / "package.xml").is_file() and _package_name(parent) == name:
                hint = f"it is {parent}: add --package-path {parent.parent}"
                break
    return f"ROS package '{name}' not found (searched {finder.searched()}); {hint}"


def find_package(name: str) -> Path:
    """The directory of ROS package ``name`` on the package path; raises :class:`XacroError`."""
    finder = PackageFinder()
    path = finder.find(name)
    if path is None:
        raise XacroError(f"package://{name}", _not_found_detail(name, finder))
    return path


def resolve_package_url(url: str) -> Path:
    """``package://pkg/rel/path`` -> the file's path (the package must exist)."""
    name, _, rest = url.removeprefix("package://").partition("/")
    return find_package(name) / rest


_XACRO_EXPRESSION = re.compile(r"\$\{[^}]*\}?|\$\([^)]*\)?")


def check_not_xacro(text: str, source: str) -> None:
    """Raise :class:`UnexpandedXacroError` if URDF text is unexpanded xacro.

    Xacro is a ``<xacro:...>`` element, or ``${...}``/``$(...)`` in an
    attribute, which is where urdfdom reads every number. Comments, element
    text and ``<gazebo>`` blocks are not looked at: generated URDFs in the wild
    keep ``$(arg ...)`` there for other tools, harmlessly. Neither are mesh and
    texture file names (they never stop a model from loading).
    """
    if re.search(r"<!DOCTYPE|<!ENTITY", text, re.IGNORECASE):
        return  # refused by the URDF parser; expat would expand internal entities
    parser = xml.parsers.expat.ParserCreate()  # namespace-unaware: "xacro:macro" is a name
    gazebo_depth = 0

    def start(name: str, attributes: dict[str, str]) -> None:
        nonlocal gazebo_depth
        if name.startswith("xacro:"):
            raise UnexpandedXacroError(source, parser.CurrentLineNumber, f"<{name}")
        if gazebo_depth or name == "gazebo":
            gazebo_depth += 1
            return
        for key, value in attributes.items():
            match = _XACRO_EXPRESSION.search(value)
            if match and not (key == "filename" and name in ("mesh", "texture")):
                raise UnexpandedXacroError(source, parser.CurrentLineNumber, match.group(0)[:60])

    def end(name: str) -> None:
        nonlocal gazebo_depth
        gazebo_depth = max(gazebo_depth - 1, 0)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError:
        return  # malformed XML: the URDF parser says where


def _one_line(text: str) -> str:
    return re.sub(r"\s*\n\s*", "; ", text.strip())


def _same_file(a: str, b: str) -> bool:
    return Path(a).resolve() == Path(b).resolve()


def _first_line(needles: Sequence[str], files: Sequence[str]) -> tuple[str, int] | None:
    """(file, line) of the first of ``needles`` in the first of ``files`` that has one."""
    for name in files:
        try:
            text = Path(name).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        for needle in needles:
            index = text.find(needle)
            if index >= 0:
                return name, text.count("\n", 0, index) + 1
    return None


@contextlib.contextmanager
def _patched_xacro(finder: PackageFinder, missing: list[str]) -> Iterator[None]:
    """xacro with our ``$(find)`` and ``package://`` file names, restored afterwards."""

    def eval_find(name: str) -> str:
        path = finder.find(name)
        if path is None:
            missing.append(name)
            return _MISSING + name  # fails only where xacro opens a file below it
        return str(path)

    original_abs = xacro.abs_filename_spec

    def abs_filename_spec(spec: str) -> str:
        if spec.startswith("package://"):
            name, _, rest = spec.removeprefix("package://").partition("/")
            path = finder.find(name)
            if path is None:
                missing.append(name)
                return _MISSING + spec.removeprefix("package://")
            return str(path / rest)
        return original_abs(spec)

    saved = (substitution_args._eval_find, substitution_args._eval_dict.get("find"))
    substitution_args._eval_find = eval_find
    substitution_args._eval_dict["find"] = eval_find
    xacro.abs_filename_spec = abs_filename_spec
    try:
        yield
    finally:
        substitution_args._eval_find, substitution_args._eval_dict["find"] = saved
        xacro.abs_filename_spec = original_abs
        xacro.all_includes.clear()  # xacro appends every file it opens, forever


def expand_xacro(path: str | Path) -> str:
    """Expand a xacro file to URDF text (no ROS needed); raises :class:`XacroError`.

    Errors are one line naming the file (the included file, the macro, and the
    line where known). xacro's warnings are logged at debug, never printed.
    """
    path = Path(path)
    source = str(path)
    finder = PackageFinder()
    missing: list[str] = []
    chatter = io.StringIO()  # xacro prints warnings and locations to sys.stderr
    with _lock, _patched_xacro(finder, missing), contextlib.redirect_stderr(chatter):
        try:
            document = xacro.process_file(str(path.resolve()))
        except xml.parsers.expat.ExpatError as error:
            where = (xacro.filestack or [None])[-1] or source
            included = "" if _same_file(where, source) else f" (included from {source})"
            raise XacroError(
                where,
                f"xacro: malformed XML: {xml.parsers.expat.ErrorString(error.code)}{included}",
                line=error.lineno,
            ) from None
        except Exception as error:  # xacro raises XacroException and plain errors alike
            if isinstance(error, UnicodeError) or isinstance(
                getattr(error, "exc", None), UnicodeError
            ):
                raise _encoding_error(source) from None
            raise _expansion_error(error, source, finder, missing) from None
    if chatter.getvalue().strip():
        log.debug("xacro on %s: %s", source, _one_line(chatter.getvalue()))
    text = document.toxml()
    for name in dict.fromkeys(missing):
        log.debug("%s: package '%s' not found; its paths stay package://%s", source, name, name)
    # an unknown package whose files were not needed (meshes, plugin files): keep it portable
    return _MISSING_RE.sub(r"package://\1", text)


def _encoding_error(source: str) -> XacroError:
    """The file xacro could not decode (innermost include first), named with the byte,
    line and column (robot_description.plumbing.text.decode_text)."""
    for name in [*reversed([f for f in (xacro.filestack or []) if f]), source]:
        try:
            decode_text(Path(name).read_bytes())
        except TextDecodeError as exc:
            included = "" if _same_file(name, source) else f" (included from {source})"
            return XacroError(name, f"{exc}{included}", line=exc.line)
        except OSError:
            continue
    return XacroError(source, "xacro: a file is not UTF-8 text; save it as UTF-8")


def _expansion_error(
    error: Exception, source: str, finder: PackageFinder, missing: list[str]
) -> XacroError:
    """One :class:`XacroError` for an exception out of ``xacro.process_file``.

    It names the file and line where they can be found: xacro itself only
    keeps the stack of files and macros being expanded.
    """
    files = [f for f in (xacro.filestack or []) if f]
    macros = list(xacro.macrostack or [])
    # where to look for the failing text: the macros' files, innermost first, then the includes
    candidates = [*(m.history[-1][-1] for m in reversed(macros) if m.history), *reversed(files)]
    exc = getattr(error, "exc", None)
    # xacro appends the wrapped OSError's text to its own, which already says it
    message = _one_line(
        str(error.args[0]) if isinstance(exc, OSError) and error.args else str(error) or repr(error)
    )
    for name in missing:
        if _MISSING + name in message:
            needles = [f"$(find {name})", f"package://{name}/"]
            return _located(
                source,
                _first_line(needles, candidates),
                _not_found_detail(name, finder, Path(source)),
            )
    context = []
    if macros:
        names = " <- ".join(f"'{m.body.getAttribute('name')}'" for m in reversed(macros))
        context.append(f"in macro {names}")
    expression = re.search(r"when evaluating expression '(.*)'", str(error))
    location = _first_line(["${" + expression.group(1) + "}"], candidates) if expression else None
    if location is None and isinstance(exc, OSError) and exc.filename:
        location = _first_line([f'{Path(exc.filename).name}"'], candidates)  # an include's name
    if location is None and files and not _same_file(files[-1], source):
        location = (files[-1], None)
    suffix = f" ({', '.join(context)})" if context else ""
    return _located(source, location, f"xacro: {message}{suffix}")


def _located(source: str, location: tuple[str, int | None] | None, detail: str) -> XacroError:
    """An error at ``location`` (file, line) if known, saying which file included that file."""
    if location is None:
        return XacroError(source, detail)
    where, line = location
    if _same_file(where, source):
        return XacroError(source, detail, line=line)
    return XacroError(where, f"{detail} (included from {source})", line=line)
