"""Atomic file output: a file or folder is either absent, its old version, or complete."""

from __future__ import annotations

import fnmatch
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from robot_description.plumbing.errors import IpmcalError
from robot_description.plumbing.signals import deferred_signals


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


def _owned(name: str, owned: frozenset[str]) -> bool:
    """Whether entry ``name`` is one of ``owned``: a name, or a pattern (``camera_*.yaml``)."""
    return name in owned or any(fnmatch.fnmatchcase(name, pattern) for pattern in owned)


def _commit(tmp: Path, target: Path, owned: frozenset[str]) -> None:
    os.chmod(tmp, 0o777 & ~current_umask())
    if not target.exists():
        os.rename(tmp, target)
        return
    entries = os.listdir(target)
    if all(_owned(name, owned) for name in entries) and not _holds_cwd(target):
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
        if _owned(name, owned):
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
    ``path`` keeps its previous content: old and new never mix. An ``owned``
    entry may be a pattern (``fnmatch``: ``camera_*.yaml``) for outputs named
    after the data.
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
