"""The simulator's contract (reproducible, truth kept out of the dataset) and the runtime mapper."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from calibrate.session.reader import load_dataset
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.truth import paper_truth
from calibrate.simulation.writer import write_simulation
from calibrate.targets.carpet.simulator import simulate
from ipm import GroundMapper, RayMissesGroundError
from robot_description.model import RobotModel
from robot_description.offsets import read_offsets, write_offsets


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load("kidsize")


@pytest.mark.parametrize("render", [False, True], ids=["projected", "rendered"])
def test_simulation_is_reproducible_for_a_seed(robot, render) -> None:
    settings = SimulationSettings(
        n_frames=12 if render else 60, seed=5, render=render, false_positive_rate=0.1
    )
    a = simulate(robot, paper_truth(robot.offsets), settings)
    b = simulate(robot, paper_truth(robot.offsets), settings)
    c = simulate(robot, paper_truth(robot.offsets), dataclasses.replace(settings, seed=6))
    assert len(a.dataset.detections) > 0
    np.testing.assert_array_equal(a.dataset.detections.pixels, b.dataset.detections.pixels)
    np.testing.assert_array_equal(
        a.dataset.frames.imu_quaternions, b.dataset.frames.imu_quaternions
    )
    for name, column in a.dataset.frames.joints.items():
        np.testing.assert_array_equal(column, b.dataset.frames.joints[name])
    assert not np.array_equal(a.dataset.frames.imu_quaternions, c.dataset.frames.imu_quaternions)


def test_truth_stays_out_of_the_dataset(robot, tmp_path) -> None:
    truth = paper_truth(robot.offsets)
    sim = simulate(robot, truth, SimulationSettings(n_frames=30, orientation="imu"))
    out = write_simulation(sim, tmp_path / "data")
    assert read_offsets(out / "truth.yaml") == pytest.approx(truth, abs=1e-12)
    for path in out.iterdir():
        if path.name != "truth.yaml" and path.is_file():
            text = path.read_text()
            assert "truth" not in text and "torso_roll" not in text, path.name
    loaded = load_dataset(out)
    assert loaded.orientation == "imu" and loaded.imu is not None
    assert len(loaded.detections) == len(sim.dataset.detections)


def test_recorded_neck_encoders_miss_the_truth_by_the_offsets(robot) -> None:
    """The robot records true angle - offset (plus encoder noise)."""
    truth = {name: 0.0 for name in robot.offsets} | {"neck_yaw": math.radians(3.0)}
    settings = SimulationSettings(n_frames=400, seed=2, encoder_noise=0.0, joint_noise=0.0)
    with_offset = simulate(robot, truth, settings)
    without = simulate(robot, {name: 0.0 for name in robot.offsets}, settings)
    difference = (
        without.dataset.frames.joints["neck_yaw"] - with_offset.dataset.frames.joints["neck_yaw"]
    )
    np.testing.assert_allclose(difference, math.radians(3.0), atol=1e-12)
    # and the true camera poses are the same: the same neck sweep is really executed
    np.testing.assert_allclose(
        with_offset.true_poses.t_world_camera, without.true_poses.t_world_camera, atol=1e-12
    )


def test_ground_mapper_single_batch_and_ball(robot, tmp_path) -> None:
    camera = default_camera()
    offsets_file = tmp_path / "offsets.yaml"
    write_offsets(offsets_file, {"torso_roll": 0.05, "neck_yaw": -0.01})
    mapper = GroundMapper("kidsize", camera, offsets=offsets_file)
    joints = {name: 0.0 for name in robot.joint_names} | {"neck_pitch": 0.7}
    level = (0.0, 0.0, 0.0, 1.0)
    pixels = np.array([[320.0, 400.0], [100.0, 300.0], [320.0, 5.0]])
    points, valid = mapper.ground_points(pixels, joints, level)
    single = mapper.ground_point(pixels[0], joints, level)
    np.testing.assert_allclose(points[0], single, atol=1e-12)
    assert abs(single[2]) < 1e-12
    ball = mapper.ball(pixels[0], joints, level, radius=0.075)
    assert ball[2] == pytest.approx(0.075)
    # a higher plane meets the same ray nearer to the camera
    R, t = mapper.camera_pose(joints, level)
    assert np.linalg.norm(ball - t) < np.linalg.norm(single - t)
    # the batch and the single call agree on misses
    for pixel, ok in zip(pixels, valid, strict=True):
        if ok:
            continue
        with pytest.raises(RayMissesGroundError):
            mapper.ground_point(pixel, joints, level)
    # offsets matter: without them the same pixel lands elsewhere
    plain = GroundMapper("kidsize", camera)
    assert np.linalg.norm(plain.ground_point(pixels[0], joints, level) - single) > 1e-3


def test_ground_mapper_horizon_raises(robot) -> None:
    mapper = GroundMapper("kidsize", default_camera())
    joints = {name: 0.0 for name in robot.joint_names} | {"neck_pitch": -0.5}  # looking up
    with pytest.raises(RayMissesGroundError):
        mapper.ground_point((320.0, 240.0), joints, (0.0, 0.0, 0.0, 1.0))
    points, valid = mapper.ground_points(np.array([[320.0, 240.0]]), joints, (0.0, 0.0, 0.0, 1.0))
    assert not valid[0] and np.all(np.isnan(points[0]))
