"""Render the field as the robot's camera sees it (colour), with distractors.

The same ray casting as the carpet's :mod:`calibrate.targets.carpet.render` (the
per-camera ray grid and the exposure of :mod:`calibrate.simulation.imaging`: exact
camera model, supersampling, blur, noise): each (sub-)pixel's ray meets the ground,
which is looked up in a colour texture of the field (grass with mowing stripes and
texel noise, white lines). On top, per frame,
things a line detector must not take for lines:

- a ball (white with black patches) lying on the field;
- another robot: a dark box standing on the field;
- the goal posts: white cylinders standing on the goal lines;
- exposure: brightness, contrast and a colour cast change from frame to frame.

Objects standing on the ground are drawn as their projected silhouettes
(convex hull of points on their surface, nearest first is not needed: they do
not overlap in the sessions simulated).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import cv2
import numpy as np

from calibrate.simulation.imaging import Exposure, expose, ray_grid
from calibrate.targets.field.model import FieldModel
from ipm.camera import CameraModel
from ipm.ground import ground_to_pixels
from robot_description.model import CameraPoses

#: Texture resolution [m]: a 5 cm line spans 10 texels.
TEXEL_M = 0.005
GRASS_BGR = (40.0, 125.0, 45.0)
LINE_BGR = (225.0, 230.0, 230.0)
BACKGROUND_BGR = (120.0, 110.0, 105.0)  # above the horizon and off the carpet: a hall
#: A field image's exposure by default.
FIELD_EXPOSURE = Exposure(blur_sigma_px=0.6, noise_std=3.0)


@functools.lru_cache(maxsize=2)
def field_texture(field: FieldModel, texel: float = TEXEL_M, seed: int = 0) -> np.ndarray:
    """(R, C, 3) float32 BGR texture of the green carpet with its lines.

    Row 0 is the far end (+x), column 0 the left edge (+y), texel centres at
    ``(x_max - (r + 0.5) texel, y_max - (c + 0.5) texel)``.
    """
    x_max, y_max = field.extent
    rows, cols = int(math.ceil(2 * x_max / texel)), int(math.ceil(2 * y_max / texel))
    rng = np.random.default_rng(seed)
    image = np.empty((rows, cols, 3), np.float32)
    image[:] = GRASS_BGR
    # mowing stripes across the field, 0.5 m wide, and low-frequency patches
    x = x_max - (np.arange(rows) + 0.5) * texel
    stripes = np.where(np.floor(x / 0.5) % 2 == 0, 1.0, 0.88).astype(np.float32)
    image *= stripes[:, None, None]
    patches = cv2.resize(
        rng.normal(1.0, 0.06, (max(2, rows // 80), max(2, cols // 80))).astype(np.float32),
        (cols, rows),
        interpolation=cv2.INTER_CUBIC,
    )
    image *= patches[..., None]
    image += rng.normal(0.0, 12.0, (rows, cols, 1)).astype(np.float32)  # blades
    mask = np.zeros((rows, cols), np.uint8)
    scale = 1.0 / texel
    shift = 4  # sub-texel precision of cv2's drawing

    def texel_of(points: np.ndarray) -> np.ndarray:
        c = (y_max - points[..., 1]) * scale - 0.5
        r = (x_max - points[..., 0]) * scale - 0.5
        return np.round(np.stack([c, r], axis=-1) * (1 << shift)).astype(np.int32)

    thickness = max(1, int(round(field.line_width * scale)))
    for a, b in field.segments:
        p, q = texel_of(np.array([a, b]))
        cv2.line(mask, tuple(p), tuple(q), 255, thickness, cv2.LINE_AA, shift)
    for cx, cy, radius in field.circles:
        centre = texel_of(np.array([cx, cy]))
        cv2.circle(mask, tuple(centre), int(round(radius * scale * (1 << shift))), 255,
                   thickness, cv2.LINE_AA, shift)  # fmt: skip
    alpha = (mask.astype(np.float32) / 255.0)[..., None]
    lines = np.array(LINE_BGR, np.float32) + rng.normal(0.0, 6.0, (rows, cols, 1)).astype(
        np.float32
    )
    image = image * (1.0 - alpha) + lines * alpha
    np.clip(image, 0.0, 255.0, out=image)
    image.setflags(write=False)
    return image


def _cylinder(x: float, y: float, radius: float, height: float, n: int = 12) -> np.ndarray:
    angle = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    ring = np.column_stack([x + radius * np.cos(angle), y + radius * np.sin(angle)])
    return np.concatenate(
        [np.column_stack([ring, np.full(n, z)]) for z in np.linspace(0.0, height, 6)]
    )


def _box(x: float, y: float, yaw: float, size: tuple[float, float, float]) -> np.ndarray:
    dx, dy, dz = size[0] / 2, size[1] / 2, size[2]
    corners = np.array([[sx * dx, sy * dy] for sx in (-1, 1) for sy in (-1, 1)])
    c, s = math.cos(yaw), math.sin(yaw)
    corners = corners @ np.array([[c, s], [-s, c]]) + (x, y)
    return np.concatenate(
        [np.column_stack([corners, np.full(4, z)]) for z in np.linspace(0, dz, 4)]
    )


def _sphere(x: float, y: float, radius: float, n: int = 10) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(0, 2 * math.pi, n), np.linspace(0, math.pi, n))
    return np.column_stack(
        [
            x + radius * (np.cos(u) * np.sin(v)).ravel(),
            y + radius * (np.sin(u) * np.sin(v)).ravel(),
            radius + radius * np.cos(v).ravel(),
        ]
    )


def distractors(field: FieldModel, rng: np.random.Generator, near: tuple[float, float]) -> list:
    """The session's standing objects: (surface points (M, 3) [m], BGR colour, kind).

    A ball and another robot 1..3 m in front of ``near`` (the robot's feet),
    and the field's goal posts.
    """
    d = field.dimensions
    objects = []
    for post in field.posts:
        points = _cylinder(post[0], post[1], d["goal_post_diameter"] / 2, d["goal_height"])
        objects.append((points, LINE_BGR, "post"))
    bearing = rng.uniform(-0.8, 0.8)
    distance = rng.uniform(1.0, 2.0)
    ball = (near[0] + distance * math.cos(bearing), near[1] + distance * math.sin(bearing))
    objects.append((_sphere(*ball, 0.075), LINE_BGR, "ball"))
    bearing = rng.uniform(-0.8, 0.8)
    distance = rng.uniform(1.8, 3.0)
    other = (near[0] + distance * math.cos(bearing), near[1] + distance * math.sin(bearing))
    objects.append(
        (_box(*other, rng.uniform(0, math.pi), (0.2, 0.3, 0.6)), (40.0, 40.0, 45.0), "robot")
    )
    return objects


def render_field_frame(
    field: FieldModel,
    camera: CameraModel,
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    rng: np.random.Generator,
    exposure: Exposure = FIELD_EXPOSURE,
    *,
    objects: list | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 BGR image of ``field`` (and ``objects``, see :func:`distractors`)
    seen from the pose (``R_world_camera`` (3, 3) optical -> field, ``t_world_camera`` (3,) [m]).

    ``exposure``: supersampling, blur, noise, brightness (a gain), contrast (about
    mid-grey) and cast (a per-channel gain, B, G, R).
    """
    R = np.asarray(R_world_camera, dtype=float)
    t = np.asarray(t_world_camera, dtype=float).reshape(3)
    image = _ground_image(field, camera, R, t, exposure.supersample)
    if exposure.supersample > 1:
        image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    for points, colour, kind in objects or ():
        _draw_object(image, camera, R, t, points, colour, kind, rng)
    return expose(image, exposure, rng)


def _ground_image(
    field: FieldModel, camera: CameraModel, R: np.ndarray, t: np.ndarray, supersample: int
) -> np.ndarray:
    """(H*s, W*s, 3) float32 BGR of the ground along every sub-pixel's ray: the field's
    texture where the ray meets it, the hall beyond it and above the horizon."""
    texture = field_texture(field)
    x_max, y_max = field.extent
    rx, ry = ray_grid(camera, supersample)
    R32 = R.astype(np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        dz = R32[2, 0] * rx + R32[2, 1] * ry + R32[2, 2]
        scale = np.float32(-t[2]) / dz
        hit = scale > 0
        scale[~hit] = np.nan
        gx = np.float32(t[0]) + (R32[0, 0] * rx + R32[0, 1] * ry + R32[0, 2]) * scale
        gy = np.float32(t[1]) + (R32[1, 0] * rx + R32[1, 1] * ry + R32[1, 2]) * scale
        inv = np.float32(1.0 / TEXEL_M)
        map_col = (np.float32(y_max) - gy) * inv - np.float32(0.5)
        map_row = (np.float32(x_max) - gx) * inv - np.float32(0.5)
    map_col[~hit] = -1e6
    map_row[~hit] = -1e6
    return cv2.remap(
        texture, map_col, map_row, interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=BACKGROUND_BGR,
    )  # fmt: skip


def _draw_object(
    image: np.ndarray,
    camera: CameraModel,
    R: np.ndarray,
    t: np.ndarray,
    points: np.ndarray,
    colour: tuple[float, float, float],
    kind: str,
    rng: np.random.Generator,
) -> None:
    """Draw a standing object (surface ``points`` (M, 3) [m]) into ``image`` in place: its
    projected silhouette in a shade of ``colour``, a ball with black patches."""
    pixels, valid = ground_to_pixels(camera, R[None], t[None], points, np.zeros(len(points), int))
    if valid.sum() < 3:
        return
    hull = np.round(cv2.convexHull(pixels[valid].astype(np.float32)) * 16).astype(np.int32)
    shade = np.array(colour, np.float32) * np.float32(rng.uniform(0.85, 1.0))
    cv2.fillConvexPoly(image, hull, tuple(float(c) for c in shade), cv2.LINE_AA, 4)
    if kind == "ball":  # black patches
        centre = pixels[valid].mean(axis=0)
        size = float(np.ptp(pixels[valid][:, 0])) / 2
        for _ in range(3):
            spot = centre + rng.normal(0.0, size / 3, 2)
            cv2.circle(
                image,
                (int(spot[0]), int(spot[1])),
                max(1, int(size / 4)),
                (25.0, 25.0, 25.0),
                -1,
            )


def render_session(
    field: FieldModel,
    camera: CameraModel | Sequence[CameraModel],
    poses: CameraPoses,
    rng: np.random.Generator,
    *,
    near: tuple[float, float] | None = None,
) -> list[np.ndarray]:
    """One image per pose: the field with a ball, a robot and the goal posts, and an
    exposure (brightness 0.7..1.25, contrast 0.8..1.15, colour cast +-8 %) per frame.

    ``camera``: the intrinsics of every pose, or one per pose (several cameras
    seeing the same field and distractors)."""
    cameras = [camera] * len(poses.t_world_camera) if isinstance(camera, CameraModel) else camera
    if near is None:
        near = (float(poses.t_world_camera[0, 0]), float(poses.t_world_camera[0, 1]))
    objects = distractors(field, rng, near)
    images = []
    for f in range(len(poses.t_world_camera)):
        images.append(
            render_field_frame(
                field,
                cameras[f],
                poses.R_world_camera[f],
                poses.t_world_camera[f],
                rng,
                _frame_exposure(rng),
                objects=objects,
            )
        )
    return images


def _frame_exposure(rng: np.random.Generator) -> Exposure:
    """A frame's exposure drawn from ``rng``: blur 0.4..0.9 px, noise 1.5..4 grey levels,
    brightness 0.7..1.25, contrast 0.8..1.15, colour cast +-8 %."""
    return Exposure(
        blur_sigma_px=float(rng.uniform(0.4, 0.9)),
        noise_std=float(rng.uniform(1.5, 4.0)),
        brightness=float(rng.uniform(0.7, 1.25)),
        contrast=float(rng.uniform(0.8, 1.15)),
        cast=tuple(float(v) for v in rng.uniform(0.92, 1.08, 3)),
    )
