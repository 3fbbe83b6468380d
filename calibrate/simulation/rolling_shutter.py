"""A rolling-shutter camera in simulation: every point seen from the camera pose at the
time its own image row is exposed.

A frame's centre row, ``v_c = (height - 1) / 2``, is exposed at the frame's exposure
stamp ``t_f``; row ``v`` at ``t_f + row_delay(v)`` with the line time ``readout /
height`` (:func:`calibrate.solve.rolling_shutter.row_delay`). The row a point falls
in depends on the pose it is seen from, so its pixel is a fixed point,
``v = project(pose(t_f + row_delay(v)))``, found in three stages:

1. the *chord* (no kinematics per point): each frame's pose moving uniformly, on the
   geodesic in rotation and linearly in translation, between the exact poses at its
   first and last row's times; three fixed-point steps for every point near the view;
2. each group's first point (a marker's centre: the pixel a detection reports), where
   the group may be in view: fixed-point steps with the exact pose at its own time (one
   forward-kinematics pass over those points per step) until each is within
   :data:`EXACT_TOLERANCE_PX` (1e-4 px) of its fixed point. A step shrinks a pixel's
   error by the factor ``c = line_time * |dv/dt|`` (at most 1.4 % at 30 ms and 30 deg/s:
   two or three steps; the bound used is twice the frame's skew over the image height);
   the chord alone is off by 0.0015 px (median; 0.05 px at the 99th percentile, 2 px
   where the sweep reverses within the readout);
3. the rest of each group (a marker's corners, which calibration does not use): to
   first order from its first point's exact pose, at the frame's chord rate; exact
   where the sweep's speed is constant, off where the readout spans a reversal of the
   sweep by up to ``|delay to the first point| * |change of rate|`` (0.4 px for a
   corner 20 rows away at a reversal of 60 deg/s).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from calibrate.solve.rolling_shutter import row_delay
from ipm.camera import CameraModel
from ipm.ground import ground_to_pixels
from robot_description.model import CameraPoses

log = logging.getLogger(__name__)

#: The exact fixed-point steps stop for a point once its pixel is within this of the
#: fixed point [px] (bounded from its last step and the step's contraction).
EXACT_TOLERANCE_PX = 1e-4
#: At most this many exact steps (two or three on a robot's sweep, where a step shrinks
#: the error 100-fold; dozens only where the camera turns tens of degrees in a readout).
MAX_EXACT_STEPS = 50
#: Fixed-point steps on the chord and for the rest of each group.
CHORD_STEPS = 3
#: A group counts as possibly in view when its points at the centre row's pose lie
#: within the image grown by this [px] plus four times the frame's largest skew.
VIEW_SLACK_PX = 8.0

#: ``(frames (n,), times (n,) [s]) -> (n,) CameraPoses``: a frame's camera at a time.
PoseAt = Callable[[np.ndarray, np.ndarray], CameraPoses]


@dataclass(frozen=True)
class ShutterPoses(CameraPoses):
    """Camera poses of F frames of a rolling-shutter camera.

    ``R_world_camera`` (F, 3, 3) and ``t_world_camera`` (F, 3) [m] are each frame's
    pose at its centre row's exposure, ``times`` (F,) [s]; ``readout`` [s] the
    shutter's readout time; ``pose_at`` the exact pose of a frame's camera at any time.
    """

    times: np.ndarray
    readout: float
    pose_at: PoseAt

    def of_frames(self, rows: np.ndarray) -> ShutterPoses:
        """The poses of the frames ``rows`` (R',) alone (row i of the result is ``rows[i]``)."""
        rows = np.asarray(rows, dtype=int)
        pose_at = self.pose_at
        return ShutterPoses(
            self.R_world_camera[rows],
            self.t_world_camera[rows],
            self.times[rows],
            self.readout,
            lambda frames, times: pose_at(rows[frames], times),
        )


def project_rolling(
    camera: CameraModel, poses: ShutterPoses, ground: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`calibrate.simulation.projection.project_points` through a rolling shutter:
    groups of ground points ``ground`` (M, K, 2) [m], z = 0, each point seen from the
    pose at its own row's time (``poses.readout`` > 0). Returns (F, M, K, 2) raw pixels and (F, M) bool: every
    point of the group in front of the camera and at least ``margin`` [px] inside the
    image (pixels of groups that cannot be in view are the centre row's)."""
    ground = np.asarray(ground, dtype=float)
    n_frames, (n_groups, per_group, _) = len(poses.times), ground.shape
    points = np.concatenate([ground, np.zeros((n_groups, per_group, 1))], axis=-1)
    pixels, front = _at_centre_row(camera, poses, points.reshape(-1, 3))
    pixels = pixels.reshape(n_frames, n_groups, per_group, 2)
    front = front.reshape(n_frames, n_groups, per_group)
    chord = _Chord.of(camera, poses)
    frames, groups = np.nonzero(_maybe_in_view(camera, pixels, front, chord))
    world = points[groups]  # (G, K, 3)
    frame_of = np.repeat(frames, per_group)
    seen, seen_front = _on_chord(
        camera, chord, world.reshape(-1, 3), frame_of, pixels[frames, groups]
    )
    seen = seen.reshape(-1, per_group, 2)
    seen_front = seen_front.reshape(-1, per_group)
    first, first_front, R, t = _exact_first_points(
        camera, poses, chord, world[:, 0], frames, seen[:, 0]
    )
    seen[:, 0], seen_front[:, 0] = first, first_front
    if per_group > 1:
        rest, rest_front = _rest_of_groups(camera, chord, world[:, 1:], frames, first, R, t)
        seen[:, 1:], seen_front[:, 1:] = rest, rest_front
    pixels[frames, groups] = seen
    inside = (
        (seen[..., 0] >= margin) & (seen[..., 0] <= camera.width - 1 - margin)
        & (seen[..., 1] >= margin) & (seen[..., 1] <= camera.height - 1 - margin)
    ).all(axis=-1)  # fmt: skip
    valid = np.zeros((n_frames, n_groups), dtype=bool)
    valid[frames, groups] = seen_front.all(axis=-1) & inside
    return pixels, valid


def _at_centre_row(
    camera: CameraModel, poses: CameraPoses, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(F P, 2) pixels and (F P,) in front of every point (P, 3) in every frame, seen
    from the frames' centre-row poses."""
    n_frames = len(poses.t_world_camera)
    pose_index = np.repeat(np.arange(n_frames), len(points))
    return ground_to_pixels(
        camera, poses.R_world_camera, poses.t_world_camera, np.tile(points, (n_frames, 1)),
        pose_index,
    )  # fmt: skip


@dataclass(frozen=True)
class _Chord:
    """Each frame's pose between its first and last row's exposure (rows 0 and H - 1):
    the exact poses there, the rotation ``turn`` (F, 3) [rad] (world frame) and shift
    (F, 3) [m] from the first to the last, over ``delays`` (first, last) [s] from the
    centre row; ``readout`` [s] the shutter's."""

    R_first: np.ndarray
    t_first: np.ndarray
    turn: np.ndarray
    shift: np.ndarray
    delays: tuple[float, float]
    readout: float

    @classmethod
    def of(cls, camera: CameraModel, poses: ShutterPoses) -> _Chord:
        rows = np.array([0.0, camera.height - 1.0])
        first, last = (float(d) for d in row_delay(rows, camera.height, poses.readout))
        frames = np.arange(len(poses.times))
        at_first = poses.pose_at(frames, poses.times + first)
        at_last = poses.pose_at(frames, poses.times + last)
        R0, R1 = at_first.R_world_camera, at_last.R_world_camera
        turn = Rotation.from_matrix(R1 @ np.swapaxes(R0, -1, -2)).as_rotvec()
        shift = at_last.t_world_camera - at_first.t_world_camera
        return cls(R0, at_first.t_world_camera, turn, shift, (first, last), poses.readout)

    @property
    def span(self) -> float:
        """[s] from the first row's exposure to the last's."""
        return self.delays[1] - self.delays[0]

    def poses(self, frames: np.ndarray, delays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, 3), (n, 3): the chord's pose of the frames ``frames`` (n,) at ``delays``
        (n,) [s] from their centre rows."""
        w = (delays - self.delays[0]) / self.span
        R = Rotation.from_rotvec(w[:, None] * self.turn[frames]).as_matrix() @ self.R_first[frames]
        return R, self.t_first[frames] + w[:, None] * self.shift[frames]

    def skew_px(self, camera: CameraModel) -> np.ndarray:
        """(F,) a bound on how far a point moves in a frame's image during its readout [px]
        (the turn at the focal length; the shift is negligible at carpet distances)."""
        focal = float(max(camera.camera_matrix[0, 0], camera.camera_matrix[1, 1]))
        return np.linalg.norm(self.turn, axis=1) * focal


def _maybe_in_view(
    camera: CameraModel, pixels: np.ndarray, front: np.ndarray, chord: _Chord
) -> np.ndarray:
    """(F, M): groups whose points are all in front and within the image grown by
    VIEW_SLACK_PX plus four times the frame's skew, at the centre row's pose."""
    slack = (VIEW_SLACK_PX + 4.0 * chord.skew_px(camera))[:, None, None]
    u, v = pixels[..., 0], pixels[..., 1]
    with np.errstate(invalid="ignore"):
        near = (
            (u >= -slack)
            & (u <= camera.width - 1 + slack)
            & (v >= -slack)
            & (v <= camera.height - 1 + slack)
        )
    return (front & near).all(axis=-1)


def _project(
    camera: CameraModel, R: np.ndarray, t: np.ndarray, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) pixels and (n,) valid of the points (n, 3), each from its own pose (n,), as
    :func:`ipm.ground.ground_to_pixels` projects them (NaN behind the camera or beyond
    the distortion's fold), without its checks of every pose (these are rotations)."""
    points_camera = np.einsum("nji,nj->ni", R, points - t)
    pixels, valid = camera.project(points_camera)
    with np.errstate(divide="ignore", invalid="ignore"):
        normalized = points_camera[:, :2] / points_camera[:, 2:3]
    folded = valid & ~camera.in_valid_domain(np.where(valid[:, None], normalized, 0.0))
    pixels[folded] = np.nan
    return pixels, valid & ~folded


def _on_chord(
    camera: CameraModel,
    chord: _Chord,
    points: np.ndarray,
    frames: np.ndarray,
    start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The points (n, 3) of the frames ``frames`` (n,) seen along the chord: CHORD_STEPS
    fixed-point steps from the centre row's pixels ``start`` (..., 2)."""
    pixels, valid = start.reshape(-1, 2), np.ones(len(points), dtype=bool)
    for _ in range(CHORD_STEPS):
        delays = row_delay(np.nan_to_num(pixels[:, 1]), camera.height, chord.readout)
        R, t = chord.poses(frames, delays)
        pixels, valid = _project(camera, R, t, points)
    return pixels, valid


def _exact_first_points(
    camera: CameraModel,
    poses: ShutterPoses,
    chord: _Chord,
    points: np.ndarray,
    frames: np.ndarray,
    start: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The groups' first points (G, 3) of the frames ``frames`` (G,) with the exact pose
    at their own row's time, fixed-point steps from ``start`` (G, 2): pixels (G, 2),
    in front (G,), and the poses they are seen from, R (G, 3, 3) and t (G, 3).

    A step shrinks a pixel's error by at most ``c = line_time * |dv/dt|``, bounded here
    by twice the frame's skew over the image height; a point stops once its last step
    ``d`` bounds the error left, ``d c / (1 - c)``, below EXACT_TOLERANCE_PX."""
    contraction = np.minimum(2.0 * chord.skew_px(camera) / camera.height, 0.95)[frames]
    enough = EXACT_TOLERANCE_PX * (1.0 - contraction) / np.maximum(contraction, 1e-12)
    pixels = start.copy()
    valid = np.ones(len(points), dtype=bool)
    R = np.empty((len(points), 3, 3))
    t = np.empty((len(points), 3))
    active = np.arange(len(points))
    steps = 0
    while len(active) and steps < MAX_EXACT_STEPS:
        delays = row_delay(np.nan_to_num(pixels[active, 1]), camera.height, poses.readout)
        at = poses.pose_at(frames[active], poses.times[frames[active]] + delays)
        R[active], t[active] = at.R_world_camera, at.t_world_camera
        moved, valid[active] = _project(camera, R[active], t[active], points[active])
        change = np.abs(moved[:, 1] - pixels[active, 1])
        pixels[active] = moved
        active = active[~(change <= enough[active])]  # NaN (behind the camera): stop
        active = active[valid[active]]
        steps += 1
    if len(active):
        log.warning(
            "rolling shutter: %d of %d points did not settle within %g px in %d steps (the "
            "camera turns too fast for its readout)",
            len(active), len(points), EXACT_TOLERANCE_PX, steps,
        )  # fmt: skip
    log.debug("rolling shutter: %d points, %d exact steps", len(points), steps)
    return pixels, valid, R, t


def _rest_of_groups(
    camera: CameraModel,
    chord: _Chord,
    points: np.ndarray,
    frames: np.ndarray,
    first: np.ndarray,
    R_first: np.ndarray,
    t_first: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The other points (G, K - 1, 3) of each group: from the first point's exact pose
    (``R_first``, ``t_first`` at its pixel ``first`` (G, 2)) moved at the frame's chord
    rate to their own rows, CHORD_STEPS fixed-point steps. Returns (G, K - 1, 2) pixels
    and (G, K - 1) in front."""
    n, rest, _ = points.shape
    readout = chord.readout
    rate = chord.turn[frames] / chord.span  # (G, 3) [rad/s]
    velocity = chord.shift[frames] / chord.span  # (G, 3) [m/s]
    reference = row_delay(np.nan_to_num(first[:, 1]), camera.height, readout)
    flat = points.reshape(-1, 3)
    pixels = np.repeat(first, rest, axis=0)
    valid = np.ones(len(flat), dtype=bool)
    for _ in range(CHORD_STEPS):
        later = row_delay(np.nan_to_num(pixels[:, 1]), camera.height, readout).reshape(n, rest)
        later = later - reference[:, None]  # (G, K - 1) [s] after the first point
        turns = Rotation.from_rotvec((later[..., None] * rate[:, None, :]).reshape(-1, 3))
        R = turns.as_matrix() @ np.repeat(R_first, rest, axis=0)
        t = np.repeat(t_first, rest, axis=0) + (later[..., None] * velocity[:, None, :]).reshape(
            -1, 3
        )
        pixels, valid = _project(camera, R, t, flat)
    return pixels.reshape(n, rest, 2), valid.reshape(n, rest)
