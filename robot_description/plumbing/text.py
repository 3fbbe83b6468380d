"""Text files read whole, with their encoding checked (UTF-8, or UTF-16/32 with a BOM)."""

from __future__ import annotations

import codecs
import os
from collections.abc import Callable
from pathlib import Path

#: Largest text file read whole [bytes]: far above any config, dataset.yaml or log,
#: far below what would exhaust memory.
MAX_TEXT_BYTES = 1 << 30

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
