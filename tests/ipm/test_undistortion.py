"""Tests of ipm.undistortion (through CameraModel.undistort): exact everywhere, NaN
beyond the valid domain, equal to OpenCV with tight criteria, batch-independent."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ipm.camera import CameraModel
from ipm.exceptions import UndistortionError
from ipm.undistortion import CHUNK, TABLE_MARGIN_PX
from tests.conftest import opencv_undistort
from tests.ipm.cameras import CAMERAS, image_grid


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
    n = 2 * CHUNK + 17
    pixels = np.column_stack([rng.uniform(-0.5, 639.5, n), rng.uniform(-0.5, 479.5, n)])
    batch = camera.undistort(pixels)
    pieces = np.vstack([camera.undistort(pixels[i : i + 1000]) for i in range(0, n, 1000)])
    np.testing.assert_allclose(batch, pieces, rtol=0, atol=1e-12)
    assert np.linalg.norm(camera.distort(batch) - pixels, axis=1).max() < 1e-4


def test_zero_distortion_undistort_is_the_pinhole_inverse() -> None:
    camera = CAMERAS["pinhole"]
    pixels = image_grid(camera, 13.0, margin=500.0)
    expected = np.column_stack([(pixels[:, 0] - 319.5) / 500.0, (pixels[:, 1] - 239.5) / 505.0])
    np.testing.assert_allclose(camera.undistort(pixels), expected, rtol=0, atol=1e-14)
