"""Torso (IMU) roll and pitch from gyro and accelerometer: an error-state EKF.

State (see docs/estimation.md):
- nominal orientation ``q_world_imu`` (full unit quaternion, xyzw), kept outside
  the Kalman state;
- Kalman state ``x`` (filterpy, 5 x 1): ``[dtheta_x, dtheta_y, b_x, b_y, b_z]``,
  the world-frame tilt error (``R_true = Exp(dtheta) R_est``; reset to zero
  after each update, when it is folded into the quaternion) and the gyro bias
  [rad/s] in the IMU frame.

The yaw error (world z of dtheta) is left out on purpose: the gravity
measurement does not see it, and nothing else in the linearised model depends
on it, so dropping it is the exact marginal of the 6-state filter. Yaw is
"free": it is the bias-corrected gyro integral, with no covariance and no
correction. Roll and pitch (and their covariance) are the outputs.

Prediction uses filterpy's ``predict()`` with ``predict_x`` overridden (the hook
filterpy documents for a nonlinear state propagation): the quaternion is
integrated with the bias-corrected rate, while filterpy propagates
``P = F P F^T + Q``. The update is filterpy's ``update()`` (Joseph form) with a
per-sample measurement noise from the accelerometer gate.
"""

from __future__ import annotations

import functools
import logging
import math
import warnings
from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation.exceptions import EstimationConfigError, ImuDataError, ImuGapWarning
from estimation.imu_log import ImuSamples, first_non_increasing
from estimation.imu_sim import STANDARD_GRAVITY, ImuSpec
from estimation.orientation import OrientationTrack, roll_pitch_jacobian

logger = logging.getLogger(__name__)

_BMI088 = ImuSpec.bmi088()


@dataclass(frozen=True)
class EkfConfig:
    """Everything that configures the filter (defaults: a BMI088 on a standing robot).

    Attributes:
        gyro_noise_density: [rad/s/sqrt(Hz)] white gyro noise.
        gyro_bias_random_walk: [rad/s^2/sqrt(Hz)] bias drift; default 5e-5, larger
            than the datasheet bias stability to follow thermal drift
            (~0.015 deg/s/K) of a warming robot.
        accel_noise_density: [m/s^2/sqrt(Hz)] white accelerometer noise.
        accel_extra_noise_density: [m/s^2/sqrt(Hz)] white noise added (in
            quadrature) to ``accel_noise_density`` for unmodelled linear
            acceleration (body sway, vibration); default 3.5e-3, i.e. 0.05 m/s^2
            per sample at 200 Hz. A density keeps the tuning rate-independent.
        initial_tilt_std: [rad] std of the initial roll / pitch from the first
            accelerometer samples.
        initial_gyro_bias_std: [rad/s] std of the initial (zero) gyro bias.
        accel_inflation_scale: [m/s^2] s in the noise inflation
            ``R = R0 (1 + (d / s)^2)``, d = | |a| - g |; ``inf`` disables it.
        accel_reject_threshold: [m/s^2] samples with d above it are not used; ``inf``
            disables the gate.
        init_window: [s] accelerometer samples in [t0, t0 + init_window] set the
            initial roll / pitch (at least the first sample).
        gravity: [m/s^2] magnitude of gravity.
    """

    gyro_noise_density: float = _BMI088.gyro_noise_density
    gyro_bias_random_walk: float = 5e-5
    accel_noise_density: float = _BMI088.accel_noise_density
    accel_extra_noise_density: float = 3.5e-3
    initial_tilt_std: float = math.radians(2.0)
    initial_gyro_bias_std: float = math.radians(1.0)
    accel_inflation_scale: float = 0.2
    accel_reject_threshold: float = 1.0
    init_window: float = 0.1
    gravity: float = STANDARD_GRAVITY

    def __post_init__(self) -> None:
        may_be_zero = {"accel_extra_noise_density", "init_window"}
        may_be_inf = {"accel_inflation_scale", "accel_reject_threshold"}
        for f in fields(self):
            value = getattr(self, f.name)
            ok = isinstance(value, int | float) and not math.isnan(value)
            ok = ok and (value > 0 or (f.name in may_be_zero and value == 0))
            ok = ok and (math.isfinite(value) or f.name in may_be_inf)
            if not ok:
                rule = "> 0" if f.name not in may_be_zero else ">= 0"
                rule += " (inf allowed)" if f.name in may_be_inf else ", finite"
                raise EstimationConfigError(f"EkfConfig: {f.name} must be {rule}, got {value!r}")

    @classmethod
    def from_imu_spec(cls, spec: ImuSpec, **overrides: float) -> EkfConfig:
        """Noise model matched to a sensor spec (e.g. the one a simulation used).

        No extra accelerometer noise (``accel_extra_noise_density = 0``): the spec is the
        whole truth, as in a simulation without linear acceleration.
        """
        base = cls(
            gyro_noise_density=spec.gyro_noise_density,
            gyro_bias_random_walk=max(spec.gyro_bias_random_walk, 1e-9),
            accel_noise_density=spec.accel_noise_density,
            accel_extra_noise_density=0.0,
            initial_gyro_bias_std=max(spec.gyro_bias_initial_std, 1e-9),
        )
        try:
            return replace(base, **overrides)
        except TypeError:
            valid = ", ".join(f.name for f in fields(cls))
            raise EstimationConfigError(
                f"EkfConfig.from_imu_spec: unknown setting in {sorted(overrides)}; valid: {valid}"
            ) from None


@functools.cache
def _tilt_bias_kf() -> type:
    """The filterpy EKF class whose ``predict_x`` integrates the gyro into the nominal
    quaternion. filterpy imports scipy.stats (about 1.5 s): only a run that filters an
    IMU log pays for it."""
    from filterpy.kalman import ExtendedKalmanFilter

    class TiltBiasKF(ExtendedKalmanFilter):
        def __init__(self) -> None:
            super().__init__(dim_x=5, dim_z=3)
            self.q = [0.0, 0.0, 0.0, 1.0]  # nominal q_world_imu, xyzw

        def predict_x(self, u: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> None:
            # u = (omega_x, omega_y, omega_z, dt): measured mean rate over the step.
            b = self.x[2:5, 0]
            wx, wy, wz = (u[0] - b[0]) * u[3], (u[1] - b[1]) * u[3], (u[2] - b[2]) * u[3]
            self.q = _normalized(_mul(self.q, _exp(wx, wy, wz)))
            # The tilt error stays zero: the nominal orientation absorbs the motion.

    return TiltBiasKF


def _exp(ax: float, ay: float, az: float) -> list[float]:
    """Quaternion (xyzw) of the rotation vector (ax, ay, az) [rad]."""
    angle = math.sqrt(ax * ax + ay * ay + az * az)
    if angle < 1e-8:
        s = 0.5 - angle * angle / 48.0
    else:
        s = math.sin(0.5 * angle) / angle
    return [ax * s, ay * s, az * s, math.cos(0.5 * angle)]


def _mul(p: list[float], q: list[float]) -> list[float]:
    """Hamilton product p * q of xyzw quaternions."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return [
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
        pw * qw - px * qx - py * qy - pz * qz,
    ]


def _normalized(q: list[float]) -> list[float]:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[3] < 0.0:
        n = -n  # keep w >= 0 (same rotation)
    return [q[0] / n, q[1] / n, q[2] / n, q[3] / n]


def _rows(q: list[float]) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """The three rows of R_world_imu of the xyzw quaternion q."""
    x, y, z, w = q
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)),
        (2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)),
        (2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)),
    )


def quaternion_from_accel(accel: ArrayLike) -> NDArray[np.float64]:
    """Orientation with zero yaw whose up direction matches a specific force.

    Args:
        accel: (3,) or (K, 3) specific force in the IMU frame [m/s^2] (the mean is used).

    Returns:
        (4,) xyzw of R_world_imu with roll = atan2(a_y, a_z),
        pitch = atan2(-a_x, hypot(a_y, a_z)), yaw = 0.
    """
    a = np.atleast_2d(np.asarray(accel, dtype=np.float64)).mean(axis=0)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not np.any(a):
        raise ImuDataError(f"quaternion_from_accel: need finite, non-zero (3,) accel, got {a}")
    roll = math.atan2(a[1], a[2])
    pitch = math.atan2(-a[0], math.hypot(a[1], a[2]))
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return np.array([sr * cp, cr * sp, -sr * sp, cr * cp])  # Ry(pitch) * Rx(roll)


def _vector3(value: ArrayLike, name: str) -> list[float]:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ImuDataError(f"OrientationEKF: {name} must be finite (3,), got {value!r}")
    return [float(v) for v in array]


class OrientationEKF:
    """Error-state EKF of IMU roll, pitch and gyro bias (see module docstring).

    Args:
        config: noise model, gate and initial uncertainty (default: BMI088).
        sample_rate: [Hz] accelerometer sample rate (sets the per-sample noise
            variance ``(accel_noise_density^2 + accel_extra_noise_density^2) * sample_rate``).
        quaternion: (4,) xyzw initial R_world_imu.
        gyro_bias: (3,) initial gyro bias [rad/s].
    """

    def __init__(
        self,
        config: EkfConfig | None = None,
        *,
        sample_rate: float,
        quaternion: ArrayLike = (0.0, 0.0, 0.0, 1.0),
        gyro_bias: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        self.config = EkfConfig() if config is None else config
        if not isinstance(self.config, EkfConfig):
            raise EstimationConfigError(f"OrientationEKF: config must be EkfConfig, got {config!r}")
        if not isinstance(sample_rate, int | float) or not (0 < sample_rate < math.inf):
            raise EstimationConfigError(
                f"OrientationEKF: sample_rate must be a finite number > 0 [Hz], got {sample_rate!r}"
            )
        q = np.asarray(quaternion, dtype=np.float64).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not np.linalg.norm(q) > 0:
            raise EstimationConfigError(
                f"OrientationEKF: quaternion must be a finite non-zero (4,) xyzw, got {quaternion!r}"
            )
        c = self.config
        self.sample_rate = float(sample_rate)
        self.kf = _tilt_bias_kf()()
        self.kf.q = _normalized([float(v) for v in q])
        self.kf.x[2:5, 0] = _vector3(gyro_bias, "gyro_bias")
        self.kf.P = np.diag([c.initial_tilt_std**2] * 2 + [c.initial_gyro_bias_std**2] * 3)
        self._accel_variance = (
            c.accel_noise_density**2 + c.accel_extra_noise_density**2
        ) * self.sample_rate
        self._R = np.eye(3)
        self._z = np.zeros((3, 1))
        self._H = np.zeros((3, 5))
        self._hx = np.zeros((3, 1))
        self._dt = math.nan
        self.n_accel_rejected = 0

    @property
    def quaternion(self) -> NDArray[np.float64]:
        """(4,) xyzw of R_world_imu (yaw: free gyro integral)."""
        return np.array(self.kf.q)

    @property
    def gyro_bias(self) -> NDArray[np.float64]:
        """(3,) estimated gyro bias, IMU frame [rad/s]."""
        return self.kf.x[2:5, 0].copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """(5, 5) covariance of [dtheta_x, dtheta_y (world tilt) [rad], bias (3) [rad/s]]."""
        return self.kf.P.copy()

    def roll_pitch(self) -> NDArray[np.float64]:
        """(2,) [roll, pitch] [rad] (ROS RPY)."""
        x, y, z, w = self.kf.q
        u0 = 2.0 * (x * z - w * y)
        u1 = 2.0 * (y * z + w * x)
        u2 = 1.0 - 2.0 * (x * x + y * y)
        return np.array([math.atan2(u1, u2), math.asin(max(-1.0, min(1.0, -u0)))])

    def roll_pitch_covariance(self) -> NDArray[np.float64]:
        """(2, 2) covariance of (roll, pitch) [rad^2]."""
        jac = roll_pitch_jacobian(np.array(self.kf.q))[0]
        return jac @ self.kf.P[:2, :2] @ jac.T

    def predict(self, omega: ArrayLike, dt: float) -> None:
        """Propagate over ``dt`` [s] with the measured rate ``omega`` (3,) [rad/s].

        For samples at both ends of the step, pass their mean (trapezoid rule).
        """
        w = _vector3(omega, "omega")
        if not isinstance(dt, int | float) or not (0 < dt < math.inf):
            raise ImuDataError(f"OrientationEKF.predict: dt must be > 0 [s], got {dt!r}")
        self._predict(w[0], w[1], w[2], float(dt))

    def update_accel(self, accel: ArrayLike) -> bool:
        """Correct roll / pitch (and bias) with one accelerometer sample (3,) [m/s^2].

        Returns:
            False if the sample was rejected by the gravity-magnitude gate.
        """
        a = _vector3(accel, "accel")
        return self._update(a[0], a[1], a[2])

    def _set_dt(self, dt: float) -> None:
        c = self.config
        q_theta = c.gyro_noise_density**2 * dt
        q_bias = c.gyro_bias_random_walk**2 * dt
        Q = self.kf.Q
        Q[0, 0] = Q[1, 1] = q_theta
        Q[2, 2] = Q[3, 3] = Q[4, 4] = q_bias
        self._dt = dt

    def _predict(self, wx: float, wy: float, wz: float, dt: float) -> None:
        if dt != self._dt:
            self._set_dt(dt)
        r0, r1, _ = _rows(self.kf.q)
        F = self.kf.F
        # d(dtheta)/d(bias) = -R_world_imu dt (rows x, y) at the start of the step
        F[0, 2], F[0, 3], F[0, 4] = -r0[0] * dt, -r0[1] * dt, -r0[2] * dt
        F[1, 2], F[1, 3], F[1, 4] = -r1[0] * dt, -r1[1] * dt, -r1[2] * dt
        self.kf.predict(u=(wx, wy, wz, dt))

    def _update(self, ax: float, ay: float, az: float) -> bool:
        c = self.config
        deviation = abs(math.sqrt(ax * ax + ay * ay + az * az) - c.gravity)
        if deviation > c.accel_reject_threshold:
            self.n_accel_rejected += 1
            return False
        variance = self._accel_variance * (1.0 + (deviation / c.accel_inflation_scale) ** 2)
        R = self._R
        R[0, 0] = R[1, 1] = R[2, 2] = variance
        r0, r1, r2 = _rows(self.kf.q)
        g = c.gravity
        H, hx, z = self._H, self._hx, self._z
        # accel = g R^T e_z + g R^T (e_z x dtheta): columns R[1, :] and -R[0, :]
        H[0, 0], H[1, 0], H[2, 0] = g * r1[0], g * r1[1], g * r1[2]
        H[0, 1], H[1, 1], H[2, 1] = -g * r0[0], -g * r0[1], -g * r0[2]
        hx[0, 0], hx[1, 0], hx[2, 0] = g * r2[0], g * r2[1], g * r2[2]
        z[0, 0], z[1, 0], z[2, 0] = ax, ay, az
        self.kf.update(z, HJacobian=lambda _x: H, Hx=lambda _x: hx, R=R)
        x = self.kf.x
        dx, dy = float(x[0, 0]), float(x[1, 0])
        # Fold the tilt error into the nominal (left, world-frame perturbation).
        self.kf.q = _normalized(_mul(_exp(dx, dy, 0.0), self.kf.q))
        x[0, 0] = x[1, 0] = 0.0
        return True


def _gaps(stamps: NDArray[np.float64], max_gap: float) -> tuple[tuple[float, float], ...]:
    steps = np.diff(stamps)
    where = np.flatnonzero(steps > max_gap)
    return tuple((float(stamps[i]), float(stamps[i + 1])) for i in where)


def estimate_orientation(
    samples: ImuSamples,
    *,
    config: EkfConfig | None = None,
    max_gap: float = 0.05,
    source: str = "IMU samples",
) -> OrientationTrack:
    """Run the orientation EKF over all samples.

    Roll / pitch start from the mean accelerometer reading over
    ``config.init_window``; the gyro bias starts at zero. Each step integrates
    the mean of the two neighbouring gyro samples (trapezoid), then updates with
    the accelerometer sample. Samples with a non-finite gyro or accel value are
    skipped (the filter coasts over them) and counted on the result.

    Args:
        samples: the IMU samples.
        config: filter configuration (default ``EkfConfig()``, a BMI088).
        max_gap: [s] longest allowed step between used samples; longer gaps are
            reported with a logged warning and an ``ImuGapWarning``.
        source: name of the data for messages (e.g. the file path).

    Returns:
        OrientationTrack at the stamps of the used samples.

    Raises:
        ImuDataError: stamps not strictly increasing (names the row), or no
            finite sample.
    """
    if not isinstance(samples, ImuSamples):
        raise ImuDataError(f"{source}: estimate_orientation needs ImuSamples, got {samples!r}")
    config = EkfConfig() if config is None else config
    if not isinstance(max_gap, int | float) or not max_gap > 0:
        raise EstimationConfigError(f"estimate_orientation: max_gap must be > 0 [s], got {max_gap}")
    _check_stamps(samples.stamps, source)
    used = _finite_samples(samples, source)
    gaps = _warn_of_gaps(used.stamps, max_gap, source)
    ekf = OrientationEKF(
        config,
        sample_rate=_sample_rate(used.stamps),
        quaternion=_start_quaternion(used, config, source),
    )
    history = _filter(ekf, used)
    jac = roll_pitch_jacobian(history.quaternions)
    return OrientationTrack(
        stamps=used.stamps,
        quaternions=history.quaternions,
        roll_pitch_covariance=jac @ history.tilt_covariance @ np.swapaxes(jac, 1, 2),
        gyro_bias=history.bias,
        gyro_bias_covariance=history.bias_covariance,
        n_skipped=int(used.skipped_rows.size),
        skipped_rows=used.skipped_rows,
        n_accel_rejected=ekf.n_accel_rejected,
        gaps=gaps,
    )


@dataclass(frozen=True)
class _UsedSamples:
    """The samples the filter uses: those with finite gyro and accel values."""

    stamps: NDArray[np.float64]
    """(m,) [s]."""
    gyro: NDArray[np.float64]
    """(m, 3) [rad/s]."""
    accel: NDArray[np.float64]
    """(m, 3) [m/s^2]."""
    skipped_rows: NDArray[np.intp]
    """Rows of the input left out (a non-finite value)."""


@dataclass(frozen=True)
class _FilterHistory:
    """The filter's state after every used sample (the first: the start)."""

    quaternions: NDArray[np.float64]
    """(m, 4) xyzw of R_world_imu."""
    tilt_covariance: NDArray[np.float64]
    """(m, 2, 2) covariance of the world-frame tilt error [rad^2]."""
    bias: NDArray[np.float64]
    """(m, 3) gyro bias [rad/s]."""
    bias_covariance: NDArray[np.float64]
    """(m, 3, 3) [rad^2/s^2]."""


def _check_stamps(stamps: NDArray[np.float64], source: str) -> None:
    """Stamps must increase strictly; the error names the first row that does not."""
    k = first_non_increasing(stamps)
    if k is not None:
        raise ImuDataError(
            f"{source}: stamp of row {k} ({float(stamps[k])!r} s) is not after row {k - 1} "
            f"({float(stamps[k - 1])!r} s); stamps must increase strictly"
        )


def _finite_samples(samples: ImuSamples, source: str) -> _UsedSamples:
    """The samples with finite values; the skipped ones are logged (none finite: error)."""
    finite = samples.finite_mask()
    skipped_rows = np.flatnonzero(~finite)
    if skipped_rows.size == finite.size:
        raise ImuDataError(f"{source}: none of the {finite.size} samples is finite")
    if skipped_rows.size:
        logger.info(
            "%s: skipped %d of %d samples with non-finite values (first: row %d)",
            source,
            skipped_rows.size,
            finite.size,
            skipped_rows[0],
        )
    return _UsedSamples(
        samples.stamps[finite], samples.gyro[finite], samples.accel[finite], skipped_rows
    )


def _warn_of_gaps(
    stamps: NDArray[np.float64], max_gap: float, source: str
) -> tuple[tuple[float, float], ...]:
    """(start, end) [s] of the steps longer than ``max_gap``, logged and warned about."""
    gaps = _gaps(stamps, max_gap)
    if gaps:
        longest = max(b - a for a, b in gaps)
        message = (
            f"{source}: {len(gaps)} gap(s) longer than max_gap={max_gap} s (longest "
            f"{longest:.4g} s; first from {gaps[0][0]!r} s to {gaps[0][1]!r} s); "
            "the filter coasts on the gyro there"
        )
        logger.warning(message)
        # stacklevel 3: the warning points at estimate_orientation's caller
        warnings.warn(message, ImuGapWarning, stacklevel=3)
    return gaps


def _sample_rate(stamps: NDArray[np.float64]) -> float:
    """[Hz] from the median step; 100 Hz for a single sample."""
    return 1.0 / float(np.median(np.diff(stamps))) if stamps.size > 1 else 100.0


def _start_quaternion(used: _UsedSamples, config: EkfConfig, source: str) -> NDArray[np.float64]:
    """The initial orientation from the accelerometer over ``config.init_window``, gated
    on the gravity magnitude when any sample passes the gate."""
    stamps, accel = used.stamps, used.accel
    window = stamps <= stamps[0] + config.init_window
    init_accel = accel[window]
    magnitude_ok = (
        np.abs(np.linalg.norm(init_accel, axis=1) - config.gravity) <= config.accel_reject_threshold
    )
    if magnitude_ok.any():
        init_accel = init_accel[magnitude_ok]
    try:
        return quaternion_from_accel(init_accel)
    except ImuDataError:
        mean = [float(v) for v in init_accel.mean(axis=0)] if len(init_accel) else []
        raise ImuDataError(
            f"{source}: the accelerometer reads {mean} m/s^2 (mean of the first "
            f"{config.init_window:g} s, {len(init_accel)} samples): no gravity to start the "
            "filter from; are the accel_x, accel_y, accel_z columns filled, in m/s^2?"
        ) from None


def _filter(ekf: OrientationEKF, used: _UsedSamples) -> _FilterHistory:
    """Predict with the trapezoid gyro rate and update with the accelerometer, sample by
    sample (plain Python lists in the loop: it runs at the IMU's rate)."""
    m = used.stamps.size
    quaternions = np.empty((m, 4))
    tilt_cov = np.empty((m, 2, 2))
    bias = np.empty((m, 3))
    bias_cov = np.empty((m, 3, 3))
    kf = ekf.kf
    quaternions[0] = kf.q
    tilt_cov[0] = kf.P[:2, :2]
    bias[0] = kf.x[2:5, 0]
    bias_cov[0] = kf.P[2:5, 2:5]
    gyro_list = used.gyro.tolist()
    accel_list = used.accel.tolist()
    dts = np.diff(used.stamps).tolist()
    for i in range(1, m):
        g0, g1 = gyro_list[i - 1], gyro_list[i]
        ekf._predict(
            0.5 * (g0[0] + g1[0]), 0.5 * (g0[1] + g1[1]), 0.5 * (g0[2] + g1[2]), dts[i - 1]
        )
        a = accel_list[i]
        ekf._update(a[0], a[1], a[2])
        quaternions[i] = kf.q
        P = kf.P
        tilt_cov[i] = P[:2, :2]
        bias[i] = kf.x[2:5, 0]
        bias_cov[i] = P[2:5, 2:5]
    return _FilterHistory(quaternions, tilt_cov, bias, bias_cov)
