"""The sample series of a bag: the joints grouped by the stamps they share, the IMU log,
and where the orientation comes from (the Imu orientation field or the EKF)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import BagMessageError
from calibrate.session.rosbag.pairing import sorted_unique
from calibrate.session.rosbag.recording import Recording
from calibrate.session.rosbag.stamps import NS, format_stamp

log = logging.getLogger(__name__)

#: ``--orientation``: the Imu orientation field, the EKF on raw gyro / accel, or auto.
ORIENTATION_MODES = ("auto", "field", "ekf")
#: Largest accepted | |q| - 1 | of an Imu orientation (it is normalized).
QUATERNION_NORM_TOLERANCE = 1e-2


@dataclass(frozen=True, eq=False)
class SampleStream:
    """One series of sample stamps [s after the origin], strictly increasing."""

    label: str
    stamps: np.ndarray


@dataclass(frozen=True, eq=False)
class JointSeries:
    """Joints that share one stamp series: names and (M, J) positions [rad or m]."""

    stream: SampleStream
    names: tuple[str, ...]
    values: np.ndarray


def joint_series(
    recording: Recording, names: Sequence[str], origin: int, topic: str
) -> tuple[list[JointSeries], int, dict[str, int]]:
    """Group the joints by stamp series; samples dropped for repeated stamps / non-finite values."""
    groups: dict[bytes, tuple[np.ndarray, list[str], list[np.ndarray]]] = {}
    repeated = 0
    non_finite: dict[str, int] = {}
    for name in names:
        stamps = np.asarray(recording.joint_stamps[name], dtype=np.int64)
        values = np.asarray(recording.joint_values[name], dtype=float)
        finite = np.isfinite(values)
        if not finite.all():
            non_finite[name] = int((~finite).sum())
            stamps, values = stamps[finite], values[finite]
        if stamps.size == 0:
            raise BagMessageError(f"{topic}: joint '{name}' has no finite position")
        order, dropped = sorted_unique(stamps)
        repeated += dropped
        key = stamps[order].tobytes()
        group = groups.setdefault(key, (stamps[order], [], []))
        group[1].append(name)
        group[2].append(values[order])
    series = []
    for stamps, group_names, columns in groups.values():
        joined = ", ".join(f"'{n}'" for n in group_names[:3])
        more = f" (+{len(group_names) - 3} more)" if len(group_names) > 3 else ""
        label = f"joint state of {joined}{more} on {topic}"
        seconds = (stamps - origin) / NS
        series.append(
            JointSeries(SampleStream(label, seconds), tuple(group_names), np.column_stack(columns))
        )
    return series, repeated, non_finite


@dataclass(frozen=True, eq=False)
class ImuLog:
    """IMU messages sorted by stamp: ns stamps, (M, 13) rows as in ``Recording.imu_rows``."""

    stamps_ns: np.ndarray
    rows: np.ndarray
    repeated: int

    @property
    def orientation_valid(self) -> np.ndarray:
        """(M,) an orientation present (covariance[0] != -1) and a finite non-zero quaternion."""
        q = self.rows[:, :4]
        norm = np.linalg.norm(q, axis=1)
        return np.isfinite(norm) & (norm > 1e-9) & (self.rows[:, 4] != -1.0)

    @property
    def raw_valid(self) -> np.ndarray:
        """(M,) gyro and accel both present (covariance[0] != -1) and finite."""
        rows = self.rows
        return (
            (rows[:, 8] != -1.0)
            & (rows[:, 12] != -1.0)
            & np.isfinite(rows[:, 5:8]).all(axis=1)
            & np.isfinite(rows[:, 9:12]).all(axis=1)
        )


def imu_log(recording: Recording) -> ImuLog:
    """The IMU messages of ``recording`` sorted by stamp (the last of equal stamps kept)."""
    stamps = np.asarray(recording.imu_stamps, dtype=np.int64)
    rows = np.asarray(recording.imu_rows, dtype=float).reshape(-1, 13)
    order, repeated = sorted_unique(stamps)
    return ImuLog(stamps[order], rows[order], repeated)


def orientation_source(mode: str, imu: ImuLog, topic: str) -> str:
    """'field' or 'ekf' for ``--orientation mode``."""
    total = imu.stamps_ns.size
    valid = imu.orientation_valid
    raw = imu.raw_valid
    if mode == "field" or (mode == "auto" and valid.all()):
        if not valid.any():
            raise BagMessageError(
                f"{topic}: --orientation field, but none of the {total} Imu messages has an "
                f"orientation (orientation_covariance[0] = -1 or a zero quaternion); use "
                f"--orientation ekf"
            )
        norms = np.linalg.norm(imu.rows[valid, :4], axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
        if bad.size:
            stamp = int(imu.stamps_ns[np.flatnonzero(valid)[bad[0]]])
            raise BagMessageError(
                f"{topic}: message at stamp {format_stamp(stamp)} has an orientation of norm "
                f"{norms[bad[0]]:.6g}; expected a unit quaternion ({bad.size} such messages)"
            )
        return "field"
    if not raw.any():
        reason = (
            "" if mode == "ekf" else f" and {int((~valid).sum())} of {total} lack an orientation"
        )
        raise BagMessageError(
            f"{topic}: no Imu message has both angular_velocity and linear_acceleration "
            f"(covariance[0] = -1 or non-finite){reason}: the EKF cannot run"
        )
    if mode == "auto":
        log.info("%s: %d of %d messages lack an orientation: EKF", topic, (~valid).sum(), total)
    return "ekf"
