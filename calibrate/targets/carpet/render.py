"""Render the carpet as the robot's camera sees it, through the exact camera model.

For every output (super-)pixel: undistort (CameraModel.undistort) -> ray in
the camera frame -> ray in the world -> ground point (z = 0) -> bilinear lookup
in a high-resolution texture of the carpet (rasterised once per carpet with the
same geometry as the PDF). Supersampling anti-aliases; then Gaussian blur
(optics), brightness / contrast and sensor noise. Rays that do not hit the
ground in front of the camera (above the horizon) get ``background``.

The per-camera ray grid (:func:`calibrate.simulation.imaging.ray_grid`) is cached
(only the pose changes between frames); the exposure is
:func:`calibrate.simulation.imaging.expose`.
The ray-plane intersection is inline float32 arithmetic, about 4x faster than
``ipm.ground.rays_to_ground`` on 1.2 M rays; tests/calibrate/targets/carpet/test_render.py checks it
against ``ipm.ground.pixels_to_ground`` pixel by pixel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from calibrate.exceptions import RenderError
from calibrate.simulation.imaging import Exposure, expose, ray_grid
from calibrate.targets.carpet.layout import Carpet
from calibrate.targets.carpet.pdf import rasterize_carpet
from ipm.camera import CameraModel

WHITE = 235.0  # carpet [grey level]
BLACK = 22.0  # marker modules [grey level]
FLOOR = 110.0  # green-ish grey floor around the carpet, as grey [grey level]
BACKGROUND = 70.0  # above the horizon [grey level]
#: A carpet image's exposure by default.
CARPET_EXPOSURE = Exposure()


@functools.lru_cache(maxsize=4)
def carpet_texture(carpet: Carpet, texel: float) -> np.ndarray:
    """(R, C) float32 grey texture of ``carpet`` at ``texel`` [m]; see rasterize_carpet."""
    raster = rasterize_carpet(carpet, texel)
    texture = (BLACK + (WHITE - BLACK) * raster).astype(np.float32)
    texture.setflags(write=False)
    return texture


def default_texel(carpet: Carpet) -> float:
    """Texel [m]: 2 mm, or finer so the smallest module spans >= 6 texels."""
    if not carpet.markers:
        return 0.002
    module = float(carpet.sizes.min()) / (carpet.bits + 2)
    return min(0.002, module / 6.0)


def look_pose(
    height: float, pitch: float, yaw: float, x: float = 0.0, y: float = 0.0, roll: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(R_world_camera (3, 3), t_world_camera (3,)) of an optical camera at (x, y, height) [m].

    ``pitch`` [rad] tilts the optical axis down below the horizon, ``yaw`` [rad]
    turns it left of the world x axis, ``roll`` [rad] turns the image clockwise
    about the optical axis.
    """
    forward = np.array(
        [math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(forward, right)
    R_world_camera = np.column_stack([right, down, forward])
    c, s = math.cos(roll), math.sin(roll)
    R_camera_rolled = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R_world_camera @ R_camera_rolled, np.array([x, y, height], dtype=float)


@dataclass(frozen=True)
class CarpetScene:
    """What lies around the carpet and how finely it is drawn.

    ``background``: grey level above the horizon; ``floor``: the floor around the
    carpet; ``texel``: texture resolution [m] (None: ``default_texel(carpet)``).
    """

    background: float = BACKGROUND
    floor: float = FLOOR
    texel: float | None = None


def render_frame(
    carpet: Carpet,
    camera: CameraModel,
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    rng: np.random.Generator,
    exposure: Exposure = CARPET_EXPOSURE,
    scene: CarpetScene = CarpetScene(),
) -> np.ndarray:
    """(H, W) uint8 grey image of ``carpet`` seen by ``camera`` at the given pose.

    Args:
        R_world_camera: (3, 3) rotation, optical camera frame -> world.
        t_world_camera: (3,) camera centre in the world (carpet) frame [m], above the ground.
        rng: noise source.
        exposure: supersampling, blur, noise, brightness and contrast (a grey image has
            no colour cast).
        scene: the background, the floor and the texture resolution.
    """
    R, t = _checked_pose(R_world_camera, t_world_camera)
    supersample = exposure.supersample
    if not isinstance(supersample, int) or supersample < 1:
        raise RenderError(f"render_frame: supersample must be an integer >= 1, got {supersample}")
    if tuple(exposure.cast) != (1.0, 1.0, 1.0):
        raise RenderError(f"render_frame: a grey image has no colour cast, got {exposure.cast}")
    texel = default_texel(carpet) if scene.texel is None else float(scene.texel)
    if not (math.isfinite(texel) and texel > 0):
        raise RenderError(f"render_frame: texel must be positive [m], got {texel}")
    image = _ground_image(carpet, camera, R, t, supersample, texel, scene)
    if supersample > 1:
        image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return expose(image, exposure, rng)


def _checked_pose(
    R_world_camera: np.ndarray, t_world_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The pose as float arrays, refused unless a rotation and a centre above the ground."""
    R = np.asarray(R_world_camera, dtype=float)
    t = np.asarray(t_world_camera, dtype=float).reshape(-1)
    if R.shape != (3, 3) or t.shape != (3,) or not (np.isfinite(R).all() and np.isfinite(t).all()):
        raise RenderError(
            f"render_frame: expected finite R_world_camera (3, 3) and t_world_camera (3,), "
            f"got {R.shape} and {t.shape}"
        )
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise RenderError("render_frame: R_world_camera is not a rotation matrix")
    if t[2] <= 0:
        raise RenderError(f"render_frame: camera height {t[2]} m must be above the ground (> 0)")
    return R, t


def _ground_image(
    carpet: Carpet,
    camera: CameraModel,
    R: np.ndarray,
    t: np.ndarray,
    supersample: int,
    texel: float,
    scene: CarpetScene,
) -> np.ndarray:
    """(H*s, W*s) float32 grey levels of the ground along every sub-pixel's ray: the
    carpet's texture where the ray meets it, the floor around it, the background above
    the horizon."""
    texture = carpet_texture(carpet, texel)
    rx, ry = ray_grid(camera, supersample)

    # World ray d = R (rx, ry, 1); ground at c + s d with s = -c_z / d_z.
    R32 = R.astype(np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        dz = R32[2, 0] * rx + R32[2, 1] * ry + R32[2, 2]
        scale = np.float32(-t[2]) / dz
        hit = scale > 0  # False for NaN rays and rays at / above the horizon
        scale[~hit] = np.nan
        dx = R32[0, 0] * rx + R32[0, 1] * ry + R32[0, 2]
        dy = R32[1, 0] * rx + R32[1, 1] * ry + R32[1, 2]
        # Texture coordinates: column from the left edge (+y), row from the far edge (+x).
        inv = np.float32(1.0 / texel)
        dx *= scale
        dy *= scale
        map_col = np.float32((carpet.width / 2 - t[1]) / texel - 0.5) - dy * inv
        map_row = np.float32((carpet.depth - t[0]) / texel - 0.5) - dx * inv
    map_col[~hit] = -1e6
    map_row[~hit] = -1e6
    image = cv2.remap(
        texture,
        map_col,
        map_row,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=float(scene.floor),
    )
    image[~hit] = float(scene.background)
    return image
