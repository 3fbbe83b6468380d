"""Stamp pairing: gaps on both sides, linear interpolation, SLERP against scipy."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from calibrate.session.rosbag.pairing import interpolate, pair_stamps, slerp


def test_pairing_interpolation_and_gaps() -> None:
    samples = np.array([0.0, 0.01, 0.02, 0.2, 0.21])
    # a sample within the gap on one side only is not enough (0.03, 0.23)
    queries = np.array([0.005, 0.01, 0.1, 0.205, 0.3, -0.1, 0.03, 0.23])
    p = pair_stamps(samples, queries, max_gap=0.05)
    assert p.paired.tolist() == [True, True, False, True, False, False, False, False]
    np.testing.assert_allclose(p.nearest[:4], [0.005, 0.0, 0.08, 0.005])
    np.testing.assert_allclose(p.before[6:], [0.01, 0.02])
    assert math.isinf(p.after[4]) and math.isinf(p.before[5]) and math.isinf(p.after[7])
    values = np.column_stack([3.0 * samples + 1.0, -samples])
    ok = p.paired
    np.testing.assert_allclose(
        interpolate(p, values)[ok], np.column_stack([3 * queries + 1, -queries])[ok]
    )


def test_slerp_matches_scipy() -> None:
    rng = np.random.default_rng(4)
    stamps = np.sort(rng.uniform(0, 1, 20))
    stamps = np.unique(stamps)
    rotations = Rotation.random(len(stamps), random_state=5)
    quaternions = rotations.as_quat()
    quaternions[::3] *= -1  # either sign of a quaternion is the same orientation
    queries = rng.uniform(stamps[0], stamps[-1], 50)
    p = pair_stamps(stamps, queries, max_gap=1.0)
    ours = Rotation.from_quat(slerp(p, quaternions))
    reference = Slerp(stamps, rotations)(queries)
    assert (ours.inv() * reference).magnitude().max() < 1e-9
