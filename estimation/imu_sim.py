"""Simulated IMU: a Bosch BMI088-like sensor on a swaying humanoid torso.

The sensor model (per axis, sample k at stamp t_k, rate f = 1 / median(dt)):

- gyro_k  = omega_S(t_k) + b_g(t_k) + n_g,  n_g ~ N(0, gyro_noise_density^2 f)
- b_g: initial value ~ N(0, gyro_bias_initial_std^2), then a random walk with
  increments ~ N(0, gyro_bias_random_walk^2 dt)
- accel_k = R_sensor_world (a_W - g_W) + b_a + n_a,  n_a ~ N(0, accel_noise_density^2 f),
  g_W = (0, 0, -9.80665), b_a ~ N(0, accel_bias_std^2) constant

``omega_S`` (angular velocity of the sensor w.r.t. world, sensor frame) is the
exact derivative of the given orientation, by a central difference of the
rotation with a 1e-5 s step (error ~1e-10 rad/s for the motions here).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from estimation.exceptions import EstimationConfigError, ImuDataError
from estimation.imu_log import ImuSamples, first_non_increasing

STANDARD_GRAVITY = 9.80665  # [m/s^2]
GRAVITY_WORLD = np.array([0.0, 0.0, -STANDARD_GRAVITY])  # g_W, z up

OrientationFn = Callable[[NDArray[np.float64]], Rotation]
AccelerationFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class ImuSpec:
    """Noise densities of an IMU, defaults: Bosch BMI088 (see docs/estimation.md).

    Attributes:
        name: the part the numbers describe.
        gyro_noise_density: white rate noise [rad/s/sqrt(Hz)]; BMI088: 0.014 deg/s/sqrt(Hz).
        gyro_bias_random_walk: bias drift [rad/s^2/sqrt(Hz)] (rate random walk).
            The datasheet gives a bias stability of ~2 deg/h (Allan floor); a random
            walk reaching that spread after ~100 s has 2e-6 rad/s^2/sqrt(Hz).
        gyro_bias_initial_std: per-axis spread of the bias at power-up [rad/s];
            the datasheet zero-rate offset of +-1 deg/s taken as 2 sigma.
        accel_noise_density: white specific-force noise [m/s^2/sqrt(Hz)];
            BMI088: 175 ug/sqrt(Hz).
        accel_bias_std: per-axis constant accelerometer bias [m/s^2]. Default 0:
            a constant bias b is indistinguishable from a tilt of b/g and is
            absorbed by the torso_roll / torso_pitch offsets; the datasheet
            zero-g offset (tens of mg) of an uncalibrated part would be ~0.2 m/s^2.
    """

    name: str = "Bosch BMI088"
    gyro_noise_density: float = math.radians(0.014)
    gyro_bias_random_walk: float = 2e-6
    gyro_bias_initial_std: float = math.radians(0.5)
    accel_noise_density: float = 175e-6 * STANDARD_GRAVITY
    accel_bias_std: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "gyro_noise_density",
            "gyro_bias_random_walk",
            "gyro_bias_initial_std",
            "accel_noise_density",
            "accel_bias_std",
        ):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise EstimationConfigError(
                    f"ImuSpec({self.name}): {name} must be a finite number >= 0, got {value!r}"
                )

    @classmethod
    def bmi088(cls) -> ImuSpec:
        """The Bosch BMI088 (the defaults)."""
        return cls()


@dataclass(frozen=True)
class ImuTruth:
    """What the simulator used (for tests).

    Attributes:
        quaternions: (M, 4) xyzw of R_world_sensor.
        omega: (M, 3) true angular velocity, sensor frame [rad/s].
        gyro_bias: (M, 3) gyro bias [rad/s].
        accel_bias: (3,) accelerometer bias [m/s^2].
        linear_acceleration: (M, 3) acceleration of the sensor, world frame [m/s^2].
    """

    quaternions: NDArray[np.float64]
    omega: NDArray[np.float64]
    gyro_bias: NDArray[np.float64]
    accel_bias: NDArray[np.float64]
    linear_acceleration: NDArray[np.float64]


def _evaluate(orientation_fn: OrientationFn, t: NDArray[np.float64]) -> Rotation:
    rotations = orientation_fn(t)
    if not isinstance(rotations, Rotation) or rotations.single or len(rotations) != t.size:
        raise EstimationConfigError(
            f"orientation_fn must return a scipy Rotation of length {t.size} for {t.size} stamps, "
            f"got {type(rotations).__name__}"
        )
    return rotations


def angular_velocity(
    orientation_fn: OrientationFn, stamps: ArrayLike, step: float = 1e-5
) -> NDArray[np.float64]:
    """Angular velocity of the moving frame w.r.t. world, in the moving frame.

    Args:
        orientation_fn: t (M,) [s] -> Rotation R_world_sensor (length M).
        stamps: (M,) [s].
        step: central difference half step [s].

    Returns:
        (M, 3) [rad/s]: ``Log(R(t-h)^T R(t+h)) / 2h`` (second order in h).
    """
    t = np.asarray(stamps, dtype=np.float64)
    before = _evaluate(orientation_fn, t - step)
    after = _evaluate(orientation_fn, t + step)
    return (before.inv() * after).as_rotvec() / (2.0 * step)


def _check_stamps(stamps: ArrayLike) -> NDArray[np.float64]:
    t = np.asarray(stamps, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ImuDataError(f"simulate_imu: stamps must be (M,) with M >= 2, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ImuDataError("simulate_imu: stamps must be finite")
    k = first_non_increasing(t)
    if k is not None:
        raise ImuDataError(
            f"simulate_imu: stamp {k} ({float(t[k])!r}) is not after stamp {k - 1} ({float(t[k - 1])!r})"
        )
    return t


def simulate_imu_with_truth(
    orientation_fn: OrientationFn,
    stamps: ArrayLike,
    spec: ImuSpec,
    rng: np.random.Generator,
    linear_acceleration_fn: AccelerationFn | None = None,
) -> tuple[ImuSamples, ImuTruth]:
    """Like ``simulate_imu``, also returning the true motion and biases."""
    if not isinstance(spec, ImuSpec):
        raise EstimationConfigError(f"simulate_imu: spec must be an ImuSpec, got {spec!r}")
    if not isinstance(rng, np.random.Generator):
        raise EstimationConfigError(
            f"simulate_imu: rng must be a numpy Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )
    t = _check_stamps(stamps)
    m = t.size
    R_world_sensor = _evaluate(orientation_fn, t)
    omega_sensor = angular_velocity(orientation_fn, t)
    if linear_acceleration_fn is None:
        a_world = np.zeros((m, 3))
    else:
        a_world = np.asarray(linear_acceleration_fn(t), dtype=np.float64)
        if a_world.shape != (m, 3):
            raise EstimationConfigError(
                f"linear_acceleration_fn must return shape ({m}, 3), got {a_world.shape}"
            )
    rate = 1.0 / float(np.median(np.diff(t)))
    dt = np.diff(t)
    bias_steps = (
        rng.standard_normal((m - 1, 3)) * (spec.gyro_bias_random_walk * np.sqrt(dt))[:, None]
    )
    gyro_bias = rng.standard_normal(3) * spec.gyro_bias_initial_std + np.vstack(
        [np.zeros((1, 3)), np.cumsum(bias_steps, axis=0)]
    )
    accel_bias = rng.standard_normal(3) * spec.accel_bias_std
    gyro = (
        omega_sensor
        + gyro_bias
        + rng.standard_normal((m, 3)) * (spec.gyro_noise_density * math.sqrt(rate))
    )
    specific_force = R_world_sensor.inv().apply(a_world - GRAVITY_WORLD)
    accel = (
        specific_force
        + accel_bias
        + rng.standard_normal((m, 3)) * (spec.accel_noise_density * math.sqrt(rate))
    )
    samples = ImuSamples(stamps=t, gyro=gyro, accel=accel)
    truth = ImuTruth(
        quaternions=R_world_sensor.as_quat(),
        omega=omega_sensor,
        gyro_bias=gyro_bias,
        accel_bias=accel_bias,
        linear_acceleration=a_world,
    )
    return samples, truth


def simulate_imu(
    orientation_fn: OrientationFn,
    stamps: ArrayLike,
    spec: ImuSpec,
    rng: np.random.Generator,
    linear_acceleration_fn: AccelerationFn | None = None,
) -> ImuSamples:
    """Simulated IMU samples of a sensor moving as ``orientation_fn``.

    Args:
        orientation_fn: t (M,) [s] -> scipy Rotation R_world_sensor (length M).
        stamps: (M,) sample stamps [s], strictly increasing, M >= 2.
        spec: the sensor's noise densities.
        rng: the random generator (all noise and biases are drawn from it).
        linear_acceleration_fn: t (M,) -> (M, 3) acceleration of the sensor in
            the world frame [m/s^2]; default: none (sensor at a fixed point).

    Returns:
        ImuSamples (gyro [rad/s], accel [m/s^2], in the sensor frame).
    """
    samples, _ = simulate_imu_with_truth(orientation_fn, stamps, spec, rng, linear_acceleration_fn)
    return samples


@dataclass(frozen=True)
class SwayMotion:
    """Torso orientation of a standing robot: R_world_torso = Rz(yaw) Ry(pitch) Rx(roll).

    Roll and pitch are sums of low-frequency sinusoids plus smooth bumps (the
    torso reacting to fast neck motions); yaw drifts linearly. Call it with
    t (M,) [s] to get the Rotation (length M).

    Attributes:
        frequencies: (2, K) [Hz] of the roll / pitch sinusoids.
        amplitudes: (2, K) [rad].
        phases: (2, K) [rad].
        bump_times: (B,) [s] centres of the bumps.
        bump_amplitudes: (2, B) [rad] roll / pitch peak of each bump.
        bump_width: [s] standard deviation of the Gaussian bump shape.
        yaw_rate: [rad/s] yaw drift.
    """

    frequencies: NDArray[np.float64]
    amplitudes: NDArray[np.float64]
    phases: NDArray[np.float64]
    bump_times: NDArray[np.float64]
    bump_amplitudes: NDArray[np.float64]
    bump_width: float
    yaw_rate: float

    def roll_pitch_yaw(self, t: ArrayLike) -> NDArray[np.float64]:
        """(M, 3) [roll, pitch, yaw] [rad] at t (M,) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        arg = 2.0 * np.pi * self.frequencies[:, :, None] * t + self.phases[:, :, None]
        angles = np.einsum("ak,akm->am", self.amplitudes, np.sin(arg))
        if self.bump_times.size:
            shape = np.exp(-0.5 * ((t[None, :] - self.bump_times[:, None]) / self.bump_width) ** 2)
            angles = angles + self.bump_amplitudes @ shape
        return np.column_stack([angles[0], angles[1], self.yaw_rate * t])

    def __call__(self, t: NDArray[np.float64]) -> Rotation:
        rpy = self.roll_pitch_yaw(t)
        return Rotation.from_euler("ZYX", rpy[:, ::-1])


def standing_sway(
    duration: float,
    amplitude_deg: float,
    seed: int,
    *,
    n_components: int = 3,
    bumps: int = 0,
    bump_amplitude_deg: float = 1.0,
    bump_width: float = 0.12,
    yaw_drift_deg_per_s: float = 0.05,
) -> SwayMotion:
    """Orientation of a robot standing still with small body sway.

    Args:
        duration: length of the recording [s] (bumps are placed inside it).
        amplitude_deg: peak sway of roll and of pitch [deg] (sum of the sinusoids).
        seed: random seed of frequencies (0.1-0.8 Hz), phases and bump times.
        n_components: sinusoids per axis.
        bumps: number of neck-motion-like bumps (Gaussian pulses on roll/pitch).
        bump_amplitude_deg: peak size of a bump [deg] (sign and axis mix random).
        bump_width: standard deviation of a bump [s].
        yaw_drift_deg_per_s: constant yaw rate [deg/s].

    Returns:
        SwayMotion: t (M,) -> Rotation R_world_torso.
    """
    for name, value in (
        ("duration", duration),
        ("amplitude_deg", amplitude_deg),
        ("bump_amplitude_deg", bump_amplitude_deg),
        ("bump_width", bump_width),
        ("yaw_drift_deg_per_s", yaw_drift_deg_per_s),
    ):
        if not math.isfinite(value) or (value < 0 and name != "yaw_drift_deg_per_s"):
            raise EstimationConfigError(
                f"standing_sway: {name} must be finite and >= 0, got {value}"
            )
    if duration <= 0 or bump_width <= 0:
        raise EstimationConfigError("standing_sway: duration and bump_width must be > 0")
    if n_components < 1 or bumps < 0:
        raise EstimationConfigError("standing_sway: need n_components >= 1 and bumps >= 0")
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.3, 1.0, (2, n_components))
    amplitudes = math.radians(amplitude_deg) * weights / weights.sum(axis=1, keepdims=True)
    frequencies = rng.uniform(0.1, 0.8, (2, n_components))
    phases = rng.uniform(0.0, 2.0 * np.pi, (2, n_components))
    margin = min(1.0, duration / 4.0)
    bump_times = np.sort(rng.uniform(margin, duration - margin, bumps))
    directions = rng.standard_normal((2, bumps))
    directions /= np.maximum(np.linalg.norm(directions, axis=0), 1e-12)
    bump_amplitudes = math.radians(bump_amplitude_deg) * directions
    return SwayMotion(
        frequencies=frequencies,
        amplitudes=amplitudes,
        phases=phases,
        bump_times=bump_times,
        bump_amplitudes=bump_amplitudes,
        bump_width=float(bump_width),
        yaw_rate=math.radians(yaw_drift_deg_per_s),
    )


@dataclass(frozen=True)
class MountedOrientation:
    """Sensor orientation from the torso's: R_world_sensor = R_world_torso * R_torso_sensor."""

    torso: OrientationFn
    R_torso_sensor: Rotation

    def __call__(self, t: NDArray[np.float64]) -> Rotation:
        return self.torso(t) * self.R_torso_sensor


def mounted(torso_fn: OrientationFn, R_torso_sensor: Rotation) -> MountedOrientation:
    """Compose a fixed mounting rotation: sensor = torso * R_torso_sensor."""
    if not isinstance(R_torso_sensor, Rotation) or not R_torso_sensor.single:
        raise EstimationConfigError("mounted: R_torso_sensor must be a single scipy Rotation")
    return MountedOrientation(torso=torso_fn, R_torso_sensor=R_torso_sensor)


@dataclass(frozen=True)
class PivotAcceleration:
    """World acceleration of a point fixed to a body that rotates about a fixed pivot.

    p_W(t) = R_world_body(t) @ lever_arm (pivot at the world origin, e.g. the
    ankles); the acceleration is p'' by a central second difference. Call with
    t (M,) [s] -> (M, 3) [m/s^2].
    """

    body: OrientationFn
    lever_arm: NDArray[np.float64]
    step: float = 1e-3

    def __call__(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=np.float64)
        h = self.step
        p = [_evaluate(self.body, t + d).apply(self.lever_arm) for d in (-h, 0.0, h)]
        return (p[0] - 2.0 * p[1] + p[2]) / (h * h)


def pivot_acceleration(body_fn: OrientationFn, lever_arm: ArrayLike) -> PivotAcceleration:
    """Linear acceleration of the IMU of a torso swaying about the ankles.

    Args:
        body_fn: t (M,) -> Rotation R_world_torso.
        lever_arm: (3,) IMU position relative to the pivot, torso frame [m]
            (e.g. (0, 0, 0.4) for an IMU 0.4 m above the ankles).
    """
    arm = np.asarray(lever_arm, dtype=np.float64)
    if arm.shape != (3,) or not np.all(np.isfinite(arm)):
        raise EstimationConfigError(f"pivot_acceleration: lever_arm must be finite (3,), got {arm}")
    return PivotAcceleration(body=body_fn, lever_arm=arm)
