"""ipmcal from-bag end to end: a rendered simulated session is recorded into a bag as a
robot would (images, CameraInfo, JointState at 100 Hz between the images, Imu at
200 Hz), imported, detected and calibrated; the offsets must match the direct
simulator path, in both storage formats (sqlite3 and MCAP)."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from scipy.interpolate import CubicSpline

from calibrate.cli.program import main
from calibrate.pipeline import calibrate_dataset
from calibrate.session.reader import load_dataset
from calibrate.session.rosbag.importer import BagImportSettings, import_bag
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.detect import detect_dataset
from calibrate.targets.carpet.layout import default_carpet
from calibrate.targets.carpet.simulator import simulate
from estimation.ekf import estimate_orientation
from robot_description.offsets import read_offsets
from tests.calibrate.session.rosbag.bags import (
    EPOCH_NS,
    NS,
    Recording,
    compressed_msg,
    kidsize,
    write_bag,
)

MATCH_DEG = 0.05

CARPET = default_carpet()


@cache
def session():
    """A rendered session with raw IMU, and the direct path's offsets [rad]."""
    robot = kidsize()
    settings = SimulationSettings(n_frames=90, render=True, orientation="imu", seed=3)
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    direct = calibrate_dataset(sim.dataset).result.offsets
    return sim, direct


def session_recording(compressed: bool, field_orientation: bool) -> Recording:
    """The simulated session as published: joints at 100 Hz, 3 ms off the image stamps."""
    sim, _ = session()
    frames, imu = sim.dataset.frames, sim.dataset.imu
    names = list(frames.joints)
    joint_times = np.arange(frames.stamps[0] - 0.5, frames.stamps[-1] + 0.5, 0.01) + 0.003
    # a smooth motion through the recorded values (a real neck does not turn in a kink)
    values = CubicSpline(frames.stamps, np.column_stack([frames.joints[n] for n in names]))(
        joint_times
    )
    imu_times, quaternions = imu.stamps, None
    if field_orientation:
        # the robot's own filter: our EKF's track, published at the IMU rate
        track = estimate_orientation(imu)
        imu_times, quaternions = track.stamps, track.quaternions
    return Recording(
        camera=sim.dataset.camera,
        image_stamps=EPOCH_NS + np.round(frames.stamps * NS).astype(np.int64),
        images=sim.images,
        joint_names=names,
        joint_stamps=EPOCH_NS + np.round(joint_times * NS).astype(np.int64),
        joint_values=values,
        imu_stamps=EPOCH_NS + np.round(imu_times * NS).astype(np.int64),
        imu_gyro=imu.gyro,
        imu_accel=imu.accel,
        imu_quaternions=quaternions,
        compressed=compressed,
    )


def assert_offsets_match(found: dict[str, float], direct: dict[str, float]) -> None:
    assert set(found) == set(direct)
    error = {k: math.degrees(found[k] - direct[k]) for k in direct}
    assert all(abs(e) < MATCH_DEG for e in error.values()), error


def test_sqlite3_raw_images_ekf_matches_direct_path(tmp_path) -> None:
    sim, direct = session()
    bag = write_bag(tmp_path / "bag", session_recording(compressed=False, field_orientation=False))
    result = import_bag(bag, tmp_path / "ds", CARPET, BagImportSettings(robot="kidsize"))
    assert result.orientation == "ekf"  # orientation_covariance[0] = -1 in every message
    assert (result.images, result.frames) == (90, 90)
    # joints 100 Hz, 3 ms after the 10 Hz images: the nearest joint state is 3 ms away
    np.testing.assert_allclose(result.pairing.joint_gap, 0.003, atol=1e-6)
    np.testing.assert_allclose(result.pairing.imu_gap, 0.0, atol=1e-6)
    detect_dataset(tmp_path / "ds")
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.orientation == "imu" and dataset.imu is not None
    np.testing.assert_allclose(dataset.frames.stamps, sim.dataset.frames.stamps, atol=1e-9)
    for name, column in sim.dataset.frames.joints.items():
        np.testing.assert_allclose(dataset.frames.joints[name], column, atol=1e-3)
    # lossless images: the detector finds exactly what the simulator's detector found
    assert len(dataset.detections) == len(sim.dataset.detections)
    np.testing.assert_allclose(dataset.detections.pixels, sim.dataset.detections.pixels, atol=1e-9)
    found = calibrate_dataset(dataset).result.offsets
    assert_offsets_match(found, direct)


def test_mcap_compressed_field_orientation_through_cli(tmp_path, capsys) -> None:
    _, direct = session()
    rec = session_recording(compressed=True, field_orientation=True)
    bag = write_bag(tmp_path / "bag", rec, storage="mcap")
    assert main(["from-bag", str(bag), "--out", str(tmp_path / "ds"), "--robot", "kidsize"]) == 0
    out = capsys.readouterr().out
    assert "90 frames from 90 images" in out and "orientation field" in out
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.orientation == "frames" and dataset.imu is None
    assert dataset.images[0] == "images/frame_0000.png"  # the PNG bytes as recorded
    assert (tmp_path / "ds" / dataset.images[0]).read_bytes() == rec_png(rec, 0)
    assert main(["calibrate", str(tmp_path / "ds"), "--out", str(tmp_path / "cal")]) == 0
    assert_offsets_match(read_offsets(tmp_path / "cal" / "calibration.yaml"), direct)


def rec_png(rec: Recording, index: int) -> bytes:
    return compressed_msg(rec.images[index], 0).data.tobytes()
