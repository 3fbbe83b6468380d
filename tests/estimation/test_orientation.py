"""Orientation tracks: roll / pitch, their Jacobian, SLERP and range checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation import (
    OrientationTrack,
    OrientationTrackError,
    OutOfRangeError,
    frames_orientation_table,
    roll_pitch,
    roll_pitch_jacobian,
)


def _random_rotations(n: int, seed: int) -> Rotation:
    rng = np.random.default_rng(seed)
    ypr = np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)]
    )
    return Rotation.from_euler("ZYX", ypr)


def test_roll_pitch_matches_scipy_zyx_euler() -> None:
    rotations = _random_rotations(500, seed=0)
    yaw_pitch_roll = rotations.as_euler("ZYX")
    got = roll_pitch(rotations.as_quat())
    assert np.allclose(got[:, 0], yaw_pitch_roll[:, 2], atol=1e-12)
    assert np.allclose(got[:, 1], yaw_pitch_roll[:, 1], atol=1e-12)
    # scale and sign of the quaternion do not matter; a single one gives (2,)
    assert np.allclose(roll_pitch(-3.0 * rotations.as_quat()[0]), got[0], atol=1e-12)


def test_roll_pitch_rejects_bad_quaternions() -> None:
    with pytest.raises(OrientationTrackError, match=r"expected shape \(N, 4\)"):
        roll_pitch(np.zeros((3, 3)))
    with pytest.raises(OrientationTrackError, match="quaternion 1 is zero or not finite"):
        roll_pitch([[0, 0, 0, 1], [0, 0, 0, 0]])


def test_roll_pitch_jacobian_matches_finite_differences() -> None:
    rotations = _random_rotations(50, seed=1)
    jac = roll_pitch_jacobian(rotations.as_quat())
    h = 1e-6
    for col in range(2):
        dtheta = np.zeros(3)
        dtheta[col] = h
        plus = roll_pitch((Rotation.from_rotvec(dtheta) * rotations).as_quat())
        minus = roll_pitch((Rotation.from_rotvec(-dtheta) * rotations).as_quat())
        diff = plus - minus
        diff[:, 0] = (diff[:, 0] + np.pi) % (2 * np.pi) - np.pi
        assert np.allclose(jac[:, :, col], diff / (2 * h), atol=1e-6)
    # a world-z (yaw) error does not change roll or pitch
    yawed = Rotation.from_rotvec([0, 0, 1e-3]) * rotations
    assert np.allclose(roll_pitch(yawed.as_quat()), roll_pitch(rotations.as_quat()), atol=1e-12)


def _constant_rate_track(n: int = 21) -> tuple[OrientationTrack, Rotation, np.ndarray]:
    start = Rotation.from_euler("xyz", [10, -20, 30], degrees=True)
    rate = np.array([0.3, -0.2, 0.5])  # body frame [rad/s]
    stamps = np.linspace(2.0, 4.0, n)
    rotations = start * Rotation.from_rotvec(np.outer(stamps - 2.0, rate))
    quats = rotations.as_quat()
    quats[::3] *= -1.0  # hemisphere flips must not matter
    return OrientationTrack(stamps=stamps, quaternions=quats), start, rate


def test_at_interpolates_a_constant_rate_rotation_exactly() -> None:
    track, start, rate = _constant_rate_track()
    query = np.random.default_rng(2).uniform(2.0, 4.0, 200)
    got = Rotation.from_quat(track.at(query))
    expected = start * Rotation.from_rotvec(np.outer(query - 2.0, rate))
    assert np.all((got.inv() * expected).magnitude() < 1e-12)
    # at the samples themselves (and a scalar query)
    at_samples = Rotation.from_quat(track.at(track.stamps))
    assert np.all((at_samples.inv() * Rotation.from_quat(track.quaternions)).magnitude() < 1e-12)
    assert track.at(3.0).shape == (4,)


def test_at_outside_the_span_names_the_first_stamp_and_the_span() -> None:
    track, _, _ = _constant_rate_track()
    with pytest.raises(OutOfRangeError) as info:
        track.at([2.5, 4.25, 1.0])
    message = str(info.value)
    assert "stamp 4.25 (index 1)" in message and "[2.0, 4.0] s" in message
    assert "2 of 3 stamps outside" in message
    with pytest.raises(OutOfRangeError, match="stamp nan"):
        track.at([np.nan])


def test_single_sample_track() -> None:
    q = Rotation.from_euler("x", 5, degrees=True).as_quat()
    track = OrientationTrack(stamps=[1.0], quaternions=[q])
    assert np.allclose(track.at([1.0, 1.0]), [q, q])
    with pytest.raises(OutOfRangeError):
        track.at([1.001])


def test_frames_orientation_table_names_the_frame() -> None:
    track, start, rate = _constant_rate_track()
    table = frames_orientation_table(track, np.array([10, 11]), np.array([2.0, 3.5]))
    expected = start * Rotation.from_rotvec(np.outer([0.0, 1.5], rate))
    assert np.all((Rotation.from_quat(table).inv() * expected).magnitude() < 1e-12)
    with pytest.raises(OutOfRangeError) as info:
        frames_orientation_table(track, np.array([10, 11, 12]), np.array([2.0, 3.5, 4.5]))
    assert "frame 12 at stamp 4.5 s" in str(info.value)
    assert "[2.0, 4.0] s" in str(info.value)
    with pytest.raises(OrientationTrackError, match="must both be"):
        frames_orientation_table(track, np.array([1, 2]), np.array([2.0]))


def test_track_validation_and_read_only_copies() -> None:
    q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    with pytest.raises(OrientationTrackError, match=r"stamp 1 \(1.0\) is not after stamp 0"):
        OrientationTrack(stamps=[1.0, 1.0], quaternions=q)
    with pytest.raises(OrientationTrackError, match="quaternion 1 has norm 2.0"):
        OrientationTrack(stamps=[0.0, 1.0], quaternions=q * [[1], [2]])
    with pytest.raises(OrientationTrackError, match=r"quaternions must have shape \(3, 4\)"):
        OrientationTrack(stamps=[0.0, 1.0, 2.0], quaternions=q)
    with pytest.raises(OrientationTrackError, match=r"roll_pitch_covariance must have shape"):
        OrientationTrack(stamps=[0.0, 1.0], quaternions=q, roll_pitch_covariance=np.zeros((2, 2)))
    track = OrientationTrack(stamps=np.array([0.0, 1.0]), quaternions=q)
    q[0, 3] = 5.0
    assert track.quaternions[0, 3] == 1.0
    with pytest.raises(ValueError):
        track.stamps[0] = 3.0
