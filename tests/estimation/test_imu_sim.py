"""The IMU simulator against analytic motion and the noise model's statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation import (
    STANDARD_GRAVITY,
    EstimationConfigError,
    ImuDataError,
    ImuSpec,
    angular_velocity,
    mounted,
    pivot_acceleration,
    simulate_imu,
    simulate_imu_with_truth,
    standing_sway,
)

NOISE_FREE = ImuSpec(
    name="ideal",
    gyro_noise_density=0.0,
    gyro_bias_random_walk=0.0,
    gyro_bias_initial_std=0.0,
    accel_noise_density=0.0,
)


def _fixed(rotation: Rotation):
    def orientation(t: np.ndarray) -> Rotation:
        return Rotation.from_quat(np.tile(rotation.as_quat(), (np.size(t), 1)))

    return orientation


def _analytic_body_rate(motion, t: np.ndarray) -> np.ndarray:
    """ZYX Euler rates -> body angular velocity, with the angle rates by hand."""
    arg = 2 * np.pi * motion.frequencies[:, :, None] * t + motion.phases[:, :, None]
    rates = np.einsum("ak,akm->am", motion.amplitudes * 2 * np.pi * motion.frequencies, np.cos(arg))
    d = t[None, :] - motion.bump_times[:, None]
    shape = np.exp(-0.5 * (d / motion.bump_width) ** 2)
    rates = rates + motion.bump_amplitudes @ (shape * (-d / motion.bump_width**2))
    roll, pitch, _ = motion.roll_pitch_yaw(t).T
    droll, dpitch, dyaw = rates[0], rates[1], motion.yaw_rate
    return np.column_stack(
        [
            droll - dyaw * np.sin(pitch),
            dpitch * np.cos(roll) + dyaw * np.sin(roll) * np.cos(pitch),
            -dpitch * np.sin(roll) + dyaw * np.cos(roll) * np.cos(pitch),
        ]
    )


def test_angular_velocity_matches_the_analytic_body_rate() -> None:
    motion = standing_sway(20.0, 3.0, seed=4, bumps=5, bump_amplitude_deg=2.0)
    t = np.linspace(0.0, 20.0, 4001)
    got = angular_velocity(motion, t)
    assert np.max(np.abs(got - _analytic_body_rate(motion, t))) < 1e-8
    # and the bumps are really there (fast, a few deg/s)
    assert np.max(np.linalg.norm(got, axis=1)) > math.radians(5.0)


def test_noise_free_gyro_and_accel_of_a_mounted_sensor() -> None:
    torso = standing_sway(10.0, 2.0, seed=1, bumps=2)
    R_torso_sensor = Rotation.from_euler("xyz", [3.0, -4.0, 90.0], degrees=True)
    sensor = mounted(torso, R_torso_sensor)
    t = np.arange(0.0, 10.0, 0.005)
    samples, truth = simulate_imu_with_truth(sensor, t, NOISE_FREE, np.random.default_rng(0))
    # sensor rate = mount^T torso rate
    expected = R_torso_sensor.inv().apply(_analytic_body_rate(torso, t))
    assert np.max(np.abs(samples.gyro - expected)) < 1e-8
    # specific force: world up (+g) seen in the sensor frame
    R_world_sensor = torso(t) * R_torso_sensor
    assert np.allclose(samples.accel, R_world_sensor.inv().apply([0, 0, STANDARD_GRAVITY]))
    assert np.allclose(truth.quaternions, R_world_sensor.as_quat())


def test_pivot_acceleration_matches_a_pendulum() -> None:
    amplitude, omega, arm = 0.1, 2 * np.pi * 0.5, 0.4

    def pendulum(t: np.ndarray) -> Rotation:
        return Rotation.from_euler("x", amplitude * np.sin(omega * np.asarray(t))[:, None])

    t = np.linspace(0.0, 4.0, 101)
    theta = amplitude * np.sin(omega * t)
    dtheta = amplitude * omega * np.cos(omega * t)
    ddtheta = -amplitude * omega**2 * np.sin(omega * t)
    # p = (0, -L sin(theta), L cos(theta))
    expected = np.column_stack(
        [
            np.zeros_like(t),
            -arm * (np.cos(theta) * ddtheta - np.sin(theta) * dtheta**2),
            -arm * (np.sin(theta) * ddtheta + np.cos(theta) * dtheta**2),
        ]
    )
    got = pivot_acceleration(pendulum, (0.0, 0.0, arm))(t)
    assert np.max(np.abs(got - expected)) < 1e-5
    # the simulator adds it to the specific force
    samples = simulate_imu(
        pendulum, t, NOISE_FREE, np.random.default_rng(0), pivot_acceleration(pendulum, (0, 0, arm))
    )
    g_world = np.array([0.0, 0.0, -STANDARD_GRAVITY])
    assert np.allclose(samples.accel, pendulum(t).inv().apply(expected - g_world), atol=1e-5)


def test_white_noise_levels_follow_the_densities() -> None:
    spec = ImuSpec(gyro_bias_random_walk=0.0, gyro_bias_initial_std=0.0)
    rate = 400.0
    t = np.arange(40_000) / rate
    samples = simulate_imu(_fixed(Rotation.identity()), t, spec, np.random.default_rng(1))
    gyro_std = samples.gyro.std(axis=0)
    accel_std = samples.accel.std(axis=0)
    # BMI088 numbers: 0.014 deg/s/sqrt(Hz), 175 ug/sqrt(Hz)
    assert np.allclose(gyro_std, math.radians(0.014) * math.sqrt(rate), rtol=0.03)
    assert np.allclose(accel_std, 175e-6 * STANDARD_GRAVITY * math.sqrt(rate), rtol=0.03)
    mean_tol = 5 * accel_std / math.sqrt(t.size)
    assert np.all(np.abs(samples.accel.mean(axis=0) - [0, 0, STANDARD_GRAVITY]) < mean_tol)


def test_gyro_bias_random_walk_and_initial_spread() -> None:
    spec = ImuSpec(gyro_noise_density=0.0, gyro_bias_random_walk=1e-3, gyro_bias_initial_std=0.0)
    t = np.arange(20_000) * 0.01
    samples = simulate_imu(_fixed(Rotation.identity()), t, spec, np.random.default_rng(2))
    steps = np.diff(samples.gyro, axis=0)
    assert np.allclose(steps.std(axis=0), 1e-3 * math.sqrt(0.01), rtol=0.03)
    spread = ImuSpec(gyro_noise_density=0.0, gyro_bias_random_walk=0.0)
    rng = np.random.default_rng(3)
    starts = np.array(
        [simulate_imu(_fixed(Rotation.identity()), t[:2], spread, rng).gyro[0] for _ in range(400)]
    )
    assert abs(starts.std() / math.radians(0.5) - 1.0) < 0.1
    assert np.allclose(
        simulate_imu(_fixed(Rotation.identity()), t[:3], spread, rng).gyro.std(axis=0), 0.0
    )


def test_standing_sway_is_reproducible_and_bounded() -> None:
    a = standing_sway(30.0, 0.8, seed=7)
    b = standing_sway(30.0, 0.8, seed=7)
    t = np.linspace(0, 30, 3001)
    rpy = a.roll_pitch_yaw(t)
    assert np.array_equal(rpy, b.roll_pitch_yaw(t))
    assert np.max(np.abs(rpy[:, :2])) <= math.radians(0.8) + 1e-15
    assert np.max(np.abs(rpy[:, :2])) > math.radians(0.3)
    assert np.allclose(rpy[:, 2], math.radians(0.05) * t)
    bumpy = standing_sway(30.0, 0.8, seed=7, bumps=3, bump_amplitude_deg=2.0)
    assert bumpy.bump_times.shape == (3,) and np.all(
        (bumpy.bump_times > 1) & (bumpy.bump_times < 29)
    )
    assert np.max(np.abs(bumpy.roll_pitch_yaw(t)[:, :2] - rpy[:, :2])) > math.radians(1.0)


def test_bad_simulator_inputs_raise_named_errors() -> None:
    motion = standing_sway(5.0, 0.5, seed=0)
    t = np.arange(0.0, 1.0, 0.01)
    with pytest.raises(EstimationConfigError, match="rng must be a numpy Generator"):
        simulate_imu(motion, t, ImuSpec(), 42)  # type: ignore[arg-type]
    with pytest.raises(ImuDataError, match=r"stamp 3 \(0.01\) is not after stamp 2"):
        simulate_imu(motion, [0.0, 0.005, 0.02, 0.01], ImuSpec(), np.random.default_rng(0))
    with pytest.raises(EstimationConfigError, match="must return a scipy Rotation of length"):
        simulate_imu(lambda s: Rotation.identity(), t, ImuSpec(), np.random.default_rng(0))
    with pytest.raises(EstimationConfigError, match="gyro_noise_density must be a finite number"):
        ImuSpec(gyro_noise_density=-1.0)
    with pytest.raises(EstimationConfigError, match="amplitude_deg must be finite and >= 0"):
        standing_sway(5.0, -1.0, seed=0)
    with pytest.raises(EstimationConfigError, match="lever_arm must be finite"):
        pivot_acceleration(motion, (0, 0))
