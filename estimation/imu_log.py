"""Raw IMU samples and the ``imu.csv`` file of a dataset (dataset v1).

``imu.csv`` has the header ``stamp,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z``
[s, rad/s, m/s^2], one row per sample in the IMU frame, strictly increasing
stamps. Non-finite samples (``nan``) are allowed and kept: the filter skips and
counts them, and so it does with finite samples beyond any IMU's range
(``MAX_GYRO``, ``MAX_ACCEL``). Non-finite stamps are not allowed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation.exceptions import ImuDataError
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.text import TextDecodeError, decode_text

#: Largest accepted |gyro| [rad/s] (MEMS gyros saturate at 35..70 rad/s) and
#: |accel| [m/s^2] (1000 g): beyond, a logging bug, and the filter's maths breaks.
MAX_GYRO = 1e3
MAX_ACCEL = 1e4

IMU_COLUMNS: tuple[str, ...] = (
    "stamp",
    "gyro_x",
    "gyro_y",
    "gyro_z",
    "accel_x",
    "accel_y",
    "accel_z",
)


def _as_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        array = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise ImuDataError(f"ImuSamples: {name} is not an array of numbers ({exc})") from None
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class ImuSamples:
    """IMU samples in the IMU (sensor) frame.

    Attributes:
        stamps: (M,) sample times [s], finite. Monotonicity is checked by the
            readers and the filter (which name the offending row), not here.
        gyro: (M, 3) angular velocity of the sensor w.r.t. world, sensor frame [rad/s].
        accel: (M, 3) specific force, sensor frame [m/s^2] (+g up at rest).

    Rows with non-finite gyro or accel values are kept; the filter skips them.
    The arrays are read-only copies of the inputs.
    """

    stamps: NDArray[np.float64]
    gyro: NDArray[np.float64]
    accel: NDArray[np.float64]

    def __post_init__(self) -> None:
        stamps = _as_float_array(self.stamps, "stamps")
        gyro = _as_float_array(self.gyro, "gyro")
        accel = _as_float_array(self.accel, "accel")
        if stamps.ndim != 1:
            raise ImuDataError(f"ImuSamples: stamps must have shape (M,), got {stamps.shape}")
        m = stamps.shape[0]
        for name, array in (("gyro", gyro), ("accel", accel)):
            if array.shape != (m, 3):
                raise ImuDataError(
                    f"ImuSamples: {name} must have shape ({m}, 3) to match {m} stamps, "
                    f"got {array.shape}"
                )
        bad = np.flatnonzero(~np.isfinite(stamps))
        if bad.size:
            raise ImuDataError(
                f"ImuSamples: stamp of sample {bad[0]} is {stamps[bad[0]]}; stamps must be finite"
            )
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "gyro", gyro)
        object.__setattr__(self, "accel", accel)

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    def finite_mask(self) -> NDArray[np.bool_]:
        """(M,) True where all six gyro and accel values of a sample are finite and
        within any IMU's range (MAX_GYRO, MAX_ACCEL): the samples the filter uses.

        A value like 1e300 rad/s is a logging bug, not a rotation; it would overflow
        the filter's maths, so it is skipped and counted like ``nan``.
        """
        with np.errstate(invalid="ignore"):
            gyro_ok = (np.abs(self.gyro) <= MAX_GYRO).all(axis=1)
            accel_ok = (np.abs(self.accel) <= MAX_ACCEL).all(axis=1)
        return gyro_ok & accel_ok


def first_non_increasing(stamps: NDArray[np.float64]) -> int | None:
    """Index k of the first stamp with ``stamps[k] <= stamps[k - 1]``, or None."""
    bad = np.flatnonzero(np.diff(stamps) <= 0.0)
    return int(bad[0]) + 1 if bad.size else None


def _check_header(path: Path, header: str) -> list[int]:
    """Column index of each of IMU_COLUMNS in the file, from its header line."""
    expected = ",".join(IMU_COLUMNS)
    names = [name.strip() for name in header.lstrip("\ufeff").split(",")]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise ImuDataError(
            f"{path}:1: duplicate column(s) {', '.join(duplicates)}; expected columns: {expected}"
        )
    missing = [name for name in IMU_COLUMNS if name not in names]
    if missing:
        extra = [name for name in names if name not in IMU_COLUMNS]
        found = f" (other columns: {', '.join(repr(n) for n in extra)})" if extra else ""
        raise ImuDataError(
            f"{path}:1: missing column(s) {', '.join(missing)}{found}; expected columns: {expected}"
        )
    # the dataset contract allows added optional columns: they are not read
    return [names.index(name) for name in IMU_COLUMNS]


def _data_line_numbers(lines: list[str]) -> list[int]:
    """1-based file line number of each data row (blank lines are skipped by the parser)."""
    return [i + 1 for i in range(1, len(lines)) if lines[i].strip()]


def _find_parse_error(
    path: Path, lines: list[str], header_names: list[str], detail: str
) -> ImuDataError:
    """The error for the first line numpy could not parse (slow path, only on failure)."""
    n_columns = len(header_names)
    for number in _data_line_numbers(lines):
        fields = lines[number - 1].split(",")
        if len(fields) != n_columns:
            return ImuDataError(
                f"{path}:{number}: {len(fields)} fields, expected {n_columns} "
                f"({','.join(header_names)})"
            )
        for name, field in zip(header_names, fields, strict=True):
            if name not in IMU_COLUMNS:
                continue  # added optional columns are not read
            try:
                float(field)
                # float() accepts "1_0", numpy does not
                ok = "_" not in field
            except ValueError:
                ok = False
            if not ok:
                return ImuDataError(
                    f"{path}:{number}: column '{name}': cannot parse {field.strip()!r} as a number"
                )
    return ImuDataError(f"{path}: cannot parse the IMU samples ({detail})")


def read_imu_csv(path: str | os.PathLike[str]) -> ImuSamples:
    """Read an ``imu.csv`` file (the seven IMU_COLUMNS in any order; other columns are ignored).

    Raises:
        ImuDataError: unreadable file, missing / unexpected / duplicate columns,
            a row with the wrong number of fields or an unparsable number,
            non-finite or not strictly increasing stamps, or no samples; the
            message names the file and line.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ImuDataError(f"{path}: cannot read the IMU log ({exc.strerror})") from None
    try:
        text = decode_text(raw)
    except TextDecodeError as exc:
        raise ImuDataError(f"{path}: {exc}") from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise ImuDataError(f"{path}:1: empty header; expected columns: {','.join(IMU_COLUMNS)}")
    order = _check_header(path, lines[0])
    header_names = [name.strip() for name in lines[0].lstrip("\ufeff").split(",")]
    if not any(line.strip() for line in lines[1:]):
        raise ImuDataError(f"{path}: no samples after the header")
    commas = len(header_names) - 1
    if any(line.count(",") != commas for line in lines[1:] if line.strip()):
        raise _find_parse_error(path, lines, header_names, "wrong number of fields")
    try:
        table = np.loadtxt(
            lines[1:],
            delimiter=",",
            dtype=np.float64,
            ndmin=2,
            comments=None,
            encoding=None,
            usecols=order,
        )
    except ValueError as exc:
        raise _find_parse_error(path, lines, header_names, str(exc)) from None
    stamps = table[:, 0]
    bad = np.flatnonzero(~np.isfinite(stamps))
    if bad.size:
        number = _data_line_numbers(lines)[bad[0]]
        raise ImuDataError(f"{path}:{number}: stamp is {stamps[bad[0]]}; stamps must be finite")
    k = first_non_increasing(stamps)
    if k is not None:
        numbers = _data_line_numbers(lines)
        raise ImuDataError(
            f"{path}:{numbers[k]}: stamp {float(stamps[k])!r} is not after the previous stamp "
            f"{float(stamps[k - 1])!r} (line {numbers[k - 1]}); stamps must increase strictly"
        )
    return ImuSamples(stamps=stamps, gyro=table[:, 1:4], accel=table[:, 4:7])


def write_imu_csv(path: str | os.PathLike[str], samples: ImuSamples) -> None:
    """Write ``samples`` as ``imu.csv`` (atomically); numbers use ``repr`` (exact round trip)."""
    if not isinstance(samples, ImuSamples):
        raise ImuDataError(f"{path}: write_imu_csv needs ImuSamples, got {type(samples).__name__}")
    table = np.column_stack([samples.stamps, samples.gyro, samples.accel])
    row_format = ",".join(["%r"] * len(IMU_COLUMNS))
    rows = [row_format % tuple(row) for row in table.tolist()]
    atomic_write_text(path, ",".join(IMU_COLUMNS) + "\n" + "\n".join(rows) + "\n")
