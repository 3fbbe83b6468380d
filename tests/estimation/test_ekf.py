"""The orientation EKF on simulated BMI088 data: accuracy, bias, consistency, bad input."""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from estimation import (
    STANDARD_GRAVITY,
    EkfConfig,
    EstimationConfigError,
    ImuDataError,
    ImuGapWarning,
    ImuSamples,
    ImuSpec,
    ImuTruth,
    OrientationEKF,
    OrientationTrack,
    OutOfRangeError,
    estimate_orientation,
    frames_orientation_table,
    mounted,
    pivot_acceleration,
    quaternion_from_accel,
    roll_pitch,
    simulate_imu_with_truth,
    standing_sway,
)

MOUNT = Rotation.from_euler("xyz", [2.0, -3.0, 90.0], degrees=True)  # R_torso_imu


@dataclass
class Run:
    samples: ImuSamples
    truth: ImuTruth
    track: OrientationTrack


def _simulate(
    rate: float, duration: float, seed: int, *, lever_arm: bool = True, spec: ImuSpec | None = None
) -> tuple[ImuSamples, ImuTruth]:
    """Standing sway (0.5 deg) with neck-motion bumps (1 deg), IMU 0.4 m above the ankles."""
    torso = standing_sway(duration, 0.5, seed=seed, bumps=max(1, int(duration / 10)))
    accel = pivot_acceleration(torso, (0.02, 0.0, 0.4)) if lever_arm else None
    t = np.arange(0.0, duration, 1.0 / rate)
    rng = np.random.default_rng(seed + 1000)
    return simulate_imu_with_truth(mounted(torso, MOUNT), t, spec or ImuSpec(), rng, accel)


def _errors_deg(track: OrientationTrack, truth: ImuTruth, rows: np.ndarray) -> np.ndarray:
    """(N, 2) roll / pitch error [deg] at the track samples (truth rows given)."""
    return np.degrees(roll_pitch(track.quaternions) - roll_pitch(truth.quaternions[rows]))


@pytest.fixture(scope="module")
def standing_run() -> Run:
    samples, truth = _simulate(200.0, 60.0, seed=11)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ImuGapWarning)  # no gaps here: no warning
        track = estimate_orientation(samples)
    return Run(samples, truth, track)


def test_roll_pitch_rms_below_0_3_deg_at_200_hz(standing_run: Run) -> None:
    track, truth = standing_run.track, standing_run.truth
    assert len(track) == len(standing_run.samples) and track.n_skipped == 0
    after = track.stamps >= 5.0
    errors = _errors_deg(track, truth, np.arange(len(track)))[after]
    rms = np.sqrt(np.mean(errors**2, axis=0))
    assert np.all(rms < 0.3), rms
    assert np.max(np.abs(errors)) < 1.0


def _bias_in_world(track: OrientationTrack, truth: ImuTruth, i: int) -> tuple:
    R = Rotation.from_quat(truth.quaternions[i]).as_matrix()
    error = R @ (track.gyro_bias[i] - truth.gyro_bias[i])
    cov = R @ track.gyro_bias_covariance[i] @ R.T
    return error, np.sqrt(np.diag(cov))


def test_gyro_bias_converges_where_observable(standing_run: Run) -> None:
    """World-horizontal bias: within 3 sigma and 0.02 deg/s from 10 s on (prior 1 deg/s).

    The bias about world-vertical only moves yaw: it stays (nearly) unobserved
    and the filter must say so with a large sigma.
    """
    track, truth = standing_run.track, standing_run.truth
    for t_check in (10.0, 30.0, 59.0):
        i = int(np.searchsorted(track.stamps, t_check))
        error, sigma = _bias_in_world(track, truth, i)
        assert np.all(np.abs(error[:2]) < 3.0 * sigma[:2]), (t_check, error, sigma)
        assert np.all(np.abs(error[:2]) < math.radians(0.02)), (t_check, error)
        assert sigma[2] > math.radians(0.2)


def test_turning_in_place_bias_within_3_sigma_on_every_axis() -> None:
    """Turning at 30 deg/s sweeps the estimate's yaw, which exercises every F entry.

    Matched sensor model, no linear acceleration: the world-vertical bias is
    then weakly observable through the sway and must also lie within 3 sigma.
    """
    duration = 30.0
    torso = standing_sway(duration, 0.5, seed=3, bumps=3, yaw_drift_deg_per_s=30.0)
    t = np.arange(0.0, duration, 0.005)
    spec = ImuSpec()
    samples, truth = simulate_imu_with_truth(
        mounted(torso, MOUNT), t, spec, np.random.default_rng(9)
    )
    track = estimate_orientation(samples, config=EkfConfig.from_imu_spec(spec))
    errors = _errors_deg(track, truth, np.arange(len(track)))[track.stamps >= 5.0]
    assert np.all(np.sqrt(np.mean(errors**2, axis=0)) < 0.3)
    for t_check in (10.0, 20.0, 29.0):
        i = int(np.searchsorted(track.stamps, t_check))
        error, sigma = _bias_in_world(track, truth, i)
        assert np.all(np.abs(error) < 3.0 * sigma), (t_check, error, sigma)
        assert np.all(np.abs(error[:2]) < math.radians(0.02))


def _rotation_error(track: OrientationTrack, truth: ImuTruth) -> np.ndarray:
    return roll_pitch(track.quaternions) - roll_pitch(truth.quaternions)


def test_roll_pitch_nees_is_inside_chi_square_bounds() -> None:
    """NEES of (roll, pitch) with the filter matched to the simulated sensor.

    N independent seeds (motion and noise), 100 Hz, 30 s, no linear
    acceleration (the model's assumption). At a fixed time the N NEES values
    are independent chi2(2) draws, so their sum is chi2(2N). Samples of one run
    are correlated over the filter's time constant (~0.7 s here); checkpoints
    5 s apart are treated as independent (the whitened error's correlation at
    that lag is checked to be ~0), so the pooled sum over K checkpoints is
    chi2(2NK): a two-sided 99 % interval that catches a covariance off by
    ~30 %. The time average over every sample after 10 s is also checked,
    against chi2(2N)/N: the variance of an average of correlated samples is at
    most that of one sample, so that bound is conservative whatever the
    correlation.
    """
    n_seeds, rate, duration = 12, 100.0, 30.0
    spec = ImuSpec()
    config = EkfConfig.from_imu_spec(spec)
    nees, whitened = [], []
    for seed in range(n_seeds):
        samples, truth = _simulate(rate, duration, seed=20 + seed, lever_arm=False, spec=spec)
        track = estimate_orientation(samples, config=config)
        error = _rotation_error(track, truth)
        chol = np.linalg.cholesky(track.roll_pitch_covariance)
        z = np.linalg.solve(chol, error[:, :, None])[:, :, 0]
        whitened.append(z)
        nees.append(np.sum(z**2, axis=1))
    nees_arr = np.array(nees)
    z_arr = np.array(whitened)
    stamps = samples.stamps
    lag = int(5.0 * rate)
    late = z_arr[:, stamps >= 5.0]
    assert abs(np.mean(late[:, :-lag] * late[:, lag:])) < 0.25

    checkpoints = np.searchsorted(stamps, [10.0, 15.0, 20.0, 25.0, 29.9])
    pooled = nees_arr[:, checkpoints].sum()
    dof = 2 * n_seeds * checkpoints.size
    low, high = stats.chi2.ppf([0.005, 0.995], dof)
    assert low < pooled < high, (pooled, low, high)

    average = nees_arr[:, stamps >= 10.0].mean()
    low_avg, high_avg = stats.chi2.ppf([0.005, 0.995], 2 * n_seeds) / n_seeds
    assert low_avg < average < high_avg, (average, low_avg, high_avg)


@pytest.mark.parametrize(("rate", "duration"), [(100.0, 30.0), (1000.0, 12.0)])
def test_other_sample_rates(rate: float, duration: float) -> None:
    samples, truth = _simulate(rate, duration, seed=3)
    track = estimate_orientation(samples)
    after = track.stamps >= 5.0
    errors = _errors_deg(track, truth, np.arange(len(track)))[after]
    assert np.all(np.sqrt(np.mean(errors**2, axis=0)) < 0.3)


def test_nan_samples_are_skipped_and_counted() -> None:
    samples, truth = _simulate(200.0, 20.0, seed=5)
    gyro, accel = samples.gyro.copy(), samples.accel.copy()
    gyro[100, 0] = np.nan
    gyro[2000:2003] = np.nan
    accel[3000, 2] = np.nan
    accel[3500, 1] = np.inf
    bad_rows = [100, 2000, 2001, 2002, 3000, 3500]
    track = estimate_orientation(ImuSamples(samples.stamps, gyro, accel))
    assert track.n_skipped == 6
    assert track.skipped_rows.tolist() == bad_rows
    kept = np.setdiff1d(np.arange(len(samples)), bad_rows)
    assert np.array_equal(track.stamps, samples.stamps[kept])
    errors = _errors_deg(track, truth, kept)[track.stamps >= 5.0]
    assert np.all(np.sqrt(np.mean(errors**2, axis=0)) < 0.3)
    # the skipped stamps are still covered (interpolated)
    q = track.at(samples.stamps[bad_rows])
    assert np.all(np.isfinite(q))
    all_nan = ImuSamples(samples.stamps[:3], np.full((3, 3), np.nan), accel[:3])
    with pytest.raises(ImuDataError, match="none of the 3 samples is finite"):
        estimate_orientation(all_nan)


def test_non_monotonic_stamps_name_the_row() -> None:
    samples, _ = _simulate(200.0, 1.0, seed=6)
    stamps = samples.stamps.copy()
    stamps[57], stamps[58] = stamps[58], stamps[57]
    with pytest.raises(
        ImuDataError, match=r"imu\.csv: stamp of row 58 \(0\.285\d* s\) is not after row 57"
    ):
        estimate_orientation(ImuSamples(stamps, samples.gyro, samples.accel), source="imu.csv")


def test_gap_longer_than_the_limit_warns_and_is_reported(caplog: pytest.LogCaptureFixture) -> None:
    samples, truth = _simulate(200.0, 20.0, seed=7)
    keep = ~((samples.stamps > 10.0) & (samples.stamps < 10.3))
    gappy = ImuSamples(samples.stamps[keep], samples.gyro[keep], samples.accel[keep])
    with caplog.at_level(logging.WARNING, logger="estimation.ekf"):
        with pytest.warns(ImuGapWarning, match=r"1 gap\(s\) longer than max_gap=0.05 s"):
            track = estimate_orientation(gappy)
    assert any("gap(s) longer than" in r.getMessage() for r in caplog.records)
    assert len(track.gaps) == 1
    start, end = track.gaps[0]
    assert start == pytest.approx(10.0) and end == pytest.approx(10.3)
    errors = _errors_deg(track, truth, np.flatnonzero(keep))[track.stamps >= 5.0]
    assert np.all(np.sqrt(np.mean(errors**2, axis=0)) < 0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ImuGapWarning)
        estimate_orientation(gappy, max_gap=0.5)


def test_frames_outside_the_imu_span_raise(standing_run: Run) -> None:
    track = standing_run.track
    table = frames_orientation_table(track, np.array([0, 1]), np.array([1.0, 30.0]))
    assert table.shape == (2, 4)
    with pytest.raises(OutOfRangeError, match=r"frame 7 at stamp 60.5 s is outside the IMU span"):
        frames_orientation_table(track, np.array([0, 7]), np.array([1.0, 60.5]))


def _burst(t: np.ndarray) -> np.ndarray:
    """A 0.6 s push: smooth pulse of world linear acceleration, peak (3, 1, 2.5) m/s^2."""
    x = np.clip((np.asarray(t) - 20.0) / 0.6, 0.0, 1.0)
    return np.sin(np.pi * x)[:, None] ** 2 * np.array([3.0, 1.0, 2.5])


def test_accelerometer_gate_resists_a_burst_of_linear_acceleration() -> None:
    t = np.arange(0.0, 30.0, 0.005)
    torso = standing_sway(30.0, 0.3, seed=2)
    samples, truth = simulate_imu_with_truth(torso, t, ImuSpec(), np.random.default_rng(5), _burst)
    rows = np.arange(len(samples))
    window = t >= 19.0
    gated = estimate_orientation(samples)
    plain = estimate_orientation(
        samples, config=EkfConfig(accel_inflation_scale=math.inf, accel_reject_threshold=math.inf)
    )
    gated_error = np.max(np.abs(_errors_deg(gated, truth, rows)[window]))
    plain_error = np.max(np.abs(_errors_deg(plain, truth, rows)[window]))
    assert gated_error < 0.3, gated_error
    assert plain_error > 2.0, plain_error
    assert gated.n_accel_rejected > 0 and plain.n_accel_rejected == 0


def test_predict_integrates_the_gyro_in_the_body_frame_and_yaw_is_free() -> None:
    start = Rotation.from_euler("ZYX", [0.3, 0.1, -0.2])
    rate = np.array([0.2, -0.1, 0.5])
    bias = np.array([0.01, 0.02, -0.03])
    ekf = OrientationEKF(sample_rate=200.0, quaternion=start.as_quat(), gyro_bias=bias)
    for _ in range(400):
        ekf.predict(rate + bias, 0.005)
    expected = start * Rotation.from_rotvec(rate * 2.0)
    assert (Rotation.from_quat(ekf.quaternion).inv() * expected).magnitude() < 1e-12


def test_predict_covariance_matches_the_closed_form() -> None:
    """At identity attitude and zero rate the tilt error is the integral of noise and bias."""
    config = EkfConfig(
        gyro_noise_density=1e-3,
        gyro_bias_random_walk=1e-3,
        initial_tilt_std=0.01,
        initial_gyro_bias_std=0.02,
    )
    ekf = OrientationEKF(config, sample_rate=100.0)
    dt, n = 0.01, 300
    for _ in range(n):
        ekf.predict(np.zeros(3), dt)
    m = np.arange(1, n)
    expected = 0.01**2 + n * 1e-3**2 * dt + dt**2 * (n**2 * 0.02**2 + 1e-3**2 * dt * np.sum(m**2))
    P = ekf.covariance
    assert P[0, 0] == pytest.approx(expected, rel=1e-12)
    assert P[1, 1] == pytest.approx(expected, rel=1e-12)
    assert P[2, 2] == pytest.approx(0.02**2 + n * 1e-3**2 * dt, rel=1e-12)
    assert P[0, 2] == pytest.approx(-dt * (n * 0.02**2 + 1e-3**2 * dt * np.sum(m)), rel=1e-12)


def test_one_precise_accel_update_removes_a_small_tilt_error() -> None:
    estimate = Rotation.from_euler("ZYX", [1.0, 0.2, -0.3])
    truth = Rotation.from_rotvec([1e-3, -2e-3, 5e-3]) * estimate  # world-frame error, with yaw
    accel = truth.inv().apply([0.0, 0.0, STANDARD_GRAVITY])
    config = EkfConfig(
        accel_noise_density=1e-7, accel_extra_noise_density=0.0, initial_tilt_std=math.radians(10)
    )
    ekf = OrientationEKF(config, sample_rate=200.0, quaternion=estimate.as_quat())
    before = np.abs(roll_pitch(estimate.as_quat()) - roll_pitch(truth.as_quat()))
    assert ekf.update_accel(accel)
    after = np.abs(ekf.roll_pitch() - roll_pitch(truth.as_quat()))
    assert np.all(before > 5e-4) and np.all(after < 1e-5)
    assert np.all(np.sqrt(np.diag(ekf.roll_pitch_covariance())) < 1e-4)
    # a sample far from 1 g is rejected and counted
    assert not ekf.update_accel(accel * 1.5)
    assert ekf.n_accel_rejected == 1


def test_quaternion_from_accel_recovers_roll_and_pitch() -> None:
    rng = np.random.default_rng(0)
    rotations = Rotation.from_euler(
        "ZYX",
        np.column_stack(
            [rng.uniform(-3, 3, 20), rng.uniform(-1.3, 1.3, 20), rng.uniform(-3, 3, 20)]
        ),
    )
    for rotation in rotations:
        accel = rotation.inv().apply([0.0, 0.0, STANDARD_GRAVITY])
        got = roll_pitch(quaternion_from_accel(accel))
        assert np.allclose(got, roll_pitch(rotation.as_quat()), atol=1e-12)


def test_bad_configuration_and_inputs_raise_named_errors() -> None:
    with pytest.raises(EstimationConfigError, match="gyro_noise_density must be > 0"):
        EkfConfig(gyro_noise_density=-1.0)
    with pytest.raises(EstimationConfigError, match="init_window must be >= 0"):
        EkfConfig(init_window=math.nan)
    with pytest.raises(EstimationConfigError, match="initial_tilt_std must be > 0, finite"):
        EkfConfig(initial_tilt_std=math.inf)
    with pytest.raises(EstimationConfigError, match="unknown setting in .*valid: gyro_noise"):
        EkfConfig.from_imu_spec(ImuSpec(), gyro_noise=1.0)
    with pytest.raises(EstimationConfigError, match="sample_rate must be a finite number > 0"):
        OrientationEKF(sample_rate=0.0)
    ekf = OrientationEKF(sample_rate=100.0)
    with pytest.raises(ImuDataError, match="dt must be > 0"):
        ekf.predict([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(ImuDataError, match=r"accel must be finite \(3,\)"):
        ekf.update_accel([0.0, np.nan, 9.8])
    with pytest.raises(EstimationConfigError, match="max_gap must be > 0"):
        estimate_orientation(ImuSamples([0.0], np.zeros((1, 3)), [[0, 0, 9.8]]), max_gap=0.0)
