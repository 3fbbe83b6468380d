"""Known ground points projected into a simulated camera's images, with pixel noise.

A point target (the carpet's markers, or any other layout of points with ids at
known ground positions) is given as :class:`KnownPoints`: plain arrays, no
detector specifics. Each point may carry an outline (a marker's four corners)
that must be seen with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.simulation.rolling_shutter import ShutterPoses, project_rolling
from calibrate.simulation.sightings import Sightings
from ipm.camera import CameraModel
from ipm.ground import ground_to_pixels
from robot_description.model import CameraPoses

#: A point (and its outline) is seen only this far inside the image edges [px].
EDGE_MARGIN_PX = 3.0


@dataclass(frozen=True)
class KnownPoints:
    """Points with ids at known positions on the ground (z = 0), world frame.

    ``ids`` (M,) int; ``positions`` (M, 2) (x, y) [m]: the point a detection
    reports (a marker's centre); ``corners`` (M, 4, 2) [m] or None: an outline
    that must be in view for a detection (a marker's corners, in ArUco order);
    ``area`` (x_low, x_high, y_low, y_high) [m]: where the target lies (random
    false detections fall there); ``codes`` (M, B, B) bool or None: the bit codes
    a detector decodes (a wrong-id misread turns one into a near other). Being a
    :class:`calibrate.session.dataset.PointLayout`, it can be a dataset's layout.
    """

    ids: np.ndarray
    positions: np.ndarray
    corners: np.ndarray | None = None
    area: tuple[float, float, float, float] | None = None
    codes: np.ndarray | None = None

    def index_of(self, ids: np.ndarray, missing_ok: bool = False) -> np.ndarray:
        """(N,) int64 row of each of ``ids`` (N,) in :attr:`ids`: -1 for an unknown one with
        ``missing_ok``, else an unknown one raises CalibrationError."""
        query = np.asarray(ids, dtype=np.int64).reshape(-1)
        order = np.argsort(self.ids, kind="stable")
        sorted_ids = self.ids[order]
        rows = np.full(query.shape, -1, dtype=np.int64)
        if sorted_ids.size:
            slot = np.clip(np.searchsorted(sorted_ids, query), 0, sorted_ids.size - 1)
            rows = np.where(sorted_ids[slot] == query, order[slot], -1).astype(np.int64)
        if not missing_ok and (rows < 0).any():
            unknown = sorted(set(query[rows < 0].tolist()))
            raise CalibrationError(f"point id(s) {unknown[:10]} are not the target's")
        return rows


def project_points(
    camera: CameraModel,
    poses: CameraPoses,
    ground: np.ndarray,
    margin: float = EDGE_MARGIN_PX,
) -> tuple[np.ndarray, np.ndarray]:
    """Groups of ground points in every frame: ``ground`` (M, K, 2) (x, y) [m], z = 0.

    Returns (F, M, K, 2) raw pixels and (F, M) bool: every point of the group in
    front of the camera and at least ``margin`` [px] inside the image. Poses of a
    rolling-shutter camera (:class:`~calibrate.simulation.rolling_shutter.ShutterPoses`)
    see each point from the pose at its own row's time.
    """
    if isinstance(poses, ShutterPoses) and poses.readout > 0.0:
        return project_rolling(camera, poses, ground, margin)
    ground = np.asarray(ground, dtype=float)
    n_frames, (n_groups, per_group, _) = len(poses.t_world_camera), ground.shape
    points = np.concatenate([ground, np.zeros((n_groups, per_group, 1))], axis=-1).reshape(-1, 3)
    pose_index = np.repeat(np.arange(n_frames), len(points))
    tiled = np.tile(points, (n_frames, 1))
    pixels, valid = ground_to_pixels(
        camera, poses.R_world_camera, poses.t_world_camera, tiled, pose_index
    )
    pixels = pixels.reshape(n_frames, n_groups, per_group, 2)
    valid = valid.reshape(n_frames, n_groups, per_group).all(axis=-1)
    inside = (
        (pixels[..., 0] >= margin) & (pixels[..., 0] <= camera.width - 1 - margin)
        & (pixels[..., 1] >= margin) & (pixels[..., 1] <= camera.height - 1 - margin)
    ).all(axis=-1)  # fmt: skip
    return pixels, valid & inside


def project_known_points(
    points: KnownPoints, camera: CameraModel, poses: CameraPoses, margin: float = EDGE_MARGIN_PX
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`project_points` of each point followed by its corners (if any): (F, M, K, 2)
    pixels (K = 1, or 5 with corners) and (F, M) bool seen."""
    ground = points.positions[:, None, :]
    if points.corners is not None:
        ground = np.concatenate([ground, points.corners], axis=1)
    return project_points(camera, poses, ground, margin)


def sightings_of(ids: np.ndarray, pixels: np.ndarray, seen: np.ndarray) -> Sightings:
    """The true sightings where ``seen`` (F, M): of the points ``ids`` (M,) at ``pixels``
    (F, M, K, 2) from :func:`project_known_points` (the point, then its corners)."""
    frame_rows, rows = np.nonzero(seen)
    corners = pixels[frame_rows, rows, 1:] if pixels.shape[2] > 1 else None
    return Sightings.true(frame_rows, ids[rows], pixels[frame_rows, rows, 0], corners)


def with_pixel_noise(sightings: Sightings, noise_px: float, rng: np.random.Generator) -> Sightings:
    """``sightings`` with independent Gaussian noise of ``noise_px`` [px] on every
    pixel coordinate (the points, then the corners)."""
    pixels = sightings.pixels + rng.normal(0.0, noise_px, sightings.pixels.shape)
    corners = sightings.corners
    if corners is not None:
        corners = corners + rng.normal(0.0, noise_px, corners.shape)
    return Sightings(sightings.frame_rows, sightings.ids, pixels, corners, sightings.kinds)
