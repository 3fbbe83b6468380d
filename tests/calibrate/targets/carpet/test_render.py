"""The renderer against independent references: a homography warp, ipm.ground, the sky."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from calibrate.exceptions import RenderError
from calibrate.simulation.imaging import Exposure
from calibrate.targets.carpet.layout import default_carpet
from calibrate.targets.carpet.render import (
    FLOOR,
    CarpetScene,
    carpet_texture,
    default_texel,
    look_pose,
    render_frame,
)
from ipm.camera import CameraModel
from ipm.ground import pixels_to_ground

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
DISTORTED = CameraModel(640, 480, K, "plumb_bob", np.array([-0.25, 0.07, 0.0005, -0.0005, -0.01]))
PINHOLE = CameraModel(640, 480, K, "plumb_bob", np.zeros(5))
CLEAN = Exposure(supersample=1, blur_sigma_px=0.0, noise_std=0.0)


def texture_to_world(carpet, texel: float) -> np.ndarray:
    """3x3 map from texture (column, row, 1) to world (x, y, 1) (rasterize_carpet's layout)."""
    return np.array(
        [
            [0.0, -texel, carpet.depth - 0.5 * texel],
            [-texel, 0.0, carpet.width / 2 - 0.5 * texel],
            [0.0, 0.0, 1.0],
        ]
    )


def test_pinhole_render_equals_a_homography_warp_of_the_texture() -> None:
    carpet = default_carpet()
    texel = default_texel(carpet)
    R_world_camera, t_world_camera = look_pose(0.45, math.radians(40), math.radians(15))
    image = render_frame(
        carpet, PINHOLE, R_world_camera, t_world_camera, np.random.default_rng(0), CLEAN
    )
    # Ground plane (x, y, 1) -> camera: R^T (p - t) with p = (x, y, 0).
    R_camera_world = R_world_camera.T
    plane = np.column_stack(
        [R_camera_world[:, 0], R_camera_world[:, 1], -R_camera_world @ t_world_camera]
    )
    H = K @ plane @ texture_to_world(carpet, texel)
    reference = cv2.warpPerspective(
        carpet_texture(carpet, texel),
        H,
        (640, 480),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=FLOOR,
    )
    difference = np.abs(image.astype(float) - np.clip(reference, 0, 255))
    assert difference.mean() < 0.05
    assert np.percentile(difference, 99.9) <= 1.0  # rounding, bilinear at texel edges


def test_distorted_render_matches_ipm_ground_per_pixel() -> None:
    carpet = default_carpet()
    texel = default_texel(carpet)
    R_world_camera, t_world_camera = look_pose(0.47, math.radians(35), math.radians(-30))
    image = render_frame(
        carpet, DISTORTED, R_world_camera, t_world_camera, np.random.default_rng(0), CLEAN
    )
    rng = np.random.default_rng(5)
    pixels = np.column_stack([rng.integers(0, 640, 4000), rng.integers(0, 480, 4000)]).astype(float)
    points, valid = pixels_to_ground(
        DISTORTED, R_world_camera[None], t_world_camera[None], pixels, np.zeros(4000, dtype=int)
    )
    assert valid.all()
    column = (carpet.width / 2 - points[:, 1]) / texel - 0.5
    row = (carpet.depth - points[:, 0]) / texel - 0.5
    expected = map_coordinates(
        carpet_texture(carpet, texel).astype(float), [row, column], order=1, cval=FLOOR
    )
    got = image[pixels[:, 1].astype(int), pixels[:, 0].astype(int)].astype(float)
    # Bilinear texture look-up at the float32 ground point: rounding, and a
    # steep texel edge may fall a hair either way.
    close = np.abs(got - np.round(expected)) <= 1.0
    assert close.mean() > 0.995


def test_sky_floor_and_carpet_levels() -> None:
    carpet = default_carpet()
    R_world_camera, t_world_camera = look_pose(0.45, math.radians(3), 0.0)
    image = render_frame(
        carpet,
        PINHOLE,
        R_world_camera,
        t_world_camera,
        np.random.default_rng(0),
        CLEAN,
        CarpetScene(background=17.0),
    )
    # The horizon is 500 tan(3 deg) = 26 px above the centre row.
    horizon = 240 - 500 * math.tan(math.radians(3))
    assert (image[: int(horizon) - 1] == 17).all()
    assert (image[int(horizon) + 2 :] != 17).all()
    # Straight ahead, just below the horizon: far beyond the carpet, floor.
    assert image[int(horizon) + 4, 320] == round(FLOOR)


def test_supersampling_blur_noise_and_brightness() -> None:
    carpet = default_carpet()
    pose = look_pose(0.45, math.radians(45), 0.0)
    base = render_frame(carpet, DISTORTED, *pose, np.random.default_rng(1), Exposure(noise_std=0.0))
    same = render_frame(carpet, DISTORTED, *pose, np.random.default_rng(1), Exposure(noise_std=0.0))
    np.testing.assert_array_equal(base, same)
    noisy_a = render_frame(
        carpet, DISTORTED, *pose, np.random.default_rng(2), Exposure(noise_std=4.0)
    )
    noisy_b = render_frame(
        carpet, DISTORTED, *pose, np.random.default_rng(3), Exposure(noise_std=4.0)
    )
    difference = noisy_a.astype(float) - noisy_b.astype(float)
    assert difference.std() == pytest.approx(4.0 * math.sqrt(2), rel=0.1)
    dark = render_frame(
        carpet, DISTORTED, *pose, np.random.default_rng(1), Exposure(noise_std=0.0, brightness=0.5)
    )
    bright = base > 200
    assert np.abs(dark[bright] - base[bright] * 0.5).max() <= 1.0
    flat = render_frame(
        carpet, DISTORTED, *pose, np.random.default_rng(1), Exposure(noise_std=0.0, contrast=0.0)
    )
    assert (flat == 128).all()
    sharp = render_frame(
        carpet, DISTORTED, *pose, np.random.default_rng(1), Exposure(noise_std=0, blur_sigma_px=0)
    )
    blurred = render_frame(
        carpet, DISTORTED, *pose, np.random.default_rng(1), Exposure(noise_std=0, blur_sigma_px=2)
    )
    assert (
        np.abs(np.diff(blurred.astype(float), axis=1)).mean()
        < np.abs(np.diff(sharp.astype(float), axis=1)).mean()
    )


def test_look_pose_is_a_proper_optical_frame() -> None:
    R_world_camera, t_world_camera = look_pose(0.45, math.radians(30), math.radians(20), roll=0.1)
    np.testing.assert_allclose(R_world_camera.T @ R_world_camera, np.eye(3), atol=1e-12)
    assert np.linalg.det(R_world_camera) == pytest.approx(1.0)
    optical_axis = R_world_camera[:, 2]
    assert math.degrees(math.asin(-optical_axis[2])) == pytest.approx(30.0)
    assert math.degrees(math.atan2(optical_axis[1], optical_axis[0])) == pytest.approx(20.0)
    assert t_world_camera.tolist() == [0.0, 0.0, 0.45]


@pytest.mark.parametrize(
    ("R", "t", "kwargs", "message"),
    [
        (np.eye(3) * 2, [0, 0, 0.45], {}, "not a rotation"),
        (np.eye(3), [0, 0, -0.1], {}, "must be above the ground"),
        (np.eye(3), [0, 0, 0.45], {"supersample": 0}, "supersample must be an integer >= 1"),
        (np.eye(3), [0, 0, 0.45], {"texel": -1.0}, "texel must be positive"),
        (np.eye(3), [0, 0, 0.45], {"cast": (1.0, 0.9, 1.0)}, "a grey image has no colour cast"),
        (np.eye(2), [0, 0, 0.45], {}, r"expected finite R_world_camera \(3, 3\)"),
    ],
)
def test_bad_parameters(R, t, kwargs: dict, message: str) -> None:
    exposure = Exposure(**{k: v for k, v in kwargs.items() if k in Exposure.__dataclass_fields__})
    scene = CarpetScene(
        **{k: v for k, v in kwargs.items() if k not in Exposure.__dataclass_fields__}
    )
    with pytest.raises(RenderError, match=message):
        rotation, position = np.array(R, float), np.array(t, float)
        render_frame(
            default_carpet(), PINHOLE, rotation, position, np.random.default_rng(0), exposure, scene
        )
