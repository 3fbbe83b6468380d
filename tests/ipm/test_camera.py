"""Tests of ipm.camera: projection, distortion, undistortion and loading."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ipm.camera import _CHUNK, TABLE_MARGIN_PX, CameraModel
from ipm.exceptions import CameraModelError, IpmInputError, UndistortionError
from robot_description.plumbing.errors import IpmcalError
from tests.conftest import opencv_undistort

K600 = [600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0]
K500 = [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0, 1.0]

# module level: each camera builds its undistortion table once for all tests
CAMERAS = {
    "pinhole": CameraModel(640, 480, K500, "plumb_bob", []),
    "barrel": CameraModel(640, 480, K600, "plumb_bob", [-0.3, 0.0, 0.0, 0.0, 0.0]),
    "typical": CameraModel(640, 480, K500, "plumb_bob", [-0.3, 0.1, 1e-3, -5e-4, 0.0]),
    "four": CameraModel(640, 480, K500, "radtan", [0.12, -0.05, -2e-3, 1e-3]),
    "rational": CameraModel(
        640, 480, K500, "rational_polynomial", [-0.3, 0.08, 1e-3, 0.0, -0.01, 0.01, 0.0, 0.0]
    ),
    "fisheye": CameraModel(
        640,
        480,
        [280.0, 0, 320.0, 0, 282.0, 240.0, 0, 0, 1],
        "fisheye",
        [-0.01, 0.003, -2e-3, 4e-4],
    ),
    "fisheye_strong": CameraModel(
        640,
        480,
        [200.0, 0, 310.0, 0, 200.0, 250.0, 0, 0, 1],
        "equidistant",
        [0.05, -0.1, 0.02, 0.0],
    ),
}
PLUMB_BOB = [name for name, cam in CAMERAS.items() if cam.distortion_model == "plumb_bob"]
FISHEYE = [name for name, cam in CAMERAS.items() if cam.distortion_model == "equidistant"]


def image_grid(camera: CameraModel, step: float, margin: float = 0.0) -> np.ndarray:
    """(N, 2) pixels on a grid over the image [-0.5, size - 0.5] (corners included)."""
    u = np.append(np.arange(-0.5 - margin, camera.width - 0.5 + margin, step), camera.width - 0.5)
    v = np.append(np.arange(-0.5 - margin, camera.height - 0.5 + margin, step), camera.height - 0.5)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])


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


# -- undistortion ----------------------------------------------------------------


@pytest.mark.parametrize("name", list(CAMERAS))
def test_undistort_round_trip_everywhere_in_the_image(name: str) -> None:
    camera = CAMERAS[name]
    # a dense grid (corners and borders included) plus random sub-pixel positions
    rng = np.random.default_rng(7)
    pixels = np.vstack(
        [
            image_grid(camera, 1.7),
            np.column_stack(
                [rng.uniform(-0.5, camera.width - 0.5, 20000), rng.uniform(-0.5, 479.5, 20000)]
            ),
        ]
    )
    normalized = camera.undistort(pixels)
    finite = np.isfinite(normalized).all(axis=1)
    if name == "fisheye_strong":  # the image corners lie beyond 90 deg: no rays there
        assert 0.5 < finite.mean() < 0.95
    else:
        assert finite.all(), "every image pixel has a ray"
    error = np.linalg.norm(camera.distort(normalized[finite]) - pixels[finite], axis=1)
    assert error.max() < 1e-4
    assert error.max() < 1e-5  # the fast path is validated to 1e-6 px


@pytest.mark.parametrize("name", list(CAMERAS))
def test_undistort_matches_opencv_with_tight_criteria(name: str) -> None:
    camera = CAMERAS[name]
    pixels = image_grid(camera, 9.3, margin=TABLE_MARGIN_PX + 40.0)  # also off the table
    ours = camera.undistort(pixels)
    ref = opencv_undistort(camera, pixels)
    ok = np.isfinite(ours).all(axis=1)
    if name != "fisheye_strong":
        assert ok[camera.in_image(pixels)].all()
    # compare in pixels of an ideal camera with the same focal length
    np.testing.assert_allclose(ours[ok] * camera.fx, ref[ok] * camera.fx, atol=1e-5)
    # where ours is NaN, OpenCV's answer is no valid ray either
    with np.errstate(invalid="ignore", over="ignore"):
        reprojects = np.linalg.norm(camera.distort(ref[~ok]) - pixels[~ok], axis=1) < 1e-3
    assert not (reprojects & camera.in_valid_domain(ref[~ok])).any()


def test_undistort_is_nan_beyond_the_fold_and_exact_before_it() -> None:
    # k1 = -0.3 alone folds at r = 1/sqrt(0.9): distorted radius 2 / (3 sqrt(0.9)) = 0.7027
    camera = CameraModel(640, 480, [450.0, 0, 320.0, 0, 450.0, 240.0, 0, 0, 1], "plumb_bob",
                         [-0.3, 0.0, 0.0, 0.0, 0.0])  # fmt: skip
    fold = 2.0 / (3.0 * np.sqrt(0.9))
    pixels = image_grid(camera, 3.1, margin=60.0)
    radius = np.hypot(pixels[:, 0] - 320.0, pixels[:, 1] - 240.0) / 450.0
    normalized = camera.undistort(pixels)
    finite = np.isfinite(normalized).all(axis=1)
    assert not finite[radius > fold * (1 + 1e-9)].any()
    assert finite[radius < 0.995 * fold].all()
    error = np.linalg.norm(camera.distort(normalized[finite]) - pixels[finite], axis=1)
    assert error.max() < 1e-4
    # the solutions are on the first branch (before the fold)
    assert np.hypot(*normalized[finite].T).max() < 1.0 / np.sqrt(0.9)
    beyond = pixels[radius > 1.01 * fold][0]
    with pytest.raises(UndistortionError, match=r"valid domain"):
        camera.undistort_pixel(beyond)


def test_fisheye_is_nan_beyond_ninety_degrees() -> None:
    camera = CAMERAS["fisheye_strong"]
    kernel_limit = 0.5 * np.pi * (1 + 0.05 * (np.pi / 2) ** 2 - 0.1 * (np.pi / 2) ** 4
                                  + 0.02 * (np.pi / 2) ** 6)  # fmt: skip
    pixels = image_grid(camera, 4.3, margin=50.0)
    radius = np.hypot((pixels[:, 0] - 310.0) / 200.0, (pixels[:, 1] - 250.0) / 200.0)
    finite = np.isfinite(camera.undistort(pixels)).all(axis=1)
    assert not finite[radius >= kernel_limit].any()
    assert finite[radius < 0.999 * kernel_limit].all()


@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(list(CAMERAS)),
    n=st.integers(0, 40),
    seed=st.integers(0, 2**32 - 1),
)
def test_undistort_batch_rows_are_independent(name: str, n: int, seed: int) -> None:
    camera = CAMERAS[name]
    rng = np.random.default_rng(seed)
    pixels = np.column_stack([rng.uniform(-40, 680, n), rng.uniform(-40, 520, n)])
    pixels[rng.random(n) < 0.1] = np.nan
    before = pixels.copy()
    batch = camera.undistort(pixels)
    np.testing.assert_array_equal(pixels, before)  # input untouched
    assert batch.shape == (n, 2)
    for i in range(n):
        single = camera.undistort(pixels[i : i + 1])[0]
        np.testing.assert_allclose(batch[i], single, rtol=0, atol=1e-12)
        if np.isfinite(pixels[i]).all() and np.isfinite(single).all():
            np.testing.assert_allclose(camera.undistort_pixel(pixels[i]), single, atol=1e-12)
    assert np.isnan(batch[~np.isfinite(pixels).all(axis=1)]).all()


def test_undistort_across_chunk_boundaries() -> None:
    camera = CAMERAS["typical"]
    rng = np.random.default_rng(11)
    n = 2 * _CHUNK + 17
    pixels = np.column_stack([rng.uniform(-0.5, 639.5, n), rng.uniform(-0.5, 479.5, n)])
    batch = camera.undistort(pixels)
    pieces = np.vstack([camera.undistort(pixels[i : i + 1000]) for i in range(0, n, 1000)])
    np.testing.assert_allclose(batch, pieces, rtol=0, atol=1e-12)
    assert np.linalg.norm(camera.distort(batch) - pixels, axis=1).max() < 1e-4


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


def test_zero_distortion_undistort_is_the_pinhole_inverse() -> None:
    camera = CAMERAS["pinhole"]
    pixels = image_grid(camera, 13.0, margin=500.0)
    expected = np.column_stack([(pixels[:, 0] - 319.5) / 500.0, (pixels[:, 1] - 239.5) / 505.0])
    np.testing.assert_allclose(camera.undistort(pixels), expected, rtol=0, atol=1e-14)


def test_in_valid_domain_and_in_image() -> None:
    camera = CAMERAS["barrel"]
    inside = camera.in_valid_domain(np.array([[0.0, 0.0], [0.7, 0.7], [1.2, 0.0]]))
    assert inside.tolist() == [True, True, False]
    assert camera.in_image(np.array([[-0.5, -0.5], [639.4, 479.4], [639.5, 0.0]])).tolist() == [
        True,
        True,
        False,
    ]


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


ROS_YAML = """\
image_width: 640
image_height: 480
camera_name: head_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.3, 0.1, 0.001, -0.0005, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [400, 0, 320, 0, 0, 400, 240, 0, 0, 0, 1, 0]
"""

CAMERA_INFO_YAML = """\
header: {frame_id: camera_optical_frame}
height: 480
width: 640
distortion_model: radtan
D: [-0.3, 0.1, 0.001, -0.0005, 0.0]
K: [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0, 1.0]
R: [1, 0, 0, 0, 1, 0, 0, 0, 1]
"""


def test_from_file_ros_camera_calibration(tmp_path: Path) -> None:
    path = tmp_path / "camera.yaml"
    path.write_text(ROS_YAML)
    assert CameraModel.from_file(path) == CAMERAS["typical"]


def test_from_file_camera_info_message(tmp_path: Path) -> None:
    path = tmp_path / "info.yaml"
    path.write_text(CAMERA_INFO_YAML)
    assert CameraModel.from_file(path) == CAMERAS["typical"]
    path.write_text(CAMERA_INFO_YAML.replace("D:", "d:").replace("K:", "k:"))
    assert CameraModel.from_file(path) == CAMERAS["typical"]


def test_from_file_dataset_style_mapping(tmp_path: Path) -> None:
    path = tmp_path / "cam.yaml"
    path.write_text(yaml.safe_dump(CAMERAS["rational"].to_mapping()))
    assert CameraModel.from_file(path) == CAMERAS["rational"]


@pytest.mark.parametrize("suffix", [".yaml", ".xml"])
@pytest.mark.parametrize("name", ["typical", "fisheye"])
def test_from_file_opencv_filestorage(tmp_path: Path, suffix: str, name: str) -> None:
    camera = CAMERAS[name]
    path = tmp_path / f"calib{suffix}"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", np.array(camera.camera_matrix))
    fs.write("distortion_coefficients", np.array(camera.distortion).reshape(-1, 1))
    if camera.distortion_model == "equidistant":
        fs.write("distortion_model", "fisheye")
    fs.release()
    if suffix == ".yaml":
        assert path.read_text().startswith("%YAML") and "!!opencv-matrix" in path.read_text()
    assert CameraModel.from_file(path) == camera


OPENCV_YAML_1_0 = """\
%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 319.5, 0., 505., 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.3, 0.1, 0.001, -0.0005, 0. ]
"""


def test_from_file_old_opencv_yaml_header(tmp_path: Path) -> None:
    path = tmp_path / "ost.yml"
    path.write_text(OPENCV_YAML_1_0)
    assert CameraModel.from_file(path) == CAMERAS["typical"]


def test_from_file_opencv_filestorage_width_height_and_default_model(tmp_path: Path) -> None:
    path = tmp_path / "calib.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("width", 640)
    fs.write("height", 480)
    fs.write("camera_matrix", np.reshape(K500, (3, 3)))
    fs.write("distortion_coefficients", np.array([[-0.3, 0.1, 1e-3, -5e-4, 0.0]]))
    fs.release()
    assert CameraModel.from_file(path) == CAMERAS["typical"]


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


@pytest.mark.parametrize(
    ("old", "new", "key", "message"),
    [
        ("image_width: 640\n", "", None, r"missing key 'image_width'"),
        ("  data: [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0, 1.0]",
         "  data: [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0]",
         "camera_matrix.data", r"rows x cols = 3 x 3 does not match 8 numbers"),
        ("  data: [-0.3, 0.1, 0.001, -0.0005, 0.0]", "  data: [-0.3, .nan, 0.001, -0.0005, 0.0]",
         "distortion_coefficients.data", r"non-finite value"),
        ("distortion_model: plumb_bob", "distortion_model: mei", "distortion_model",
         r"unknown distortion model 'mei'; valid: .*equidistant.*plumb_bob"),
        ("image_height: 480", "image_height: 0", "image_height", r"must be positive"),
        ("  data: [500.0, 0.0,", "  data: [-500.0, 0.0,", "camera_matrix",
         r"focal lengths must be positive"),
    ],
)  # fmt: skip
def test_from_file_errors_name_file_line_and_key(
    tmp_path: Path, old: str, new: str, key: str | None, message: str
) -> None:
    text = ROS_YAML.replace(old, new)
    assert text != ROS_YAML
    path = tmp_path / "camera.yaml"
    path.write_text(text)
    with pytest.raises(CameraModelError, match=message) as info:
        CameraModel.from_file(path)
    text_of_error = str(info.value)
    assert str(path) in text_of_error
    if key is not None:
        line = line_of(text, key.split(".")[-1] + ":") if "." not in key else None
        if "." in key:
            parent, child = key.split(".")
            start = line_of(text, parent + ":")
            line = start + line_of("\n".join(text.splitlines()[start:]), child + ":")
        assert f"{path}:{line}: {key}" in text_of_error


def test_from_file_opencv_errors(tmp_path: Path) -> None:
    path = tmp_path / "calib.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("distortion_coefficients", np.zeros((5, 1)))
    fs.release()
    with pytest.raises(CameraModelError, match=r"calib.yaml: missing key 'camera_matrix'"):
        CameraModel.from_file(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.eye(2, 4))
    fs.write("distortion_coefficients", np.zeros((5, 1)))
    fs.release()
    with pytest.raises(CameraModelError, match=r"calib.yaml: camera_matrix: expected a 3x3"):
        CameraModel.from_file(path)
    path.write_text("%YAML:1.0\n---\nimage_width: [unclosed\n")
    with pytest.raises(CameraModelError, match=r"calib.yaml"):
        CameraModel.from_file(path)


def test_from_file_unreadable_or_wrong_content(tmp_path: Path) -> None:
    with pytest.raises(CameraModelError, match=r"missing.yaml: cannot read"):
        CameraModel.from_file(tmp_path / "missing.yaml")
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(CameraModelError, match=r"list.yaml: expected a ROS camera_info"):
        CameraModel.from_file(path)
    path.write_text("image_width: 640\nfoo: 1\n")
    with pytest.raises(CameraModelError, match=r"missing key 'camera_matrix'"):
        CameraModel.from_file(path)
    path.write_text("a: [1, 2\n")
    with pytest.raises(CameraModelError, match=r"not valid YAML"):
        CameraModel.from_file(path)
