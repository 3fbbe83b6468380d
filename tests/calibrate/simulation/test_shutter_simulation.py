"""A rolling-shutter camera in simulation: each detection seen from the pose at its own
row's time, the random numbers of the global-shutter session, the options' errors."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from calibrate.cli.program import main
from calibrate.exceptions import CalibrationError
from calibrate.simulation.rolling_shutter import EXACT_TOLERANCE_PX, ShutterPoses
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.rolling_shutter import row_delay
from calibrate.targets.carpet.simulator import simulate
from ipm.ground import ground_to_pixels
from robot_description.model import RobotModel
from robot_description.plumbing.safe_yaml import read_yaml

READOUT = 0.03
#: 300 frames at 30 Hz: six rows of 50 frames, the neck sweeping at about 90 deg/s
SETTINGS = SimulationSettings(
    n_frames=300, frame_interval=1 / 30, latency=0.02, noise_px=0.0, seed=4
)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load("kidsize")


@pytest.fixture(scope="module")
def sessions(robot):  # noqa: ANN001, ANN201
    """The same session with a global and with a rolling shutter (no pixel noise)."""
    truth = paper_truth(robot.offsets)
    rolling = dataclasses.replace(SETTINGS, rolling_shutter=READOUT)
    return simulate(robot, truth, SETTINGS), simulate(robot, truth, rolling)


def _seen_from(poses: ShutterPoses, frames: np.ndarray, times: np.ndarray, sim, camera):  # noqa: ANN001, ANN202
    """The detections' marker centres projected from the exact poses at ``times``."""
    at = poses.pose_at(frames, times)
    centres = sim.dataset.marker_positions()
    ground = np.column_stack([centres, np.zeros(len(centres))])
    pixels, valid = ground_to_pixels(
        camera, at.R_world_camera, at.t_world_camera, ground, np.arange(len(frames))
    )
    assert valid.all()
    return pixels


def test_each_detection_is_seen_from_the_pose_at_its_rows_time(sessions) -> None:
    """A detection's pixel is the projection of its marker from the exact pose when its
    own row is exposed (the frame's stamp plus the row's delay from the centre row)."""
    _, sim = sessions
    poses = sim.true_poses
    assert isinstance(poses, ShutterPoses) and poses.readout == READOUT
    detections, camera = sim.dataset.detections, sim.dataset.camera
    frames = sim.dataset.detection_frame_index()
    v = detections.pixels[:, 1]
    times = poses.times[frames] + row_delay(v, camera.height, READOUT)
    again = _seen_from(poses, frames, times, sim, camera)
    assert np.abs(again - detections.pixels).max() < 10 * EXACT_TOLERANCE_PX
    # seen from the centre row's pose instead, the rows far from the centre move by pixels
    centre = _seen_from(poses, frames, poses.times[frames], sim, camera)
    shift = np.abs(centre - detections.pixels).max(axis=1)
    assert shift.max() > 2.0
    far = np.abs(v - 0.5 * (camera.height - 1)) > 150
    assert np.median(shift[far]) > 2 * np.median(shift[~far])
    # the exposure stamps are the frames' (the image stamps late by the latency)
    np.testing.assert_allclose(poses.times + SETTINGS.latency, sim.dataset.frames.stamps)


def test_the_corners_are_seen_from_the_pose_at_their_rows_time(sessions) -> None:
    """The corners, to first order from their centre's pose, are where the exact pose at
    their own row's time sees them, but where the sweep (at 90 deg/s) reverses within the
    readout."""
    from calibrate.targets.carpet.layout import default_carpet
    from calibrate.targets.carpet.simulator import carpet_points

    _, sim = sessions
    poses, camera = sim.true_poses, sim.dataset.camera
    detections = sim.dataset.detections
    points = carpet_points(default_carpet())
    corners = points.corners[points.index_of(detections.marker_ids)]  # (N, 4, 2) [m]
    frames = np.repeat(sim.dataset.detection_frame_index(), 4)
    seen = detections.corners.reshape(-1, 2)
    times = poses.times[frames] + row_delay(seen[:, 1], camera.height, READOUT)
    at = poses.pose_at(frames, times)
    ground = np.column_stack([corners.reshape(-1, 2), np.zeros(len(frames))])
    exact, _ = ground_to_pixels(
        camera, at.R_world_camera, at.t_world_camera, ground, np.arange(len(frames))
    )
    error = np.linalg.norm(exact - seen, axis=1)
    # measured: median 1e-4 px, 99th percentile 0.25 px, largest 0.9 px (a reversal)
    assert np.median(error) < 1e-3 and np.percentile(error, 99) < 0.5
    assert error.max() < 2.0


def test_the_random_numbers_are_the_global_shutters(sessions) -> None:
    """The rolling shutter draws no random number: stamps, joint stream, IMU and true
    centre-row poses are the global-shutter session's, bit for bit."""
    still, moving = sessions
    for a, b in (
        (still.dataset.frames.stamps, moving.dataset.frames.stamps),
        (still.dataset.frames.imu_quaternions, moving.dataset.frames.imu_quaternions),
        (still.dataset.joint_stream.stamps, moving.dataset.joint_stream.stamps),
        (still.true_poses.R_world_camera, moving.true_poses.R_world_camera),
        (still.true_poses.t_world_camera, moving.true_poses.t_world_camera),
    ):
        assert np.array_equal(a, b)
    for name, values in still.dataset.joint_stream.joints.items():
        assert np.array_equal(values, moving.dataset.joint_stream.joints[name])
    assert not isinstance(still.true_poses, ShutterPoses)
    assert moving.dataset.metadata["simulated"]["rolling_shutter_s"] == READOUT
    assert "rolling_shutter_s" not in still.dataset.metadata["simulated"]


def test_a_tiny_readout_is_the_global_shutter(robot, sessions) -> None:
    still, _ = sessions
    tiny = simulate(
        robot, paper_truth(robot.offsets), dataclasses.replace(SETTINGS, rolling_shutter=1e-9)
    )
    a, b = still.dataset.detections, tiny.dataset.detections
    assert np.array_equal(a.frame_ids, b.frame_ids) and np.array_equal(a.marker_ids, b.marker_ids)
    assert np.abs(a.pixels - b.pixels).max() < 1e-5
    assert np.abs(a.corners - b.corners).max() < 1e-5


def test_two_cameras_each_with_its_rows() -> None:
    """A robot with two cameras: each camera's detections from its own poses at their rows."""
    from tests.calibrate.test_cameras import TRUTH_DEG, cameras, two_camera_model

    robot = two_camera_model()
    truth = {k: math.radians(v) for k, v in TRUTH_DEG.items()}
    settings = dataclasses.replace(SETTINGS, n_frames=40, rolling_shutter=READOUT)
    sim = simulate(robot, truth, settings, cameras=cameras())
    poses = sim.true_poses
    assert isinstance(poses, ShutterPoses)
    frames = sim.dataset.detection_frame_index()
    detections = sim.dataset.detections
    names = sim.dataset.frame_cameras()[frames]
    for name, camera in sim.dataset.camera_models.items():
        mine = names == name
        assert mine.sum() > 100, name
        v = detections.pixels[mine, 1]
        times = poses.times[frames[mine]] + row_delay(v, camera.height, READOUT)
        at = poses.pose_at(frames[mine], times)
        centres = sim.dataset.marker_positions()[mine]
        pixels, _ = ground_to_pixels(
            camera, at.R_world_camera, at.t_world_camera,
            np.column_stack([centres, np.zeros(len(centres))]), np.arange(int(mine.sum())),
        )  # fmt: skip
        assert np.abs(pixels - detections.pixels[mine]).max() < 10 * EXACT_TOLERANCE_PX, name


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"latency": None}, "needs a continuous sweep with a joint stream"),
        ({"rolling_shutter": -0.01}, "between 0 and the frame interval"),
        ({"rolling_shutter": 0.05}, "between 0 and the frame interval"),
        ({"rolling_shutter": math.nan}, "between 0 and the frame interval"),
        ({"render": True}, "--render renders every row at once"),
    ],
)
def test_settings_refuse_what_cannot_be_simulated(changes: dict, message: str) -> None:
    with pytest.raises(CalibrationError, match=message):
        SimulationSettings(
            **{**dataclasses.asdict(SETTINGS), "rolling_shutter": READOUT, **changes}
        )


def test_cli_simulate_rolling_shutter(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = str(tmp_path / "a")
    args = ["simulate", "--out", out, "--frames", "30", "--frame-rate", "30"]
    assert main([*args, "--rolling-shutter", "0.03"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "--rolling-shutter needs a continuous sweep" in error
    assert main([*args, "--latency", "0.02", "--rolling-shutter", "0.03"]) == 0
    capsys.readouterr()
    assert (
        read_yaml(Path(out) / "dataset.yaml", CalibrationError)["simulated"]["rolling_shutter_s"]
        == 0.03
    )
    field = ["simulate", "--out", str(tmp_path / "f"), "--target", "field", "--frames", "20"]
    assert main([*field, "--latency", "0", "--rolling-shutter", "0.03"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "simulated for point targets" in error
