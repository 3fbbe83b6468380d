"""Simulated carpet sessions: the robot on the carpet sweeping its neck.

The robot's session is the simulation room's (:func:`calibrate.simulation.recording.
record_session`: motion, encoders, IMU, true camera poses). What its cameras see of
the carpet is either the marker centres and corners projected through the exact
camera model plus pixel noise, or (``render=True``) the markers found by the real
ArUco detector in images rendered through the exact camera model. That camera model
is the true one: the dataset's, or with ``settings.camera_error`` the dataset's with
that error (:mod:`calibrate.simulation.camera_error`; the dataset keeps the nominal
one). False detections (:mod:`calibrate.simulation.false_detections`) are applied
to either kind.

``Simulation.false_mask`` and ``detection_kinds`` record which detections are
false (for tests); the dataset written to disk does not.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import multiprocessing
import os
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from calibrate.simulation.assembly import lean_metadata, simulated_dataset
from calibrate.simulation.false_detections import add_false_detections
from calibrate.simulation.imaging import Exposure
from calibrate.simulation.motion import JointTrajectory
from calibrate.simulation.projection import (
    KnownPoints,
    project_known_points,
    sightings_of,
    with_pixel_noise,
)
from calibrate.simulation.recording import RobotRecording, record_session, truth_of_selection
from calibrate.simulation.session import Simulation
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.sightings import TRUE_KIND, Sightings, detections_of, merge_sightings
from calibrate.solve.offset_selection import choose_on
from calibrate.solve.points import CalibrationProblem
from calibrate.targets.carpet.detect import detect_markers
from calibrate.targets.carpet.layout import (
    Carpet,
    default_carpet,
    marker_bits,
    marker_corners,
)
from calibrate.targets.carpet.render import render_frame
from ipm.camera import CameraModel
from robot_description.model import CameraPoses, RobotModel
from robot_description.plumbing.progress import Progress

log = logging.getLogger(__name__)

#: Random false detections fall on the carpet from this far ahead of its near edge [m].
FALSE_AREA_NEAR_M = 0.1


def simulate(
    robot: RobotModel,
    truth: Mapping[str, float],
    settings: SimulationSettings | None = None,
    *,
    camera: CameraModel | None = None,
    carpet: Carpet | None = None,
    robot_reference: str = "kidsize",
    robot_config_reference: str | None = None,
    cameras: Mapping[str, CameraModel] | None = None,
    trajectory: JointTrajectory | None = None,
) -> Simulation:
    """Simulate one calibration session of ``robot`` with the true offsets ``truth`` [rad].

    Offsets of ``truth`` that ``robot``'s offset set lacks (a mount yaw on a robot
    whose set is the paper's five) act on the true poses too; the dataset names no
    offset set, so its calibration estimates the robot config's
    (:func:`calibrate.simulation.recording.true_model`). A robot whose set is chosen on
    the data (``offsets: auto``) is simulated with the candidates this session's choice
    keeps (a left-out candidate as 0) and the truth's other offsets.
    ``robot_reference`` is what dataset.yaml names as the robot (a bundled name or a
    URDF path).

    ``cameras`` (a robot with several cameras): camera name -> intrinsics of the
    cameras that record (a version-2 dataset). Every camera takes an image of
    each of the ``n_frames`` robot states at the same stamp: frame id
    ``state * len(cameras) + k`` is camera k's image of that state.
    ``trajectory``: instead of :func:`calibrate.simulation.sweep.neck_sweep`, the true
    angles [rad] of the joints it names at the (F,) frame times since the first frame
    [s] (a plan, calibrate/output/plan.py); the other joints stand as without it.
    """
    settings = settings or SimulationSettings()
    camera = camera or default_camera()
    carpet = carpet or default_carpet()
    if robot.config.offsets_auto:
        robot, truth = _offset_set_of_this_session(
            robot, truth, settings, camera, carpet, cameras, trajectory
        )
    rng = np.random.default_rng(settings.seed)
    recording = record_session(
        robot, truth, settings, rng, camera=camera, cameras=cameras, trajectory=trajectory
    )
    seen, images = _sightings_of_every_camera(recording, carpet, rng)
    dataset = simulated_dataset(
        recording,
        carpet=carpet,
        placement=settings.placement,
        detections=detections_of(seen, recording.frame_ids),
        metadata=_metadata(settings, seen.n_false),
        robot_reference=robot_reference,
        robot_config_reference=robot_config_reference,
    )
    kinds = seen.kinds
    return Simulation(
        dataset, recording.truth, recording.true_poses, images, seen.n_false,
        kinds != TRUE_KIND, kinds,
        true_cameras=None if settings.camera_error is None else recording.true_cameras,
    )  # fmt: skip


def _offset_set_of_this_session(
    robot: RobotModel,
    truth: Mapping[str, float],
    settings: SimulationSettings,
    camera: CameraModel,
    carpet: Carpet,
    cameras: Mapping[str, CameraModel] | None,
    trajectory: JointTrajectory | None,
) -> tuple[RobotModel, dict[str, float]]:
    """A robot whose offset set is chosen on the data (``offsets: auto``, a robot without
    a neck: the set depends on the sweep): the set decided on this very session (as
    calibration will), and the truth of that set plus the truth's offsets that are not
    candidates (they act on the true poses: :func:`calibrate.simulation.recording.true_model`)."""
    fixed = RobotModel(dataclasses.replace(robot.config, offsets_auto=False), robot.offsets)
    probe = simulate(
        fixed, truth, settings, camera=camera, carpet=carpet, cameras=cameras,
        trajectory=trajectory,
    )  # fmt: skip
    chosen, selection = choose_on(probe.dataset, robot, CalibrationProblem.build)
    return chosen, truth_of_selection(truth, robot.offsets, chosen.offsets, selection.left_out)


def _sightings_of_every_camera(
    recording: RobotRecording, carpet: Carpet, rng: np.random.Generator
) -> tuple[Sightings, list[np.ndarray] | None]:
    """Every camera's detections of the carpet in one (frame rows of the whole session),
    and the rendered images by frame row (None without rendering)."""
    settings = recording.settings
    parts, images_by_row = [], {}
    for model, rows, poses in recording.camera_views():
        seen, images = carpet_sightings(settings, carpet, model, poses, rng)
        parts.append(seen.in_rows(rows))
        for local, image in enumerate(images or []):
            images_by_row[int(rows[local])] = image
    images = [images_by_row[r] for r in range(len(recording.state))] if settings.render else None
    return merge_sightings(parts), images


def _metadata(settings: SimulationSettings, n_false: int) -> dict[str, Any]:
    """dataset.yaml's ``simulated`` entry of a carpet session."""
    return {
        "simulated": {
            "seed": settings.seed,
            "render": settings.render,
            "false_detections": n_false,
            "false_kind": settings.false_kind,
            **({} if settings.latency is None else {"latency_s": settings.latency}),
            **(
                {}
                if settings.rolling_shutter is None
                else {"rolling_shutter_s": settings.rolling_shutter}
            ),
            **lean_metadata(settings),
        }
    }


@functools.lru_cache(maxsize=4)
def carpet_points(carpet: Carpet) -> KnownPoints:
    """The carpet's markers as known points: centres, corners, the carpet's area (from
    :data:`FALSE_AREA_NEAR_M` ahead) and the markers' code bits (without the border)."""
    corners = np.array([marker_corners(m) for m in carpet.markers]).reshape(-1, 4, 2)
    codes = np.array([marker_bits(carpet.dictionary, int(i))[1:-1, 1:-1] for i in carpet.ids])
    for array in (corners, codes):
        array.setflags(write=False)
    area = (FALSE_AREA_NEAR_M, carpet.depth, -carpet.width / 2, carpet.width / 2)
    return KnownPoints(carpet.ids, carpet.positions, corners, area, codes)


def carpet_sightings(
    settings: SimulationSettings,
    carpet: Carpet,
    camera: CameraModel,
    poses: CameraPoses,
    rng: np.random.Generator,
) -> tuple[Sightings, list[np.ndarray] | None]:
    """One camera's detections of its frames (rows of ``poses``), true ones and
    ``settings``' false ones, and the rendered images (None without rendering)."""
    images: list[np.ndarray] | None = None
    if settings.render:
        seen, images = render_and_detect(carpet, camera, poses, rng)
    else:
        seen = project_markers(carpet, camera, poses, settings.min_side_px)
        seen = with_pixel_noise(seen, settings.noise_px, rng)
    seen = add_false_detections(
        seen, carpet_points(carpet), camera, poses, rng,
        kind=settings.false_kind, rate=settings.false_positive_rate, noise_px=settings.noise_px,
    )  # fmt: skip
    return seen, images


def project_markers(
    carpet: Carpet, camera: CameraModel, poses: CameraPoses, min_side_px: float
) -> Sightings:
    """The markers each frame sees fully (centre and corners inside the image, every
    side at least ``min_side_px`` long): centre pixels (N, 2), corner pixels (N, 4, 2)."""
    points = carpet_points(carpet)
    pixels, seen = project_known_points(points, camera, poses)
    quad = pixels[..., 1:, :]
    sides = np.linalg.norm(quad - np.roll(quad, -1, axis=-2), axis=-1).min(axis=-1)
    return sightings_of(points.ids, pixels, seen & (sides >= min_side_px))


def _render_one(args: tuple) -> tuple[np.ndarray, object]:
    """Render one frame (a random exposure from its own seed) and detect the markers in it."""
    carpet, camera, R, t, seed = args
    rng = np.random.default_rng(seed)
    exposure = Exposure(
        blur_sigma_px=float(rng.uniform(0.3, 0.8)),
        noise_std=float(rng.uniform(1.0, 3.0)),
        brightness=float(rng.uniform(0.8, 1.15)),
        contrast=float(rng.uniform(0.85, 1.1)),
    )
    image = render_frame(carpet, camera, R, t, rng, exposure)
    return image, detect_markers(image, carpet)


def render_and_detect(
    carpet: Carpet, camera: CameraModel, poses: CameraPoses, rng: np.random.Generator
) -> tuple[Sightings, list[np.ndarray]]:
    """Render every frame of ``poses`` (in worker processes when there are many) and detect
    the markers in the images: the detections and the images."""
    seeds = rng.integers(0, 2**63, len(poses.t_world_camera))
    jobs = [
        (carpet, camera, poses.R_world_camera[f], poses.t_world_camera[f], int(seeds[f]))
        for f in range(len(seeds))
    ]
    workers = min(len(os.sched_getaffinity(0)), 8)
    start = time.perf_counter()
    log.info("rendering and detecting %d frames (%d process(es))", len(jobs), workers)
    bar = Progress(len(jobs), "render + detect", sys.stderr, sys.stderr.isatty())
    results = []
    if workers > 1 and len(jobs) > 8:
        # spawn, not fork: forking after OpenCV started its thread pool can hang
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for result in pool.imap(_render_one, jobs, chunksize=8):
                results.append(result)
                bar.update(len(results))
    else:
        for job in jobs:
            results.append(_render_one(job))
            bar.update(len(results))
    log.info("rendered %d frames in %.1f s", len(results), time.perf_counter() - start)
    frames, ids, pixels, corners, images = [], [], [], [], []
    for f, (image, found) in enumerate(results):
        images.append(image)
        frames.append(np.full(len(found.ids), f))
        ids.append(found.ids)
        pixels.append(found.centres)
        corners.append(found.corners)
    seen = Sightings.true(
        np.concatenate(frames).astype(int),
        np.concatenate(ids),
        np.concatenate(pixels).reshape(-1, 2),
        np.concatenate(corners).reshape(-1, 4, 2),
    )
    return seen, images
