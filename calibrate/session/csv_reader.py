"""The CSV tables of a dataset read: frames.csv, detections.csv and joints.csv.

Each reader parses and checks what a single file can tell (header, field
counts, numbers, finiteness) and keeps the file line of every row, so that the
checks across files (:mod:`calibrate.session.checks`) name the line too.
Blank lines are skipped but counted.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibrate.exceptions import DatasetError
from calibrate.session.checks import check_finite, check_joint_values
from calibrate.session.dataset import (
    CAMERA_COLUMN,
    CORNER_COLUMNS,
    DETECTION_COLUMNS,
    EXTRA_PREFIX,
    IMAGE_COLUMN,
    QUATERNION_COLUMNS,
    Detections,
    FrameTable,
)
from calibrate.session.joint_stream import JointStream
from robot_description.plumbing.text import read_text

#: Largest |frame| / |marker_id| (exact in a float64 column).
MAX_ID = 2**53


def _read_text(path: Path) -> str:
    if not path.exists():
        raise DatasetError(f"{path.name}: file not found in {path.parent}")
    return read_text(path, DatasetError, name=path.name)


def _header(name: str, fields: list[str]) -> list[str]:
    columns = [c.strip() for c in fields]
    if columns:
        columns[0] = columns[0].lstrip("\ufeff").strip()
    if not any(columns):
        raise DatasetError(f"{name}:1: empty header line")
    duplicates = sorted({c for c in columns if columns.count(c) > 1})
    if duplicates:
        raise DatasetError(f"{name}:1: duplicate column(s) {', '.join(duplicates)}")
    if "" in columns:
        raise DatasetError(f"{name}:1: empty column name (column {columns.index('') + 1})")
    return columns


def _parse_numbers(
    name: str, column: str, fields: list[str], lines: list[int], integer: bool
) -> np.ndarray:
    """Parse one column; on failure find the first bad line (slow path)."""
    dtype = np.int64 if integer else np.float64
    try:
        # Python's float() reads "1_0" as 10; a CSV number has no underscores
        if not any("_" in f for f in fields):
            return np.array([f.strip() for f in fields], dtype=dtype)
    except (ValueError, OverflowError):
        pass
    for text, line in zip(fields, lines, strict=True):
        if not _number_text(text, dtype):
            kind = "an integer" if integer else "a number"
            raise DatasetError(
                f"{name}:{line}: column '{column}': expected {kind}, got {text.strip()!r}"
            ) from None
    raise DatasetError(f"{name}: column '{column}': cannot parse")  # pragma: no cover


def _number_text(text: str, dtype: type = np.float64) -> bool:
    """Whether ``text`` is one CSV number of ``dtype`` (no underscores: "1_0" is not 10)."""
    if "_" in text:
        return False
    try:
        np.array([text.strip()], dtype=dtype)
    except (ValueError, OverflowError):
        return False
    return True


# ------------------------------------------------------------------------ frames.csv


@dataclass
class FramesFile:
    """frames.csv as read: the table, the file line of each row, the ``image`` cells (or None)."""

    table: FrameTable
    lines: list[int]
    image_paths: list[str] | None


def read_frames(path: Path, camera_column: bool = False) -> FramesFile:
    """frames.csv; with ``camera_column`` (version 2) a ``camera`` column is names, not a joint."""
    name = path.name
    rows = _csv_rows(name, _read_text(path))
    columns = _frames_header(name, rows[0])
    data = [(i + 1, r) for i, r in enumerate(rows) if i > 0 and any(f.strip() for f in r)]
    lines = [line for line, _ in data]
    for line, row in data:
        if len(row) != len(columns):
            raise DatasetError(
                f"{name}:{line}: {len(row)} fields, expected {len(columns)} (as in the header)"
            )
    if not data:
        raise DatasetError(f"{name}: no frames after the header")
    cells = {c: [r[i] for _, r in data] for i, c in enumerate(columns)}
    frame_ids = _parse_numbers(name, "frame", cells["frame"], lines, integer=True)
    stamps = _parse_numbers(name, "stamp", cells["stamp"], lines, integer=False)
    check_finite(name, "stamp", stamps, lines)
    reserved = {"frame", "stamp", IMAGE_COLUMN, *QUATERNION_COLUMNS}
    cameras = None
    if camera_column and CAMERA_COLUMN in cells:
        reserved.add(CAMERA_COLUMN)
        cameras = _frame_cameras(name, cells[CAMERA_COLUMN], lines)
    joints, extras = _joint_and_extra_columns(name, columns, reserved, cells, lines)
    quaternions = None
    if any(q in columns for q in QUATERNION_COLUMNS):
        quaternions = np.column_stack(
            [_parse_numbers(name, q, cells[q], lines, integer=False) for q in QUATERNION_COLUMNS]
        )
        check_finite(name, "imu_q*", quaternions, lines)
    image_paths = [c.strip() for c in cells[IMAGE_COLUMN]] if IMAGE_COLUMN in cells else None
    table = FrameTable(frame_ids, stamps, joints, quaternions, extras, cameras)
    return FramesFile(table, lines, image_paths)


def _csv_rows(name: str, text: str) -> list[list[str]]:
    """The rows of a CSV text, at least the header."""
    reader = csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except csv.Error as error:
        # e.g. a field over csv.field_size_limit() (131072 characters): no frames.csv has one
        raise DatasetError(f"{name}:{reader.line_num}: not a CSV row: {error}") from None
    if not rows:
        raise DatasetError(f"{name}:1: empty file; expected a header frame,stamp,<joints...>")
    return rows


def _frames_header(name: str, fields: list[str]) -> list[str]:
    """The columns of frames.csv: ``frame``, ``stamp`` and all four quaternion columns or none."""
    columns = _header(name, fields)
    for required in ("frame", "stamp"):
        if required not in columns:
            raise DatasetError(
                f"{name}:1: missing required column '{required}' "
                f"(header: frame,stamp,<joint columns...>,imu_qx,imu_qy,imu_qz,imu_qw)"
            )
    present = [q for q in QUATERNION_COLUMNS if q in columns]
    if present and len(present) != 4:
        missing = [q for q in QUATERNION_COLUMNS if q not in columns]
        raise DatasetError(
            f"{name}:1: incomplete quaternion: missing column(s) {', '.join(missing)} "
            f"(need all of {','.join(QUATERNION_COLUMNS)})"
        )
    return columns


def _frame_cameras(name: str, cells: list[str], lines: list[int]) -> np.ndarray:
    """(F,) object array: the ``camera`` column, every frame naming one."""
    cameras = np.array([c.strip() for c in cells], dtype=object)
    empty = [line for line, c in zip(lines, cameras, strict=True) if not c]
    if empty:
        raise DatasetError(
            f"{name}:{empty[0]}: column '{CAMERA_COLUMN}': empty; every frame names its camera"
        )
    return cameras


def _joint_and_extra_columns(
    name: str,
    columns: list[str],
    reserved: set[str],
    cells: dict[str, list[str]],
    lines: list[int],
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Joint columns (finite) and ``extra_*`` columns (any number), in column order."""
    joints: dict[str, np.ndarray] = {}
    extras: dict[str, np.ndarray] = {}
    for column in columns:
        if column in reserved:
            continue
        values = _parse_numbers(name, column, cells[column], lines, integer=False)
        if column.startswith(EXTRA_PREFIX):
            extras[column] = values  # not interpreted: may be non-finite
        else:
            check_finite(name, column, values, lines)
            joints[column] = values
    return joints, extras


# -------------------------------------------------------------------- detections.csv


def read_detections(path: Path) -> tuple[Detections, np.ndarray]:
    """Detections and the (N,) file line number of each."""
    name = path.name
    text = _read_text(path)
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DatasetError(f"{name}:1: empty header; expected {','.join(DETECTION_COLUMNS)}")
    columns = _detections_header(name, lines[0])
    numbers = [i + 1 for i in range(1, len(lines)) if lines[i].strip()]
    line_numbers = np.array(numbers, dtype=np.int64)
    with_corners = CORNER_COLUMNS[0] in columns
    if not numbers:
        return Detections.empty(with_corners), line_numbers
    col = _number_table(name, lines, numbers, columns)
    for key in ("frame", "marker_id"):
        values = col[key]
        bad = np.flatnonzero(
            (values != np.round(values)) | ~np.isfinite(values) | (np.abs(values) > MAX_ID)
        )
        if bad.size:
            raise DatasetError(
                f"{name}:{numbers[bad[0]]}: column '{key}': expected an integer, "
                f"got {float(values[bad[0]])!r}"
            )
    pixels = np.column_stack([col["u"], col["v"]])
    check_finite(name, "u/v", pixels, numbers)
    corners = None
    if with_corners:
        corners = np.column_stack([col[c] for c in CORNER_COLUMNS]).reshape(-1, 4, 2)
        check_finite(name, "u0..v3", corners, numbers)
    detections = Detections(
        frame_ids=col["frame"].astype(np.int64),
        marker_ids=col["marker_id"].astype(np.int64),
        pixels=pixels,
        corners=corners,
    )
    return detections, line_numbers


def _detections_header(name: str, line: str) -> list[str]:
    """The columns of detections.csv: the required ones, all corners or none, nothing else."""
    columns = _header(name, line.split(","))
    for required in DETECTION_COLUMNS:
        if required not in columns:
            raise DatasetError(
                f"{name}:1: missing required column '{required}' "
                f"(header: {','.join(DETECTION_COLUMNS)}[,{','.join(CORNER_COLUMNS)}])"
            )
    corner_present = [c for c in CORNER_COLUMNS if c in columns]
    if corner_present and len(corner_present) != len(CORNER_COLUMNS):
        missing = [c for c in CORNER_COLUMNS if c not in columns]
        raise DatasetError(
            f"{name}:1: incomplete corners: missing column(s) {', '.join(missing)} "
            f"(corners need all of {','.join(CORNER_COLUMNS)})"
        )
    unknown = [c for c in columns if c not in DETECTION_COLUMNS and c not in CORNER_COLUMNS]
    if unknown:
        raise DatasetError(
            f"{name}:1: unknown column(s) {', '.join(unknown)}; valid columns: "
            f"{','.join(DETECTION_COLUMNS + CORNER_COLUMNS)}"
        )
    return columns


def _number_table(
    name: str, lines: list[str], numbers: list[int], columns: list[str]
) -> dict[str, np.ndarray]:
    """Column -> (N,) values of an all-number CSV (the lines ``numbers``, 1-based)."""
    try:
        table = np.loadtxt(
            [lines[n - 1] for n in numbers],
            delimiter=",",
            dtype=np.float64,
            ndmin=2,
            comments=None,
        )
    except ValueError:
        raise _parse_error(name, lines, numbers, columns) from None
    if table.shape[1] != len(columns):
        raise _parse_error(name, lines, numbers, columns)
    return {c: table[:, i] for i, c in enumerate(columns)}


def _parse_error(
    name: str, lines: list[str], numbers: list[int], columns: list[str]
) -> DatasetError:
    """The first line of an all-number CSV that does not parse, named."""
    for number in numbers:
        fields = lines[number - 1].split(",")
        if len(fields) != len(columns):
            return DatasetError(
                f"{name}:{number}: {len(fields)} fields, expected {len(columns)} "
                f"({','.join(columns)})"
            )
        for column, text in zip(columns, fields, strict=True):
            if not _number_text(text):
                return DatasetError(
                    f"{name}:{number}: column '{column}': expected a number, got {text.strip()!r}"
                )
    return DatasetError(f"{name}: cannot parse the detections")


# ------------------------------------------------------------------------ joints.csv


def read_joints(path: Path) -> JointStream:
    """``joints.csv``: ``stamp,<joint columns...>``, validated (names file and line)."""
    name = path.name
    text = _read_text(path)
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DatasetError(f"{name}:1: empty header; expected stamp,<joint columns...>")
    columns = _header(name, lines[0].split(","))
    if columns[0] != "stamp":
        raise DatasetError(
            f"{name}:1: the first column must be 'stamp', got {columns[0]!r} "
            f"(header: stamp,<joint columns...>)"
        )
    if len(columns) < 2:
        raise DatasetError(f"{name}:1: no joint columns (header: stamp,<joint columns...>)")
    numbers = [i + 1 for i in range(1, len(lines)) if lines[i].strip()]
    if len(numbers) < 2:
        raise DatasetError(
            f"{name}: {len(numbers)} sample(s) after the header; a joint stream needs at least 2"
        )
    col = _number_table(name, lines, numbers, columns)
    stamps = col["stamp"]
    check_finite(name, "stamp", stamps, numbers)
    step = np.flatnonzero(np.diff(stamps) <= 0)
    if step.size:
        k = int(step[0]) + 1
        raise DatasetError(
            f"{name}:{numbers[k]}: stamp {float(stamps[k])!r} is not after the previous one "
            f"{float(stamps[k - 1])!r}; joint stamps must be strictly increasing"
        )
    joints = {}
    for column in columns[1:]:
        values = col[column]
        check_finite(name, column, values, numbers)
        check_joint_values(name, column, values, numbers)
        joints[column] = values
    return JointStream(stamps, joints)
