"""A point target other than the carpet, simulated from the room's shared pieces alone:
a dot grid (ids at known ground points, no ArUco, no outline), written by the shared
writer as a toy target's dataset and read back."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from calibrate import registry
from calibrate.exceptions import CalibrationError
from calibrate.session.dataset import DETECTIONS_FILE
from calibrate.session.reader import load_dataset
from calibrate.session.target import DatasetTarget
from calibrate.session.writer import write_detections
from calibrate.simulation.assembly import simulated_dataset
from calibrate.simulation.false_detections import add_false_detections
from calibrate.simulation.projection import (
    KnownPoints,
    project_known_points,
    sightings_of,
    with_pixel_noise,
)
from calibrate.simulation.recording import record_session
from calibrate.simulation.session import Simulation
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.sightings import TRUE_KIND, detections_of, merge_sightings
from calibrate.simulation.truth import paper_truth
from calibrate.simulation.writer import write_simulated_dataset, write_simulation
from ipm.ground import pixels_to_ground
from robot_description.model import RobotModel
from robot_description.offsets import read_offsets
from robot_description.plumbing.safe_yaml import read_yaml
from tests.conftest import EXAMPLES

TWO_CAMERAS = (
    str(EXAMPLES / "kidsize_two_cameras.urdf"),
    str(EXAMPLES / "kidsize_two_cameras.yaml"),
)


def dot_grid() -> KnownPoints:
    """9 x 9 dots 0.2 m apart ahead of the robot, ids from 500."""
    x, y = np.meshgrid(np.arange(0.4, 2.01, 0.2), np.arange(-0.8, 0.81, 0.2))
    positions = np.column_stack([x.ravel(), y.ravel()])
    return KnownPoints(500 + np.arange(len(positions)), positions, area=(0.2, 2.2, -1.0, 1.0))


class DotTarget:
    """A toy target: the dot grid is its datasets' layout, detections.csv its one file."""

    name = "dots"

    def read_layout(self, root: Path, mapping: dict) -> DatasetTarget:
        return DatasetTarget(self.name, dot_grid(), "the dot grid", True)

    def layout_keys(self, dataset: object) -> dict:
        return {}

    def write_layout(self, dataset, folder: Path) -> None:  # noqa: ANN001
        write_detections(dataset.detections, folder / DETECTIONS_FILE)


@pytest.fixture
def dots_target():  # noqa: ANN201
    registry.register(DotTarget())
    yield
    registry.unregister(DotTarget.name)


def simulate_dots(
    robot: RobotModel, settings: SimulationSettings, cameras: dict | None = None
) -> Simulation:
    """A dot-grid session: the robot's recording, the dots projected with pixel noise,
    false detections, the dataset."""
    dots = dot_grid()
    rng = np.random.default_rng(settings.seed)
    truth = paper_truth(robot.offsets)
    recording = record_session(robot, truth, settings, rng, cameras=cameras)
    parts = []
    for camera, rows, poses in recording.camera_views():
        pixels, seen = project_known_points(dots, camera, poses)
        sightings = with_pixel_noise(sightings_of(dots.ids, pixels, seen), settings.noise_px, rng)
        sightings = add_false_detections(
            sightings, dots, camera, poses, rng, kind=settings.false_kind,
            rate=settings.false_positive_rate, noise_px=settings.noise_px,
        )  # fmt: skip
        parts.append(sightings.in_rows(rows))
    seen = merge_sightings(parts)
    dataset = simulated_dataset(
        recording,
        carpet=dots,
        placement=settings.placement,
        detections=detections_of(seen, recording.frame_ids),
        metadata={"target": "dots", "simulated": {"seed": settings.seed}},
        robot_reference="kidsize" if cameras is None else TWO_CAMERAS[0],
        robot_config_reference=None if cameras is None else TWO_CAMERAS[1],
    )
    kinds = seen.kinds
    return Simulation(
        dataset, recording.truth, recording.true_poses, None, seen.n_false,
        kinds != TRUE_KIND, kinds,
    )  # fmt: skip


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


def test_true_dots_map_back_to_their_ground_points() -> None:
    sim = simulate_dots(kidsize(), SimulationSettings(n_frames=40, seed=2, noise_px=0.0))
    detections, dots = sim.dataset.detections, dot_grid()
    assert len(detections) > 200 and detections.corners is None and sim.n_false == 0
    rows = sim.dataset.frames.row_of(detections.frame_ids)
    poses = sim.true_poses
    ground, valid = pixels_to_ground(
        sim.dataset.camera, poses.R_world_camera, poses.t_world_camera, detections.pixels, rows
    )
    assert valid.all()
    expected = dots.positions[dots.index_of(detections.marker_ids)]
    np.testing.assert_allclose(ground[:, :2], expected, atol=1e-6)
    # every dot of the grid is seen somewhere in the sweep
    assert set(detections.marker_ids.tolist()) == set(dots.ids.tolist())


def test_false_dots_fall_far_from_their_point_and_are_seeded() -> None:
    settings = SimulationSettings(n_frames=30, seed=4, false_positive_rate=0.2)
    a, b = (simulate_dots(kidsize(), settings) for _ in range(2))
    np.testing.assert_array_equal(a.dataset.detections.pixels, b.dataset.detections.pixels)
    assert a.n_false == pytest.approx(0.2 * len(a.dataset.detections), abs=1)
    false = a.dataset.detections
    rows = a.dataset.frames.row_of(false.frame_ids[a.false_mask])
    poses = a.true_poses
    ground, valid = pixels_to_ground(
        a.dataset.camera, poses.R_world_camera, poses.t_world_camera,
        false.pixels[a.false_mask], rows,
    )  # fmt: skip
    dots = dot_grid()
    claimed = dots.positions[dots.index_of(false.marker_ids[a.false_mask])]
    assert valid.all() and (np.linalg.norm(ground[:, :2] - claimed, axis=1) > 0.3).all()


@pytest.mark.parametrize("kind", ["duplicate", "mix"])
def test_every_kind_needs_no_outline(kind) -> None:
    settings = SimulationSettings(n_frames=20, seed=1, false_positive_rate=0.1, false_kind=kind)
    if kind == "mix":  # a wrong id needs the codes a detector decodes: dots have none
        with pytest.raises(CalibrationError, match="needs the target's codes"):
            simulate_dots(kidsize(), settings)
        return
    sim = simulate_dots(kidsize(), settings)
    assert sim.n_false > 0 and set(sim.detection_kinds[sim.false_mask]) == {kind}


def test_a_dot_session_is_written_and_read_back(tmp_path, dots_target) -> None:
    sim = simulate_dots(kidsize(), SimulationSettings(n_frames=20, seed=5, orientation="imu"))
    out = write_simulation(sim, tmp_path / "dots")
    assert {"dataset.yaml", "frames.csv", "detections.csv", "imu.csv", "truth.yaml"} == {
        p.name for p in out.iterdir()
    }
    assert read_offsets(out / "truth.yaml") == pytest.approx(sim.truth, abs=1e-12)
    loaded = load_dataset(out)
    assert loaded.target == "dots" and loaded.orientation == "imu"
    np.testing.assert_array_equal(loaded.detections.marker_ids, sim.dataset.detections.marker_ids)
    np.testing.assert_allclose(loaded.detections.pixels, sim.dataset.detections.pixels, atol=1e-6)


def test_a_dot_session_of_two_cameras_keeps_target_truths(tmp_path, dots_target) -> None:
    robot = RobotModel.load(*TWO_CAMERAS)
    cameras = {"top": default_camera(), "bottom": default_camera()}
    sim = simulate_dots(robot, SimulationSettings(n_frames=10, seed=3), cameras)
    assert len(sim.dataset.frames) == 20 and sim.dataset.camera_names == ("top", "bottom")
    out = tmp_path / "dots"
    out.mkdir()
    write_simulated_dataset(out, sim.dataset, None, sim.truth, grid={"spacing_m": 0.2})
    assert read_offsets(out / "truth.yaml") == pytest.approx(sim.truth, abs=1e-12)
    assert read_yaml(out / "truth.yaml", CalibrationError)["grid"] == {"spacing_m": 0.2}
    loaded = load_dataset(out)
    assert loaded.camera_names == ("top", "bottom") and len(loaded.frames) == 20
    # the robot's files are named relative to the dataset folder
    assert not Path(loaded.robot_urdf).is_absolute()
    assert (out / loaded.robot_urdf).resolve() == Path(TWO_CAMERAS[0]).resolve()
