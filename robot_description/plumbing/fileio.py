"""Atomic file output: a file is either absent, its old version, or complete."""

from __future__ import annotations

import codecs
import math
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from robot_description.exceptions import IpmcalError


class OutputError(IpmcalError):
    """An output cannot be written: the path names the file or directory in the way."""


def output_error(path: str | os.PathLike[str], exc: OSError) -> OutputError:
    """The one-line :class:`OutputError` for an ``OSError`` raised writing ``path``."""
    reason = exc.strerror or str(exc)
    where = exc.filename if exc.filename is not None else path
    if Path(where).name.startswith(".") and ".tmp" in Path(where).name:
        where = Path(where).parent  # our temporary file or folder: name where it was made
    if isinstance(exc, IsADirectoryError):
        reason, where = "is a directory, expected a file name", path
    elif isinstance(exc, FileExistsError | NotADirectoryError):
        reason = "is a file, expected a directory"
        if not isinstance(exc, FileExistsError):  # a file further up the path
            reason = "a file is in the way of this directory"
    return OutputError(f"{where}: cannot write {path}: {reason} ({type(exc).__name__})")


def current_umask() -> int:
    """The process umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _make_dir(directory: Path, target: Path) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(target, exc) from None


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether ``a`` and ``b`` name one file (resolved paths, hard links via samefile)."""
    a, b = Path(a), Path(b)
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def refuse_inputs(
    out: str | os.PathLike[str],
    inputs: Iterable[str | os.PathLike[str] | None],
    what: str = "--out",
) -> None:
    """Raise :class:`OutputError` when output file ``out`` is one of the ``inputs``."""
    for source in inputs:
        if source is not None and same_file(out, source):
            raise OutputError(
                f"{what} {out}: is an input of this command ({source}); not overwritten"
            )


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; it replaces ``path`` only on success.

    Use for writers that want a filename (cv2.imwrite, matplotlib savefig).
    The file gets the mode a new file gets (0666 less the umask), not
    mkstemp's 0600. Errors of the file system raise :class:`OutputError`.
    """
    target = Path(path)
    _make_dir(target.parent, target)
    tmp: Path | None = None
    try:
        try:
            # a signal waits until ``tmp`` is known, so that the finally removes the file
            with deferred_signals():
                fd, tmp_name = tempfile.mkstemp(
                    prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
                )
                tmp = Path(tmp_name)
                os.close(fd)
        except OSError as exc:
            raise output_error(target, exc) from None
        yield tmp
        try:
            os.chmod(tmp, 0o666 & ~current_umask())
            os.replace(tmp, target)
        except OSError as exc:
            raise output_error(target, exc) from None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file + rename)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


@contextmanager
def deferred_signals() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block is done (main thread only; else a no-op).

    A signal that came in meanwhile is handled by the previous handler at the end.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[tuple[int, Any]] = []
    previous = {}
    for number in (signal.SIGINT, signal.SIGTERM):
        previous[number] = signal.signal(number, lambda n, frame: caught.append((n, frame)))
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)
        for number, frame in caught:
            handler = previous[number]
            if callable(handler):
                handler(number, frame)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), number)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _discard(tmp: Path) -> None:
    """Remove the temporary folder ``tmp``, even when signals keep coming."""
    while True:
        try:
            with deferred_signals():
                shutil.rmtree(tmp, ignore_errors=True)
            return
        except KeyboardInterrupt:  # came before the handlers were swapped: the caller re-raises
            continue


def _holds_cwd(folder: Path) -> bool:
    cwd = Path.cwd().resolve()
    return cwd == folder or folder in cwd.parents


def _commit(tmp: Path, target: Path, owned: frozenset[str]) -> None:
    os.chmod(tmp, 0o777 & ~current_umask())
    if not target.exists():
        os.rename(tmp, target)
        return
    entries = os.listdir(target)
    if all(name in owned for name in entries) and not _holds_cwd(target):
        # swap: the old folder away, the new one in, the old one removed
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
        os.rename(target, old / target.name)
        try:
            os.rename(tmp, target)
        except OSError:
            os.rename(old / target.name, target)
            raise
        shutil.rmtree(old)
        return
    # the folder holds files of others (or is the working directory): keep those, replace
    # exactly the entries this command owns
    for name in entries:
        if name in owned:
            _remove(target / name)
    for name in os.listdir(tmp):
        os.rename(tmp / name, target / name)
    os.rmdir(tmp)


@contextmanager
def output_folder(path: str | os.PathLike[str], owned: Iterable[str]) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``path``; at the end it becomes ``path``.

    A command that owns its output folder writes everything into the yielded
    folder. On success the old folder is swapped out and removed (entries of
    ``path`` not named in ``owned`` are kept); SIGINT and SIGTERM wait for the
    swap. On any error or interrupt the temporary folder is removed and
    ``path`` keeps its previous content: old and new never mix.
    """
    target = Path(path).resolve()
    if target.exists() and not target.is_dir():
        raise OutputError(f"{path}: is a file, expected an output directory")
    _make_dir(target.parent, target)
    tmp: Path | None = None
    try:
        try:
            # a signal waits until ``tmp`` is known, so that the except removes the folder
            with deferred_signals():
                tmp = Path(
                    tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
                )
        except OSError as exc:
            raise output_error(target, exc) from None
        yield tmp
        with deferred_signals():
            try:
                _commit(tmp, target, frozenset(owned))
            except OSError as exc:
                raise output_error(target, exc) from None
    except BaseException:
        if tmp is not None:
            _discard(tmp)
        raise


#: Largest text file read whole [bytes]: far above any config, dataset.yaml or log,
#: far below what would exhaust memory.
MAX_TEXT_BYTES = 1 << 30
#: Largest YAML file [bytes] (configs, dataset.yaml, carpet.yaml, camera files).
MAX_YAML_BYTES = 32 << 20
#: Most YAML nodes a document may expand to (aliases counted at every use): a
#: 120-marker carpet has about 600; "billion laughs" would have 10^9.
MAX_YAML_NODES = 200_000
#: Deepest YAML nesting accepted (real files nest 3 or 4 levels).
MAX_YAML_DEPTH = 64

_BOMS = (
    (codecs.BOM_UTF32_LE, "utf-32-le"),
    (codecs.BOM_UTF32_BE, "utf-32-be"),
    (codecs.BOM_UTF8, "utf-8"),
    (codecs.BOM_UTF16_LE, "utf-16-le"),
    (codecs.BOM_UTF16_BE, "utf-16-be"),
)


class TextDecodeError(ValueError):
    """Bytes that are not text ipmcal reads; ``str()`` says where (byte, line, column)."""

    def __init__(self, detail: str, line: int | None = None) -> None:
        super().__init__(detail)
        self.line = line


def decode_text(raw: bytes) -> str:
    """UTF-8 text of ``raw``; a UTF-8/16/32 byte-order mark selects that encoding.

    UTF-16 and UTF-32 are only accepted with their BOM (Windows editors write
    one); without it such text is refused like any other non-UTF-8 bytes.

    Raises:
        TextDecodeError: naming the first bad byte, its line and column.
    """
    encoding, start = "utf-8", 0
    for bom, name in _BOMS:
        if raw.startswith(bom):
            encoding, start = name, len(bom)
            break
    try:
        text = raw[start:].decode(encoding)
    except UnicodeDecodeError as error:
        at = start + error.start
        line = raw.count(b"\n", 0, at) + 1
        column = at - (raw.rfind(b"\n", 0, at) + 1) + 1
        raise TextDecodeError(
            f"not {encoding.upper().replace('-LE', '').replace('-BE', '')} text "
            f"(byte 0x{raw[at]:02x} at line {line}, column {column}); save it as UTF-8",
            line,
        ) from None
    if "\x00" in text:  # valid UTF-8, but no text file holds NUL: UTF-16 without a BOM
        at = text.index("\x00")
        line = text.count("\n", 0, at) + 1
        column = at - (text.rfind("\n", 0, at) + 1) + 1
        raise TextDecodeError(
            f"not UTF-8 text (byte 0x00 at line {line}, column {column}; UTF-16 without a "
            "byte-order mark?); save it as UTF-8",
            line,
        )
    return text


def read_text(
    path: str | os.PathLike[str],
    error: Callable[[str], Exception],
    name: str | None = None,
    max_bytes: int = MAX_TEXT_BYTES,
) -> str:
    """The text of a file (see :func:`decode_text`); problems raise ``error("NAME: ...")``.

    ``name`` is how messages call the file (default: the path).
    """
    path = Path(path)
    name = str(path) if name is None else name
    try:
        with path.open("rb") as stream:
            raw = stream.read(max_bytes + 1)
    except FileNotFoundError:
        raise error(f"{name}: cannot read: no such file") from None
    except IsADirectoryError:
        raise error(f"{name}: cannot read: a directory, not a file") from None
    except OSError as exc:
        raise error(f"{name}: cannot read: {exc.strerror}") from None
    if len(raw) > max_bytes:
        raise error(f"{name}: larger than {max_bytes >> 20} MB; not a file ipmcal reads")
    try:
        return decode_text(raw)
    except TextDecodeError as exc:
        raise error(f"{name}: {exc}") from None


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


def yaml_number(value: float) -> float | str:
    """``value`` for a YAML output file: a float, or the string ``"inf"`` when it is not
    finite (an undetermined standard error), as calibration.yaml writes it."""
    return float(value) if math.isfinite(value) else "inf"


def finite_number(value: Any, limit: float = math.inf) -> float | None:
    """``value`` as a float when it is a real number (not a bool) with ``|value| <= limit``
    (finite), else None. Integers too big for a float (401 digits) are None, not an
    OverflowError."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) and abs(number) <= limit else None


def shown_value(value: Any, limit: int = 40) -> str:
    """``repr`` of a value read from a file, for messages: plain Python types (no
    ``np.float64(5.0)``), cut to ``limit`` characters (a 401-digit integer)."""
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        value = value.item()
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit // 2]}...({len(text)} characters)"
