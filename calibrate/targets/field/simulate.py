"""Simulated field sessions: the robot placed on the field, sweeping its neck.

The robot, its true offsets, the neck sweep, IMU and encoders are the simulation
room's (:func:`calibrate.simulation.recording.record_session`), run with the
robot's *true* placement: the nominal one (``placement``, e.g. the penalty
mark) plus a small error ``placement_error`` (dx, dy [m], dyaw [rad]) that the
dataset does not know. What the robot records of the field:

- ``render=False``: points sampled along the field lines (and the crossings and
  marks) projected through the exact camera model, with pixel noise;
- ``render=True``: images rendered by :mod:`calibrate.targets.field.render` (grass,
  lines, a ball, a robot, goal posts, exposure changes) and the line points
  found in them by :mod:`calibrate.targets.field.detect`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibrate.session.dataset import Dataset, Detections, Placement
from calibrate.simulation.assembly import lean_metadata, simulated_dataset
from calibrate.simulation.motion import JointTrajectory
from calibrate.simulation.recording import record_session, truth_of_selection
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import intrinsics_entry
from calibrate.simulation.writer import write_simulated_dataset
from calibrate.targets.field.defaults import FIELD_FRAMES, FIELD_LEAN_DEG
from calibrate.targets.field.detect import detect_line_points
from calibrate.targets.field.model import FieldModel, write_field
from calibrate.targets.field.placement import named_placement
from calibrate.targets.field.render import render_session
from calibrate.targets.field.session import (
    FIELD_FILE,
    LINE_POINTS_FILE,
    FieldSession,
    LinePoints,
    write_line_points,
)
from calibrate.targets.field.solve import choose_on_session
from ipm.camera import CameraModel
from ipm.ground import ground_to_pixels
from robot_description.model import CameraPoses, RobotModel
from robot_description.plumbing.files import output_folder

log = logging.getLogger(__name__)

#: The placement error a real robot makes, drawn per session: +-this in x, y [m] and yaw [deg].
PLACEMENT_ERROR = (0.04, 0.04, 3.0)
#: Line points farther than this from the camera (along the ground) are not seen [m].
MAX_RANGE_M = 5.0
#: Sample spacing along the lines for the projected (unrendered) points [m].
SPACING_M = 0.03
#: At most this many projected line points per frame (a detector's budget).
POINTS_PER_FRAME = 120


@dataclass(frozen=True)
class FieldSimulation:
    """A simulated field session: the dataset (``target: field``), its line points, the truth.

    ``truth`` [rad] the offsets; ``placement_truth`` the true placement (the dataset has
    the nominal one); ``placement_error`` (dx, dy, dyaw) [m, m, rad] = truth - nominal.
    """

    dataset: Dataset
    field: FieldModel
    points: LinePoints
    truth: dict[str, float]
    placement_truth: Placement
    placement_error: tuple[float, float, float]
    true_poses: CameraPoses
    images: list[np.ndarray] | None
    #: the cameras' true intrinsics by name with a camera error (None: the dataset's)
    true_cameras: dict[str, CameraModel] | None = None


def _line_samples(field: FieldModel, spacing: float) -> np.ndarray:
    """(M, 2) points along every line of the field, ``spacing`` apart [m]."""
    samples = []
    for a, b in field.segments:
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        samples.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    for cx, cy, r in field.circles:
        n = max(8, int(np.ceil(2 * math.pi * r / spacing)))
        angle = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        samples.append(np.column_stack([cx + r * np.cos(angle), cy + r * np.sin(angle)]))
    return np.concatenate(samples)


def project_field(
    field: FieldModel,
    camera: CameraModel,
    poses: CameraPoses,
    rng: np.random.Generator,
    noise_px: float = 0.5,
    per_frame: int = POINTS_PER_FRAME,
) -> LinePoints:
    """Line points and features seen by each frame, projected with ``noise_px`` pixel noise."""
    samples = _line_samples(field, SPACING_M)
    kinds_all = np.concatenate([np.full(len(samples), "line"), field.feature_kinds])
    world = np.concatenate([samples, field.features])
    world3 = np.column_stack([world, np.zeros(len(world))])
    frames, pixels, kinds = [], [], []
    margin = 2.0
    for f in range(len(poses.t_world_camera)):
        t = poses.t_world_camera[f]
        near = np.linalg.norm(world[:, :2] - t[:2], axis=1) <= MAX_RANGE_M
        px, valid = ground_to_pixels(
            camera,
            poses.R_world_camera[f : f + 1],
            t[None],
            world3[near],
            np.zeros(near.sum(), int),
        )
        inside = valid & (px[:, 0] >= margin) & (px[:, 0] <= camera.width - 1 - margin)
        inside &= (px[:, 1] >= margin) & (px[:, 1] <= camera.height - 1 - margin)
        rows = np.flatnonzero(inside)
        k = kinds_all[near][rows]
        lines = rows[k == "line"]
        if len(lines) > per_frame:
            lines = np.sort(rng.choice(lines, per_frame, replace=False))
        chosen = np.concatenate([lines, rows[k != "line"]])
        frames.append(np.full(len(chosen), f))
        pixels.append(px[chosen])
        kinds.append(kinds_all[near][chosen])
    pixels_all = np.concatenate(pixels) if pixels else np.zeros((0, 2))
    pixels_all = pixels_all + rng.normal(0.0, noise_px, pixels_all.shape)
    pixels_all[:, 0] = np.clip(pixels_all[:, 0], -0.5, camera.width - 0.5)
    pixels_all[:, 1] = np.clip(pixels_all[:, 1], -0.5, camera.height - 0.5)
    return LinePoints(
        np.concatenate(frames).astype(np.int64),
        pixels_all,
        np.concatenate(kinds).astype("<U4"),
    )


def _merged(parts: list[LinePoints]) -> LinePoints:
    """The cameras' line points in one table, ordered by frame id (stable within a frame)."""
    frame_ids = np.concatenate([p.frame_ids for p in parts])
    order = np.argsort(frame_ids, kind="stable")
    return LinePoints(
        frame_ids[order],
        np.concatenate([p.pixels for p in parts])[order],
        np.concatenate([p.kinds for p in parts])[order],
    )


@dataclass(frozen=True)
class FieldSimulationOptions:
    """How a field session is set up, beside its :class:`SimulationSettings`.

    Attributes:
        placement: a named placement (:mod:`calibrate.targets.field.placement`).
        placement_error: (dx, dy [m], dyaw [rad]) of the true placement from it; None:
            drawn within :data:`PLACEMENT_ERROR` from the settings' seed.
        field_reference: what dataset.yaml names as the field.
        camera: the intrinsics of a one-camera session (default: the simulator's).
        robot_reference, robot_config_reference: what dataset.yaml names as the robot
            (a bundled name or a URDF path) and its config.
        features: keep the crossings and marks of the projected (unrendered) points.
        trajectory: the neck's (``ipmcal plan``) instead of the built-in sweep.
        cameras: several cameras: name -> intrinsics (a version-2 dataset, one image
            per camera and robot state).
    """

    placement: str = "penalty_mark"
    placement_error: tuple[float, float, float] | None = None
    field_reference: str = FIELD_FILE
    camera: CameraModel | None = None
    robot_reference: str = "kidsize"
    robot_config_reference: str | None = None
    features: bool = True
    trajectory: JointTrajectory | None = None
    cameras: Mapping[str, CameraModel] | None = None


def simulate_field(
    robot: RobotModel,
    truth: Mapping[str, float],
    field: FieldModel,
    settings: SimulationSettings | None = None,
    options: FieldSimulationOptions | None = None,
) -> FieldSimulation:
    """Simulate a field session of ``robot`` with true offsets ``truth`` [rad].

    ``settings`` default: :data:`FIELD_FRAMES` frames with the lean protocol
    (:data:`FIELD_LEAN_DEG`), which makes a yaw offset separable from the
    placement's yaw. ``settings.render`` renders images and detects the line
    points in them. ``options``: the placement, its error, the cameras and what
    dataset.yaml names (:class:`FieldSimulationOptions`).

    A robot whose offset set is chosen on the data (``offsets: auto``) gets it
    chosen on this field session, as its calibration will
    (:func:`calibrate.targets.field.solve.choose_on_session`): a first, unrendered session
    of every candidate decides the set, then the session is simulated with the
    truth of that set.
    """
    settings = settings or SimulationSettings(n_frames=FIELD_FRAMES, lean_sweep_deg=FIELD_LEAN_DEG)
    options = options or FieldSimulationOptions()
    if robot.config.offsets_auto:
        robot, truth = _offset_set_of_this_session(robot, truth, field, settings, options)
    nominal = named_placement(field, options.placement)
    rng = np.random.default_rng(settings.seed + 7919)
    error = options.placement_error
    if error is None:
        error = _drawn_placement_error(rng)
    true_placement = Placement(nominal.x + error[0], nominal.y + error[1], nominal.yaw + error[2])
    recording = record_session(
        robot,
        truth,
        dataclasses.replace(settings, placement=true_placement, render=False),
        np.random.default_rng(settings.seed),
        camera=options.camera,
        cameras=options.cameras,
        trajectory=options.trajectory,
    )
    dataset = simulated_dataset(
        recording,
        carpet=None,
        placement=nominal,
        detections=Detections.empty(),
        metadata=_metadata(settings, options),
        robot_reference=options.robot_reference,
        robot_config_reference=options.robot_config_reference,
    )
    points, images = _line_points(
        field, dataset, recording.true_poses, recording.true_cameras, settings, options, rng
    )
    return FieldSimulation(
        dataset=dataset,
        field=field,
        points=points,
        truth=recording.truth,
        placement_truth=true_placement,
        placement_error=tuple(float(v) for v in error),
        true_poses=recording.true_poses,
        images=images,
        true_cameras=None if settings.camera_error is None else recording.true_cameras,
    )


def _offset_set_of_this_session(
    robot: RobotModel,
    truth: Mapping[str, float],
    field: FieldModel,
    settings: SimulationSettings,
    options: FieldSimulationOptions,
) -> tuple[RobotModel, dict[str, float]]:
    """The offset set chosen on an unrendered session of every candidate, and the
    truth of that set."""
    every = RobotModel(dataclasses.replace(robot.config, offsets_auto=False), robot.offsets)
    probe = simulate_field(
        every, truth, field, dataclasses.replace(settings, render=False), options
    )
    probe_session = FieldSession(probe.dataset, field, probe.points)
    chosen, selection = choose_on_session(probe_session, robot)
    return chosen, truth_of_selection(truth, robot.offsets, chosen.offsets, selection.left_out)


def _drawn_placement_error(rng: np.random.Generator) -> tuple[float, float, float]:
    """(dx, dy [m], dyaw [rad]) drawn uniformly within :data:`PLACEMENT_ERROR`."""
    ex, ey, eyaw = PLACEMENT_ERROR
    return (
        float(rng.uniform(-ex, ex)),
        float(rng.uniform(-ey, ey)),
        math.radians(float(rng.uniform(-eyaw, eyaw))),
    )


def _metadata(settings: SimulationSettings, options: FieldSimulationOptions) -> dict[str, Any]:
    """dataset.yaml's ``target``, ``field`` and ``simulated`` entries of a field session."""
    return {
        "target": "field",
        "field": options.field_reference,
        "simulated": {
            "seed": settings.seed,
            "render": settings.render,
            "placement": options.placement,
            **lean_metadata(settings),
        },
    }


def _line_points(
    field: FieldModel,
    dataset: Dataset,
    poses: CameraPoses,
    true_cameras: dict[str, CameraModel],
    settings: SimulationSettings,
    options: FieldSimulationOptions,
    rng: np.random.Generator,
) -> tuple[LinePoints, list[np.ndarray] | None]:
    """What the cameras record of the field at the true ``poses`` through their
    ``true_cameras`` (name -> intrinsics): line points found in rendered images (and the
    images), or projected ones (and None)."""
    # each camera sees the field through its own intrinsics (frame rows: state-major)
    frame_cameras = dataset.frame_cameras()
    views = [(model, np.flatnonzero(frame_cameras == name)) for name, model in true_cameras.items()]
    if settings.render:
        models = [true_cameras[name] for name in frame_cameras]
        images = render_session(field, models, poses, rng)
        # the detector knows the nominal camera only, as a robot's does
        points = _merged(
            [
                detect_line_points(
                    [images[r] for r in rows], dataset.frames.frame_ids[rows], nominal
                )
                for (_, rows), nominal in zip(views, dataset.camera_models.values(), strict=True)
            ]
        )
        return points, images
    parts = []
    for model, rows in views:
        view = CameraPoses(poses.R_world_camera[rows], poses.t_world_camera[rows])
        seen = project_field(field, model, view, rng, settings.noise_px)
        ids = dataset.frames.frame_ids[rows][seen.frame_ids]
        parts.append(dataclasses.replace(seen, frame_ids=ids))
    points = _merged(parts)
    if not options.features:
        keep = points.kinds == "line"
        points = LinePoints(points.frame_ids[keep], points.pixels[keep], points.kinds[keep])
    return points, None


FIELD_SIMULATION_FILES = (
    "dataset.yaml", "frames.csv", "imu.csv", "truth.yaml", "images", FIELD_FILE, LINE_POINTS_FILE,
)  # fmt: skip


def write_field_simulation(simulation: FieldSimulation, out_dir: str | Path) -> Path:
    """Write the field dataset (dataset.yaml, frames.csv, field.yaml, line_points.csv,
    images) and ``truth.yaml`` (offsets and the placement truth) into a fresh ``out_dir``."""
    out = Path(out_dir)
    dx, dy, dyaw = simulation.placement_error
    placement = simulation.placement_truth
    with output_folder(out, FIELD_SIMULATION_FILES) as folder:
        write_simulated_dataset(
            folder,
            simulation.dataset,
            simulation.images,
            simulation.truth,
            placement_truth={
                "x": placement.x,
                "y": placement.y,
                "yaw_deg": math.degrees(placement.yaw),
            },
            placement_error={"place_x": dx, "place_y": dy, "place_yaw_deg": math.degrees(dyaw)},
            **intrinsics_entry(simulation.true_cameras),
        )
        write_field(simulation.field, folder / FIELD_FILE)
        write_line_points(simulation.points, folder / LINE_POINTS_FILE)
    return out
