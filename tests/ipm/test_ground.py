"""Tests of ipm.ground: batch pixel <-> ground mapping and its pose derivative."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ipm.camera import CameraModel
from ipm.exceptions import IpmInputError, RayMissesGroundError, UndistortionError
from ipm.ground import (
    ground_point_jacobian,
    ground_to_pixels,
    pixel_to_ground,
    pixels_to_ground,
    rays_to_ground,
)
from ipm.undistortion import CHUNK
from tests.conftest import opencv_undistort

K500 = [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0, 1.0]

CAMERAS = {
    "pinhole": CameraModel(640, 480, K500, "plumb_bob", [0.0] * 5),
    "barrel": CameraModel(
        640, 480, [600.0, 0, 320.0, 0, 600.0, 240.0, 0, 0, 1], "plumb_bob", [-0.3, 0, 0, 0, 0]
    ),
    "typical": CameraModel(640, 480, K500, "plumb_bob", [-0.3, 0.1, 1e-3, -5e-4, 0.0]),
    "fisheye": CameraModel(
        640,
        480,
        [280.0, 0, 320.0, 0, 282.0, 240.0, 0, 0, 1],
        "equidistant",
        [-0.01, 0.003, -2e-3, 4e-4],
    ),
}

# optical frame (z forward, x right, y down) of a level camera looking along world +x
R_WORLD_LEVEL_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def random_poses(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3, 3) R_world_camera, (n, 3) t_world_camera: 0.3-0.6 m high, 10-70 deg down."""
    yaw = rng.uniform(-np.pi, np.pi, n)
    pitch = np.radians(rng.uniform(10.0, 70.0, n))
    roll = np.radians(rng.uniform(-8.0, 8.0, n))
    R_world_body = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_matrix()
    t = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(0.3, 0.6, n)])
    return R_world_body @ R_WORLD_LEVEL_OPTICAL, t


def cv2_rays(camera: CameraModel, pixels: np.ndarray) -> np.ndarray:
    """(N, 3) camera rays (x, y, 1) of raw pixels, through OpenCV with tight criteria."""
    xy = opencv_undistort(camera, pixels)
    return np.column_stack([xy, np.ones(len(xy))])


def numpy_ground(
    R: np.ndarray, t: np.ndarray, rays: np.ndarray, idx: np.ndarray, h: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Reference intersection, one ray at a time."""
    points = np.full((len(rays), 3), np.nan)
    valid = np.zeros(len(rays), dtype=bool)
    for i, (ray, f) in enumerate(zip(rays, idx, strict=True)):
        d = R[f] @ ray
        if d[2] != 0.0:
            s = (h - t[f][2]) / d[2]
            if s > 0.0:
                points[i] = t[f] + s * d
                valid[i] = True
    return points, valid


def cv2_project_world(
    camera: CameraModel, R: np.ndarray, t: np.ndarray, points: np.ndarray, idx: np.ndarray
) -> np.ndarray:
    out = np.full((len(points), 2), np.nan)
    for f in np.unique(idx):
        sel = idx == f
        rvec, _ = cv2.Rodrigues(R[f].T)
        tvec = -R[f].T @ t[f]
        if camera.distortion_model == "equidistant":
            px, _ = cv2.fisheye.projectPoints(
                points[sel].reshape(-1, 1, 3), rvec, tvec, camera.camera_matrix, camera.distortion
            )
        else:
            px, _ = cv2.projectPoints(
                points[sel], rvec, tvec, camera.camera_matrix, camera.distortion
            )
        out[sel] = px.reshape(-1, 2)
    return out


def ground_points_in_view(
    camera: CameraModel, R: np.ndarray, t: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Up to n ground points (and their pose index) seen in the image within 6 m."""
    idx = rng.integers(0, len(R), n)
    pixels = np.column_stack([rng.uniform(1, camera.width - 2, n), rng.uniform(1, 478, n)])
    points, valid = numpy_ground(R, t, cv2_rays(camera, pixels), idx)
    near = valid & (np.linalg.norm(points[:, :2] - t[idx, :2], axis=1) < 6.0)
    return points[near], idx[near]


@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(list(CAMERAS)),
    n_poses=st.integers(1, 6),
    n=st.integers(0, 60),
    seed=st.integers(0, 2**32 - 1),
)
def test_round_trips(name: str, n_poses: int, n: int, seed: int) -> None:
    camera = CAMERAS[name]
    rng = np.random.default_rng(seed)
    R, t = random_poses(n_poses, rng)
    # ground -> pixel -> ground within 1e-6 m
    points, idx = ground_points_in_view(camera, R, t, n, rng)
    pixels, ok = ground_to_pixels(camera, R, t, points, idx)
    assert ok.all()
    back, valid = pixels_to_ground(camera, R, t, pixels, idx)
    assert valid.all() and back.shape == points.shape
    np.testing.assert_allclose(back, points, rtol=0, atol=1e-6)
    assert (back[:, 2] == 0.0).all()
    # pixel -> ground -> pixel within 1e-4 px, wherever the ray hits the ground
    pixels = np.column_stack([rng.uniform(-0.5, 639.5, n), rng.uniform(-0.5, 479.5, n)])
    idx = rng.integers(0, n_poses, n)
    ground, valid = pixels_to_ground(camera, R, t, pixels, idx)
    again, ok = ground_to_pixels(camera, R, t, ground[valid], idx[valid])
    assert ok.all()
    np.testing.assert_allclose(again, pixels[valid], rtol=0, atol=1e-4)
    assert np.isnan(ground[~valid]).all()


@pytest.mark.parametrize("name", list(CAMERAS))
def test_equals_independent_opencv_chain(name: str) -> None:
    camera = CAMERAS[name]
    rng = np.random.default_rng(5)
    R, t = random_poses(8, rng)
    n = 3000
    pixels = np.column_stack([rng.uniform(-0.5, 639.5, n), rng.uniform(-0.5, 479.5, n)])
    idx = rng.integers(0, 8, n)
    ours, valid = pixels_to_ground(camera, R, t, pixels, idx)
    ref, ref_valid = numpy_ground(R, t, cv2_rays(camera, pixels), idx)
    np.testing.assert_array_equal(valid, ref_valid)
    assert 0.3 < valid.mean() < 1.0  # some rays above the horizon, most on the ground
    # compare ray directions (far points near the horizon magnify any difference)
    ray_ours = ours[valid] - t[idx[valid]]
    ray_ref = ref[valid] - t[idx[valid]]
    sin = np.linalg.norm(np.cross(ray_ours, ray_ref), axis=1)
    angle = np.arctan2(sin, np.sum(ray_ours * ray_ref, axis=1))
    assert angle.max() < 1e-8  # [rad]
    near = np.linalg.norm(ray_ref[:, :2], axis=1) < 5.0
    np.testing.assert_allclose(ours[valid][near], ref[valid][near], rtol=0, atol=1e-7)
    # world -> pixels against cv2.projectPoints
    pix, ok = ground_to_pixels(camera, R, t, ref[valid], idx[valid])
    assert ok.all()
    np.testing.assert_allclose(
        pix, cv2_project_world(camera, R, t, ref[valid], idx[valid]), rtol=1e-9, atol=1e-7
    )


def test_misses_are_nan_with_mask_and_single_point_raises() -> None:
    camera = CAMERAS["typical"]
    pitch = np.radians(10.0)  # the horizon is in the upper image
    R = Rotation.from_euler("Y", pitch).as_matrix() @ R_WORLD_LEVEL_OPTICAL
    t = np.array([0.0, 0.0, 0.5])
    pixels = np.array([[320.0, 5.0], [320.0, 470.0], [10.0, 0.0], [np.nan, 100.0]])
    points, valid = pixels_to_ground(camera, R[None], t[None], pixels, [0, 0, 0, 0])
    assert valid.tolist() == [False, True, False, False]
    assert np.isnan(points[~valid]).all() and np.isfinite(points[valid]).all()
    with pytest.raises(RayMissesGroundError, match=r"pixel \(320.000, 5.000\).*z = 0.0000 m"):
        pixel_to_ground(camera, R, t, [320.0, 5.0])
    with pytest.raises(RayMissesGroundError, match=r"z = 0.1000 m"):
        pixel_to_ground(camera, R, t, [320.0, 5.0], height=0.1)
    p = pixel_to_ground(camera, R, t, [320.0, 470.0])
    np.testing.assert_allclose(p, points[1], rtol=0, atol=1e-12)
    with pytest.raises(UndistortionError):
        pixel_to_ground(camera, R, t, [np.inf, 1.0])


def test_behind_camera_and_horizon_edge_cases() -> None:
    R = R_WORLD_LEVEL_OPTICAL[None]  # level camera looking along +x
    t = np.array([[0.0, 0.0, 0.5]])
    rays = np.array(
        [
            [0.0, 0.0, 1.0],  # exactly horizontal: d_z == 0
            [0.0, 1e-12, 1.0],  # a hair below the horizon: far but valid
            [0.0, -1e-12, 1.0],  # a hair above: misses
            [0.0, 0.5, 1.0],  # down
            [0.0, 0.5, -1.0],  # out of the back of the camera: geometry only, hits behind
            [np.nan, 0.0, 1.0],
        ]
    )
    points, valid = rays_to_ground(R, t, rays, np.zeros(6, dtype=int))
    assert valid.tolist() == [False, True, False, True, True, False]
    np.testing.assert_allclose(points[1], [0.5e12, 0.0, 0.0], rtol=1e-9)
    np.testing.assert_allclose(points[3], [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(points[4], [-1.0, 0.0, 0.0], atol=1e-15)
    # a world point behind the camera does not project
    pix, ok = ground_to_pixels(
        CAMERAS["typical"], R, t, np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), [0, 0]
    )
    assert ok.tolist() == [False, True] and np.isnan(pix[0]).all()
    # camera exactly at the plane height, or below it looking down: no hit
    _, valid = rays_to_ground(R, t, rays[3:4], [0], height=0.5)
    assert not valid[0]
    _, valid = rays_to_ground(R, t, rays[3:4], [0], height=0.8)
    assert not valid[0]
    # below the plane looking up hits it from below
    p, valid = rays_to_ground(R, t, np.array([[0.0, -0.5, 1.0]]), [0], height=0.8)
    assert valid[0] and p[0, 2] == 0.8
    np.testing.assert_allclose(p[0], [0.6, 0.0, 0.8], atol=1e-15)


def test_straight_down_principal_point_and_near_identity_distortion() -> None:
    R_down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # z_cam = -z_world
    t = np.array([0.3, -0.2, 0.45])
    pinhole = CAMERAS["pinhole"]
    tiny = CameraModel(640, 480, K500, "plumb_bob", [1e-9, -1e-9, 1e-10, 1e-10, 1e-9])
    p = pixel_to_ground(pinhole, R_down, t, [319.5, 239.5])
    np.testing.assert_allclose(p, [0.3, -0.2, 0.0], rtol=0, atol=1e-15)
    rng = np.random.default_rng(2)
    pixels = np.column_stack([rng.uniform(-0.5, 639.5, 500), rng.uniform(-0.5, 479.5, 500)])
    a, va = pixels_to_ground(pinhole, R_down, t, pixels, np.zeros(500, dtype=int))
    b, vb = pixels_to_ground(tiny, R_down, t, pixels, np.zeros(500, dtype=int))
    assert va.all() and vb.all()
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-8)
    # pinhole straight down: the ground point is a scaled pixel offset
    expected_x = 0.3 - 0.45 * (pixels[:, 1] - 239.5) / 505.0
    expected_y = -0.2 - 0.45 * (pixels[:, 0] - 319.5) / 500.0
    np.testing.assert_allclose(a[:, 0], expected_x, atol=1e-14)
    np.testing.assert_allclose(a[:, 1], expected_y, atol=1e-14)


def test_height_per_point_and_single_pose_shapes() -> None:
    camera = CAMERAS["typical"]
    rng = np.random.default_rng(4)
    R, t = random_poses(3, rng)
    pixels = np.column_stack([rng.uniform(0, 639, 200), rng.uniform(240, 479, 200)])
    idx = rng.integers(0, 3, 200)
    heights = rng.uniform(0.0, 0.2, 200)
    points, valid = pixels_to_ground(camera, R, t, pixels, idx, heights)
    assert valid.any()
    np.testing.assert_array_equal(points[valid, 2], heights[valid])
    for i in np.flatnonzero(valid)[:10]:
        single = pixel_to_ground(camera, R[idx[i]], t[idx[i]], pixels[i], float(heights[i]))
        np.testing.assert_allclose(points[i], single, rtol=1e-12, atol=1e-12)
        same, _ = pixels_to_ground(camera, R[idx[i]], t[idx[i]], pixels[i : i + 1], [0], heights[i])
        np.testing.assert_array_equal(same[0], points[i])


def test_batches_across_chunks_equal_rays_to_ground() -> None:
    camera = CAMERAS["barrel"]
    rng = np.random.default_rng(9)
    R, t = random_poses(50, rng)
    n = 2 * CHUNK + 5
    pixels = np.column_stack([rng.uniform(-0.5, 639.5, n), rng.uniform(-0.5, 479.5, n)])
    idx = rng.integers(0, 50, n)
    R.setflags(write=False)
    pixels.setflags(write=False)
    before = pixels.copy()
    points, valid = pixels_to_ground(camera, R, t, pixels, idx)
    np.testing.assert_array_equal(pixels, before)
    rays = np.column_stack([camera.undistort(pixels), np.ones(n)])
    ref, ref_valid = rays_to_ground(R, t, rays, idx)
    np.testing.assert_array_equal(valid, ref_valid)
    np.testing.assert_allclose(points[valid], ref[valid], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("height", [0.0, 0.11])
def test_ground_point_jacobian_matches_central_differences(height: float) -> None:
    camera = CAMERAS["typical"]
    rng = np.random.default_rng(8)
    R, t = random_poses(4, rng)
    n = 80
    pixels = np.column_stack([rng.uniform(0, 639, n), rng.uniform(0, 479, n)])
    idx = rng.integers(0, 4, n)
    rays = np.column_stack([camera.undistort(pixels), np.ones(n)])
    points, jac, valid = ground_point_jacobian(R, t, rays, idx, height)
    ref, ref_valid = rays_to_ground(R, t, rays, idx, height)
    np.testing.assert_array_equal(valid, ref_valid)
    np.testing.assert_allclose(points[valid], ref[valid], rtol=0, atol=1e-12)
    assert jac.shape == (n, 3, 6) and np.isnan(jac[~valid]).all()
    near = valid & (np.linalg.norm(points[:, :2] - t[idx, :2], axis=1) < 8.0)
    assert near.sum() > 20
    eps = 1e-6
    for k in range(6):
        delta = np.zeros(6)
        delta[k] = eps
        moved = []
        for sign in (1.0, -1.0):
            step = Rotation.from_rotvec(sign * delta[:3]).as_matrix()
            p, _ = rays_to_ground(step @ R, t + sign * delta[3:], rays, idx, height)
            moved.append(p)
        numeric = (moved[0] - moved[1]) / (2 * eps)
        np.testing.assert_allclose(jac[near, :, k], numeric[near], rtol=1e-5, atol=1e-6)
    # the z row is zero: points stay on the plane
    np.testing.assert_allclose(jac[valid, 2, :], 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda R, t, r: rays_to_ground(R[:, :2], t, r, [0, 0]), r"R_world_camera: expected"),
        (lambda R, t, r: rays_to_ground(R, t[:, :2], r, [0, 0]), r"t_world_camera: expected"),
        (lambda R, t, r: rays_to_ground(R, t, r[:, :2], [0, 0]), r"rays_camera: expected"),
        (lambda R, t, r: rays_to_ground(R, t, r, [0, 2]), r"pose_index\[1\] = 2 is out of range"),
        (lambda R, t, r: rays_to_ground(R, t, r, [0, -1]), r"pose_index\[1\] = -1"),
        (lambda R, t, r: rays_to_ground(R, t, r, [0.0, 1.0]), r"pose_index: expected integers"),
        (lambda R, t, r: rays_to_ground(R, t, r, [0]), r"pose_index: expected shape \(2,\)"),
        (lambda R, t, r: rays_to_ground(R, t, r, [0, 1], [0.0]), r"height: expected a float or"),
        (lambda R, t, r: rays_to_ground(R, t, r, [0, 1], np.nan), r"height: non-finite"),
        (lambda R, t, r: rays_to_ground(2 * R, t, r, [0, 1]), r"R_world_camera\[0\]: not a rot"),
        (lambda R, t, r: rays_to_ground(R, t * np.nan, r, [0, 1]), r"t_world_camera\[0\]: non-f"),
        (
            lambda R, t, r: pixels_to_ground(CAMERAS["pinhole"], R, t, r, [0, 1]),
            r"pixels: expected shape \(N, 2\)",
        ),
        (
            lambda R, t, r: pixel_to_ground(CAMERAS["pinhole"], R, t[0], [1.0, 2.0]),
            r"R_world_camera: expected shape \(3, 3\)",
        ),
        (
            lambda R, t, r: pixel_to_ground(CAMERAS["pinhole"], R[0], t[0], [1.0]),
            r"pixel: expected shape \(2,\)",
        ),
        (
            lambda R, t, r: ground_to_pixels(CAMERAS["pinhole"], R, t, r, [0, 5]),
            r"pose_index\[1\] = 5",
        ),
    ],
)
def test_input_errors(call, message: str) -> None:
    R, t = random_poses(2, np.random.default_rng(0))
    rays = np.array([[0.0, 0.2, 1.0], [0.1, 0.3, 1.0]])
    with pytest.raises(IpmInputError, match=message):
        call(R, t, rays)


def test_empty_batches() -> None:
    R, t = random_poses(2, np.random.default_rng(1))
    camera = CAMERAS["fisheye"]
    points, valid = pixels_to_ground(camera, R, t, np.zeros((0, 2)), [])
    assert points.shape == (0, 3) and valid.shape == (0,)
    pixels, ok = ground_to_pixels(camera, R, t, np.zeros((0, 3)), [])
    assert pixels.shape == (0, 2) and ok.shape == (0,)
    _, jac, _ = ground_point_jacobian(R, t, np.zeros((0, 3)), [])
    assert jac.shape == (0, 3, 6)
