"""Tests of ipm.camera: projection and its Jacobian, input checks, the dataclass, mappings."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ipm.camera import CameraModel
from ipm.exceptions import CameraModelError, IpmInputError, UndistortionError
from robot_description.plumbing.errors import IpmcalError
from tests.conftest import opencv_undistort
from tests.ipm.cameras import CAMERAS, K500


def cv2_project(camera: CameraModel, points: np.ndarray) -> np.ndarray:
    zero = np.zeros(3)
    if camera.distortion_model == "equidistant":
        out, _ = cv2.fisheye.projectPoints(
            points.reshape(-1, 1, 3), zero, zero, camera.camera_matrix, camera.distortion
        )
    else:
        out, _ = cv2.projectPoints(points, zero, zero, camera.camera_matrix, camera.distortion)
    return out.reshape(-1, 2)


def points_in_view(camera: CameraModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) camera-frame points whose rays pass through the image (plus some margin)."""
    pixels = np.column_stack(
        [rng.uniform(-20, camera.width + 20, n), rng.uniform(-20, camera.height + 20, n)]
    )
    rays = opencv_undistort(camera, pixels)
    depth = rng.uniform(0.05, 30.0, n)
    return np.column_stack([rays * depth[:, None], depth])


# -- projection ------------------------------------------------------------------


@pytest.mark.parametrize("name", list(CAMERAS))
@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 60), seed=st.integers(0, 2**32 - 1))
def test_project_equals_opencv(name: str, n: int, seed: int) -> None:
    camera = CAMERAS[name]
    rng = np.random.default_rng(seed)
    points = points_in_view(camera, n, rng)
    pixels, valid = camera.project(points)
    assert pixels.shape == (n, 2) and valid.shape == (n,)
    assert valid.all()
    if n:
        ref = cv2_project(camera, points)
        np.testing.assert_allclose(pixels, ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(camera.distort(points[:, :2] / points[:, 2:]), pixels)


@pytest.mark.parametrize("name", ["typical", "fisheye"])
def test_project_marks_points_behind_the_camera(name: str) -> None:
    camera = CAMERAS[name]
    points = np.array(
        [[0.1, 0.2, 1.0], [0.1, 0.2, 0.0], [0.1, 0.2, -1.0], [np.nan, 0.0, 1.0], [0, 0, 1e-9]]
    )
    pixels, valid = camera.project(points)
    assert valid.tolist() == [True, False, False, False, True]
    assert np.isnan(pixels[~valid]).all()
    assert np.isfinite(pixels[valid]).all()


@pytest.mark.parametrize("name", list(CAMERAS))
def test_project_jacobian_matches_central_differences(name: str) -> None:
    camera = CAMERAS[name]
    rng = np.random.default_rng(3)
    points = points_in_view(camera, 40, rng)
    # near the optical axis (the fisheye series branch) and exactly on it
    points = np.vstack([points, [[1e-5, -2e-5, 1.0], [0.0, 0.0, 2.0], [3e-4, 4e-4, 0.5]]])
    jac = camera.project_jacobian(points)
    assert jac.shape == (points.shape[0], 2, 3)
    eps = 1e-6
    for k in range(3):
        dp = np.zeros(3)
        dp[k] = eps * points[:, 2].mean()
        plus, _ = camera.project(points + dp)
        minus, _ = camera.project(points - dp)
        numeric = (plus - minus) / (2 * dp[k])
        np.testing.assert_allclose(jac[:, :, k], numeric, rtol=1e-6, atol=1e-4)


def test_project_jacobian_is_nan_where_invalid() -> None:
    jac = CAMERAS["typical"].project_jacobian(np.array([[0.0, 0.0, -1.0], [0.1, 0.0, 1.0]]))
    assert np.isnan(jac[0]).all() and np.isfinite(jac[1]).all()


def test_in_valid_domain_and_in_image() -> None:
    camera = CAMERAS["barrel"]
    inside = camera.in_valid_domain(np.array([[0.0, 0.0], [0.7, 0.7], [1.2, 0.0]]))
    assert inside.tolist() == [True, True, False]
    assert camera.in_image(np.array([[-0.5, -0.5], [639.4, 479.4], [639.5, 0.0]])).tolist() == [
        True,
        True,
        False,
    ]


def test_undistort_pixel_rejects_non_finite_and_bad_shape() -> None:
    camera = CAMERAS["typical"]
    with pytest.raises(UndistortionError, match="not finite"):
        camera.undistort_pixel([np.nan, 3.0])
    with pytest.raises(IpmInputError, match=r"shape \(2,\)"):
        camera.undistort_pixel([1.0, 2.0, 3.0])
    with pytest.raises(IpmInputError, match=r"pixels: expected shape \(N, 2\)"):
        camera.undistort(np.zeros((3, 3)))
    with pytest.raises(IpmInputError, match=r"points_camera: expected shape \(N, 3\)"):
        camera.project(np.zeros(3))


# -- the dataclass ---------------------------------------------------------------


def test_camera_is_frozen_and_owns_its_arrays() -> None:
    k = np.array(K500, dtype=float).reshape(3, 3)
    d = np.array([-0.3, 0.1, 0.0, 0.0, 0.0])
    camera = CameraModel(640, 480, k, "plumb_bob", d)
    k[0, 0] = 1.0
    d[0] = 0.0
    assert camera.fx == 500.0 and camera.distortion[0] == -0.3
    with pytest.raises(dataclasses.FrozenInstanceError):
        camera.width = 10  # type: ignore[misc]
    with pytest.raises(ValueError):
        camera.camera_matrix[0, 0] = 2.0
    same = CameraModel(640, 480, K500, "radtan", [-0.3, 0.1, 0.0, 0.0, 0.0])
    assert same == camera and hash(same) == hash(camera)
    assert same.distortion_model == "plumb_bob"
    assert dataclasses.replace(camera, width=800) != camera


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"width": 0}, r"CameraModel.width: must be positive"),
        ({"height": 480.5}, r"CameraModel.height: expected a positive integer"),
        ({"camera_matrix": K500[:8]}, r"camera_matrix: expected 9 numbers .* got 8"),
        ({"camera_matrix": [0.0] + K500[1:]}, r"focal lengths must be positive"),
        ({"camera_matrix": [500.0, 1.0] + K500[2:]}, r"skew"),
        ({"camera_matrix": K500[:8] + [2.0]}, r"expected \[\[fx, 0, cx\]"),
        ({"camera_matrix": [np.inf] + K500[1:]}, r"camera_matrix: non-finite"),
        ({"distortion_model": "kannala"}, r"unknown distortion model 'kannala'; valid: .*fisheye"),
        ({"distortion": [0.1, 0.2, 0.3]}, r"CameraModel.distortion: plumb_bob takes 0 or 4 or 5"),
        ({"distortion_model": "fisheye"}, r"equidistant takes 4 coefficients .* got 5"),
        ({"distortion": [0.1, np.nan, 0, 0, 0]}, r"CameraModel.distortion: non-finite"),
    ],
)
def test_constructor_validates(kwargs: dict, message: str) -> None:
    fields = {
        "width": 640,
        "height": 480,
        "camera_matrix": K500,
        "distortion_model": "plumb_bob",
        "distortion": [0.0] * 5,
    }
    fields.update(kwargs)
    with pytest.raises(CameraModelError, match=message) as info:
        CameraModel(**fields)
    assert isinstance(info.value, IpmcalError)


# -- mappings and files ----------------------------------------------------------

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(
    size=st.tuples(st.integers(1, 5000), st.integers(1, 5000)),
    f=st.tuples(st.floats(1e-3, 1e5), st.floats(1e-3, 1e5)),
    c=st.tuples(finite, finite),
    model=st.sampled_from(["plumb_bob", "equidistant"]),
    coeffs=st.lists(finite, min_size=8, max_size=8),
    count=st.sampled_from([0, 4, 5, 8]),
)
def test_mapping_round_trip_is_exact(size, f, c, model, coeffs, count) -> None:
    count = 4 if model == "equidistant" else count
    k = [f[0], 0.0, c[0], 0.0, f[1], c[1], 0.0, 0.0, 1.0]
    camera = CameraModel(size[0], size[1], k, model, coeffs[:count])
    mapping = camera.to_mapping()
    assert all(
        type(v) is float for v in mapping["camera_matrix"] + mapping["distortion_coefficients"]
    )
    assert CameraModel.from_mapping(mapping) == camera
    assert CameraModel.from_mapping(yaml.safe_load(yaml.safe_dump(mapping))) == camera


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"camera_matrix": None}, r"cam.yaml: camera: missing key 'camera_matrix'"),
        ({"camera_matrix": [1.0] * 8}, r"cam.yaml: camera: camera_matrix: expected 9 numbers"),
        ({"camera_matrix": "fx fy"}, r"camera_matrix: expected a list of numbers"),
        ({"width": -3}, r"cam.yaml: camera: width: must be positive"),
        ({"height": True}, r"height: expected a positive integer"),
        ({"distortion_model": "brown"}, r"distortion_model: unknown distortion model 'brown'"),
        ({"distortion_coefficients": [0.1, "x", 0, 0]}, r"distortion_coefficients: expected num"),
    ],
)
def test_from_mapping_errors_name_source_and_key(change: dict, message: str) -> None:
    mapping = CAMERAS["typical"].to_mapping()
    for key, value in change.items():
        if value is None:
            del mapping[key]
        else:
            mapping[key] = value
    with pytest.raises(CameraModelError, match=message):
        CameraModel.from_mapping(mapping, source="cam.yaml: camera")


def test_from_mapping_accepts_nested_matrix_and_extra_keys() -> None:
    mapping = CAMERAS["fisheye"].to_mapping()
    mapping["camera_matrix"] = np.reshape(mapping["camera_matrix"], (3, 3)).tolist()
    mapping["comment"] = "extra keys are allowed"
    assert CameraModel.from_mapping(mapping) == CAMERAS["fisheye"]
