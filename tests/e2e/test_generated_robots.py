"""The robot zoo: simulate -> calibrate and export on 24 generated humanoids.

Each robot of :mod:`tests.zoo` is simulated with a random truth within +-3 deg
on its default offset set (the paper's five with a named neck yaw and pitch,
else the candidates the data can tell apart), calibrated from its own URDF and
config, and its calibrated URDF checked against the augmented model.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.simulation.joints import sweep_joints
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import random_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.config import load_config
from robot_description.export import calibrated_urdf_text
from robot_description.model import RobotModel
from tests.zoo import generate_robot, write_robot

SEEDS = tuple(range(24))
N_FRAMES = 800
#: Max |found - true| per offset [deg]. Measured over the zoo with 4 sessions per
#: robot (96 in all): worst 0.034 deg, 95 % below 0.021, median 0.010 at 800
#: frames (at 300 frames the worst of 144 was 0.061 deg: too close).
TOLERANCE_DEG = 0.05
#: Noise-free sessions: the simulator's camera poses are Pinocchio FK at the truth,
#: the calibration's the product-of-exponentials pose function; this bounds their
#: disagreement and the solver's (measured worst 5e-9 deg over the zoo).
NOISE_FREE_TOLERANCE_DEG = 1e-6
PLACEMENT = (0.4, -0.1, 0.3)


def _load(seed: int, directory: Path) -> tuple[Path, Path, RobotModel, dict]:
    urdf, config, description = write_robot(seed, directory)
    return urdf, config, RobotModel(load_config(config)), description


def _random_joints(model: RobotModel, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Joint values far from zero: +-1.2 rad, continuous joints all the way round."""
    return {
        name: rng.uniform(-math.pi, math.pi, n)
        if model.tree.joints[name].type == "continuous"
        else rng.uniform(-1.2, 1.2, n)
        for name in model.joint_names
    }


def _assert_export_reproduces(
    model: RobotModel, offsets_rad: dict[str, float], directory: Path, rng: np.random.Generator
) -> None:
    """The calibrated URDF at zero offsets = the augmented model at ``offsets_rad``, to 1e-9."""
    path = directory / "calibrated.urdf"
    path.write_text(calibrated_urdf_text(model, offsets_rad))
    exported = RobotModel(dataclasses.replace(model.config, urdf=path), offsets=())
    x = np.array([offsets_rad.get(name, 0.0) for name in model.offsets])
    n = 16
    joints = _random_joints(model, n, rng)
    quaternions = Rotation.random(n, random_state=rng).as_quat()

    augmented = model.camera_poses(joints, quaternions, PLACEMENT, offsets=x)
    calibrated = exported.camera_poses(joints, quaternions, PLACEMENT)
    np.testing.assert_allclose(
        calibrated.R_world_camera, augmented.R_world_camera, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        calibrated.t_world_camera, augmented.t_world_camera, rtol=0, atol=1e-9
    )
    # the offsets do move the camera: the comparison is not between two unchanged models
    plain = model.camera_poses(joints, quaternions, PLACEMENT)
    assert np.abs(plain.t_world_camera - augmented.t_world_camera).max() > 1e-4

    a = model.torso_kinematics(model.configuration(joints, x))
    b = exported.torso_kinematics(exported.configuration(joints))
    for field in dataclasses.fields(a):
        np.testing.assert_allclose(
            getattr(b, field.name), getattr(a, field.name), rtol=0, atol=1e-9, err_msg=field.name
        )


def _simulate_and_calibrate(
    seed: int, directory: Path, rng: np.random.Generator, settings: SimulationSettings
) -> tuple:
    """(robot model, description, simulation, calibration run) of robot ``seed``
    with a random truth within +-3 deg on its default offsets."""
    urdf, config, model, description = _load(seed, directory)
    truth = random_truth(model.offsets, 3.0, rng)
    sim = simulate(
        model,
        truth,
        settings,
        robot_reference=str(urdf),
        robot_config_reference=str(config),
    )
    assert len(sim.dataset.detections) > 10 * settings.n_frames, description
    run = calibrate_dataset(sim.dataset, CalibrationSettings(robot=str(urdf), config=str(config)))
    return model, description, sim, run


@pytest.mark.parametrize("seed", SEEDS)
def test_simulate_calibrate_recovers_default_offsets(seed: int, tmp_path: Path) -> None:
    rng = np.random.default_rng(1000 + seed)
    settings = SimulationSettings(n_frames=N_FRAMES, seed=seed)
    model, description, sim, run = _simulate_and_calibrate(seed, tmp_path, rng, settings)
    found = run.result.offsets
    # calibration chooses the offset set on the data as the simulator did
    assert set(found) == set(sim.truth), (description, sorted(found), sorted(sim.truth))
    assert set(found) == set(run.bound.robot.offsets)
    if not model.config.offsets_auto:
        assert tuple(found) == model.offsets
    errors = {name: math.degrees(value - sim.truth[name]) for name, value in found.items()}
    assert max(abs(e) for e in errors.values()) < TOLERANCE_DEG, (description, errors)

    _assert_export_reproduces(run.bound.robot, found, tmp_path, rng)


@pytest.mark.parametrize("seed", SEEDS)
def test_noise_free_session_recovers_offsets_exactly(seed: int, tmp_path: Path) -> None:
    rng = np.random.default_rng(3000 + seed)
    settings = SimulationSettings(
        n_frames=200, seed=seed, noise_px=0.0, encoder_noise=0.0, orientation_noise_deg=0.0
    )
    _, description, sim, run = _simulate_and_calibrate(seed, tmp_path, rng, settings)
    assert set(run.result.offsets) == set(sim.truth), description
    errors = {k: math.degrees(v - sim.truth[k]) for k, v in run.result.offsets.items()}
    assert max(abs(e) for e in errors.values()) < NOISE_FREE_TOLERANCE_DEG, (description, errors)


def _export_offsets(model: RobotModel, description: dict) -> list[str]:
    """Every offset the robot can take at once: torso, camera mount, each waist/head
    joint (the named neck joints by their names), and a knee."""
    config = model.config
    named = {config.neck_yaw_joint: "neck_yaw", config.neck_pitch_joint: "neck_pitch"}
    offsets = ["torso_roll", "torso_pitch", "camera_roll", "camera_pitch", "camera_yaw"]
    for entry in description["chain"]:
        joint = entry.split()[0]
        offsets.append(named.get(joint, f"joint:{joint}"))
    return [*offsets, "joint:l_knee"]


@pytest.mark.parametrize("seed", SEEDS)
def test_export_reproduces_augmented_model(seed: int, tmp_path: Path) -> None:
    """All offsets at once (joint:<name> of waist, head and continuous joints included)."""
    _, config, robot, description = _load(seed, tmp_path)
    model = RobotModel(robot.config, offsets=_export_offsets(robot, description))
    rng = np.random.default_rng(2000 + seed)
    offsets = {name: math.radians(rng.uniform(-3.0, 3.0)) for name in model.offsets}
    _assert_export_reproduces(model, offsets, tmp_path, rng)


def test_zoo_covers_every_feature(tmp_path: Path) -> None:
    robots = [_load(seed, tmp_path / str(seed)) for seed in SEEDS]
    descriptions = [d for *_, d in robots]
    wanted = {
        "root": {"pelvis", "torso"},
        "n_waist": {0, 1, 2, 3},
        "n_head": {0, 1, 2, 3, 4},
        "camera_convention": {"optical", "body"},
        "optical_mount": {"child", "direct"},
        "imu": {True, False},
        "imu_rotated": {True, False},
        "decoy_imu": {True, False},
        "soles": {"sole links", "ankle links + sole_offset"},
        "neck": {"both", "yaw", "pitch", "none"},
        "arms": {True, False},
    }
    for key, values in wanted.items():
        seen = {d[key] for d in descriptions}
        assert values <= seen, f"{key}: {sorted(values - seen, key=str)} never generated"
    # continuous joints: on the sweep (yaw and pitch), named as the neck, and elsewhere
    continuous = {"yaw": 0, "pitch": 0, "neck": 0, "other": 0}
    for _, _, model, description in robots:
        yaw, pitch, others = sweep_joints(model)
        neck = {model.config.neck_yaw_joint, model.config.neck_pitch_joint}
        for name in description["continuous"]:
            continuous["yaw" if name == yaw else "pitch" if name == pitch else "other"] += 1
            continuous["neck"] += name in neck
    assert all(continuous.values()), continuous
    # five default offsets: the paper's (a named neck yaw and pitch) or the candidates
    assert {len(m.offsets) for *_, m, _ in robots} == {5}
    assert {m.config.offsets_auto for *_, m, _ in robots} == {True, False}


@pytest.mark.parametrize("seed", SEEDS)
def test_zoo_robot_stands_and_looks_at_the_carpet(seed: int, tmp_path: Path) -> None:
    """At zero angles: feet flat under an upright torso, the camera 0.5-1.3 m up, looking
    forward 0-40 deg down; the generator is deterministic."""
    assert generate_robot(seed) == generate_robot(seed)
    _, _, model, description = _load(seed, tmp_path)
    zero = {name: np.zeros(1) for name in model.joint_names}
    kinematics = model.torso_kinematics(model.configuration(zero))
    flat = np.broadcast_to(np.eye(3), (2, 3, 3))
    np.testing.assert_allclose(kinematics.sole_rotations[:, 0], flat, rtol=0, atol=1e-12)
    height = kinematics.t_torso_camera[0, 2] - kinematics.sole_points[0, 0, 2]
    assert 0.5 < height < 1.3, description
    assert height == pytest.approx(description["camera_height"], abs=1e-9)
    np.testing.assert_allclose(
        kinematics.sole_points[0, 0, 2], kinematics.sole_points[1, 0, 2], atol=1e-12
    )
    forward = kinematics.R_torso_camera[0] @ np.array([0.0, 0.0, 1.0])  # optical z
    depression = math.degrees(-math.asin(forward[2]))
    assert 0.0 <= depression < 40.0, description
    assert depression == pytest.approx(description["camera_depression_deg"], abs=1e-6)
