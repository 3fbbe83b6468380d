"""Orientation tracks: IMU orientation over time, interpolated at camera frame stamps.

Quaternions are (x, y, z, w) (scipy / ROS order) and give ``R_world_imu``: the
rotation taking IMU-frame vectors to the gravity-aligned world frame (z up).
Roll and pitch follow ROS RPY: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from estimation.exceptions import OrientationTrackError, OutOfRangeError

UNIT_NORM_TOLERANCE = 1e-6


def _quaternion_array(quaternions: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(quaternions, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise OrientationTrackError(f"{name}: not an array of numbers ({exc})") from None
    if array.ndim not in (1, 2) or array.shape[-1] != 4:
        raise OrientationTrackError(f"{name}: expected shape (N, 4) or (4,), got {array.shape}")
    return array


def roll_pitch(quaternions: ArrayLike) -> NDArray[np.float64]:
    """Roll and pitch of ``R_world_imu`` (ROS RPY, ``R = Rz(yaw) Ry(pitch) Rx(roll)``).

    Args:
        quaternions: (N, 4) or (4,) xyzw; need not be normalised.

    Returns:
        (N, 2) or (2,) [roll, pitch] [rad]; roll in (-pi, pi], pitch in [-pi/2, pi/2].
    """
    q = _quaternion_array(quaternions, "roll_pitch")
    q2 = np.atleast_2d(q)
    norm2 = np.einsum("ij,ij->i", q2, q2)
    if not np.all(np.isfinite(norm2)) or np.any(norm2 == 0.0):
        bad = int(np.flatnonzero(~np.isfinite(norm2) | (norm2 == 0.0))[0])
        raise OrientationTrackError(f"roll_pitch: quaternion {bad} is zero or not finite")
    x, y, z, w = (q2[:, i] / np.sqrt(norm2) for i in range(4))
    # Third row of R_world_imu = world up in the IMU frame.
    u0 = 2.0 * (x * z - w * y)
    u1 = 2.0 * (y * z + w * x)
    u2 = 1.0 - 2.0 * (x * x + y * y)
    out = np.column_stack([np.arctan2(u1, u2), np.arcsin(np.clip(-u0, -1.0, 1.0))])
    return out[0] if q.ndim == 1 else out


def roll_pitch_jacobian(quaternions: ArrayLike) -> NDArray[np.float64]:
    """d(roll, pitch) / d(dtheta_x, dtheta_y) for a world-frame tilt error.

    The error is ``R_true = Exp(dtheta) R_est`` with dtheta in the world frame;
    its z part (yaw) does not move roll or pitch. Singular at pitch = +-90 deg.

    Args:
        quaternions: (N, 4) xyzw.

    Returns:
        (N, 2, 2) [rad/rad].
    """
    q = np.atleast_2d(_quaternion_array(quaternions, "roll_pitch_jacobian"))
    matrices = Rotation.from_quat(q).as_matrix()
    u = matrices[:, 2, :]
    # du = R^T (e_z x dtheta) = R[1, :] dtheta_x - R[0, :] dtheta_y
    du_dx = matrices[:, 1, :]
    du_dy = -matrices[:, 0, :]
    s12 = u[:, 1] ** 2 + u[:, 2] ** 2
    jac = np.empty((q.shape[0], 2, 2))
    for col, du in enumerate((du_dx, du_dy)):
        jac[:, 0, col] = (u[:, 2] * du[:, 1] - u[:, 1] * du[:, 2]) / s12
        jac[:, 1, col] = -du[:, 0] / np.sqrt(s12)
    return jac


def _readonly(array: NDArray, copy: bool = True) -> NDArray:
    out = np.array(array, copy=copy)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class OrientationTrack:
    """IMU orientation over time, as estimated by the filter (or given by a dataset).

    Attributes:
        stamps: (M,) [s], strictly increasing.
        quaternions: (M, 4) xyzw of ``R_world_imu``, unit norm. Yaw is whatever
            the gyro integrated to (not observable); use roll and pitch.
        roll_pitch_covariance: (M, 2, 2) [rad^2] covariance of (roll, pitch), or None.
        gyro_bias: (M, 3) estimated gyro bias, IMU frame [rad/s], or None.
        gyro_bias_covariance: (M, 3, 3) [(rad/s)^2], or None.
        n_skipped: samples skipped because a gyro or accel value was not finite.
        skipped_rows: (n_skipped,) their 0-based row indices in the input.
        n_accel_rejected: accelerometer updates rejected by the gravity-magnitude gate.
        gaps: (start, end) stamps [s] of gaps between used samples longer than
            the allowed limit.
    """

    stamps: NDArray[np.float64]
    quaternions: NDArray[np.float64]
    roll_pitch_covariance: NDArray[np.float64] | None = None
    gyro_bias: NDArray[np.float64] | None = None
    gyro_bias_covariance: NDArray[np.float64] | None = None
    n_skipped: int = 0
    skipped_rows: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    n_accel_rejected: int = 0
    gaps: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps, dtype=np.float64)
        if stamps.ndim != 1 or stamps.shape[0] == 0:
            raise OrientationTrackError(
                f"OrientationTrack: stamps must have shape (M,) with M >= 1, got {stamps.shape}"
            )
        m = stamps.shape[0]
        if not np.all(np.isfinite(stamps)):
            bad = int(np.flatnonzero(~np.isfinite(stamps))[0])
            raise OrientationTrackError(f"OrientationTrack: stamp {bad} is not finite")
        steps = np.flatnonzero(np.diff(stamps) <= 0.0)
        if steps.size:
            k = int(steps[0]) + 1
            raise OrientationTrackError(
                f"OrientationTrack: stamp {k} ({float(stamps[k])!r}) is not after stamp {k - 1} "
                f"({float(stamps[k - 1])!r}); stamps must increase strictly"
            )
        quaternions = _quaternion_array(self.quaternions, "OrientationTrack.quaternions")
        if quaternions.shape != (m, 4):
            raise OrientationTrackError(
                f"OrientationTrack: quaternions must have shape ({m}, 4), got {quaternions.shape}"
            )
        norms = np.linalg.norm(quaternions, axis=1)
        bad_norm = np.flatnonzero(~(np.abs(norms - 1.0) <= UNIT_NORM_TOLERANCE))
        if bad_norm.size:
            i = int(bad_norm[0])
            raise OrientationTrackError(
                f"OrientationTrack: quaternion {i} has norm {float(norms[i])!r}, expected 1"
            )
        object.__setattr__(self, "stamps", _readonly(stamps))
        object.__setattr__(self, "quaternions", _readonly(quaternions))
        for name, shape in (
            ("roll_pitch_covariance", (m, 2, 2)),
            ("gyro_bias", (m, 3)),
            ("gyro_bias_covariance", (m, 3, 3)),
        ):
            value = getattr(self, name)
            if value is None:
                continue
            array = np.asarray(value, dtype=np.float64)
            if array.shape != shape:
                raise OrientationTrackError(
                    f"OrientationTrack: {name} must have shape {shape}, got {array.shape}"
                )
            object.__setattr__(self, name, _readonly(array))
        skipped = np.asarray(self.skipped_rows, dtype=np.int64).reshape(-1)
        object.__setattr__(self, "skipped_rows", _readonly(skipped))

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    @property
    def span(self) -> tuple[float, float]:
        """(first, last) stamp [s]."""
        return float(self.stamps[0]), float(self.stamps[-1])

    @cached_property
    def _slerp(self) -> Slerp | None:
        if len(self) < 2:
            return None
        return Slerp(self.stamps, Rotation.from_quat(self.quaternions))

    def outside(self, stamps: ArrayLike) -> NDArray[np.bool_]:
        """(N,) True where a stamp is outside the covered span (or not finite)."""
        s = np.asarray(stamps, dtype=np.float64)
        t0, t1 = self.span
        return ~((s >= t0) & (s <= t1))

    def at(self, stamps: ArrayLike) -> NDArray[np.float64]:
        """Orientation at ``stamps`` by SLERP between the neighbouring samples.

        Args:
            stamps: (N,) [s] (or a scalar), inside the span of the track.

        Returns:
            (N, 4) xyzw (or (4,) for a scalar).

        Raises:
            OutOfRangeError: a stamp outside the span (names the first one).
        """
        s = np.asarray(stamps, dtype=np.float64)
        if s.ndim > 1:
            raise OrientationTrackError(f"OrientationTrack.at: stamps must be (N,), got {s.shape}")
        flat = np.atleast_1d(s)
        bad = np.flatnonzero(self.outside(flat))
        if bad.size:
            t0, t1 = self.span
            i = int(bad[0])
            raise OutOfRangeError(
                f"stamp {float(flat[i])!r} (index {i}) is outside the IMU span "
                f"[{t0!r}, {t1!r}] s ({bad.size} of {flat.size} stamps outside)"
            )
        if self._slerp is None:
            out = np.repeat(self.quaternions[:1], flat.size, axis=0)
        else:
            out = self._slerp(flat).as_quat()
        return out[0] if s.ndim == 0 else out

    def angular_velocity(self, stamps: ArrayLike) -> NDArray[np.float64]:
        """(N, 3) world-frame angular velocity of :meth:`at` at ``stamps`` [rad/s].

        The time derivative of the SLERP between the neighbouring samples
        (constant along a segment; a stamp on a sample takes the segment that
        starts there); zero for a one-sample track. Stamps must be inside the span.
        """
        flat = np.atleast_1d(np.asarray(stamps, dtype=np.float64))
        self.at(flat)  # range and shape checks, one message
        if len(self) < 2:
            return np.zeros((flat.size, 3))
        k = np.clip(np.searchsorted(self.stamps, flat, side="right") - 1, 0, len(self) - 2)
        start = Rotation.from_quat(self.quaternions[k])
        step = (start.inv() * Rotation.from_quat(self.quaternions[k + 1])).as_rotvec()
        # R(t) = R_k exp(s [w_k]): body rate w_k / dt, world rate R_k w_k / dt
        return start.apply(step) / (self.stamps[k + 1] - self.stamps[k])[:, None]


def frames_orientation_table(
    track: OrientationTrack, frame_ids: ArrayLike, stamps: ArrayLike
) -> NDArray[np.float64]:
    """Per-frame IMU quaternion table (the ``imu_q*`` columns) from a track.

    Args:
        track: the IMU orientation track.
        frame_ids: (N,) frame ids (for error messages).
        stamps: (N,) frame stamps [s].

    Returns:
        (N, 4) xyzw of ``R_world_imu`` at each frame stamp.

    Raises:
        OutOfRangeError: a frame stamp outside the IMU span (names the frame).
    """
    ids = np.asarray(frame_ids)
    s = np.asarray(stamps, dtype=np.float64)
    if ids.ndim != 1 or s.ndim != 1 or ids.shape != s.shape:
        raise OrientationTrackError(
            f"frames_orientation_table: frame_ids and stamps must both be (N,), got "
            f"{ids.shape} and {s.shape}"
        )
    bad = np.flatnonzero(track.outside(s))
    if bad.size:
        t0, t1 = track.span
        i = int(bad[0])
        raise OutOfRangeError(
            f"frame {ids[i]} at stamp {float(s[i])!r} s is outside the IMU span [{t0!r}, {t1!r}] s "
            f"({bad.size} of {s.size} frames outside)"
        )
    return track.at(s)
