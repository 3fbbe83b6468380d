"""A simulated camera's image formation: the rays of its sub-pixels and the exposure."""

from __future__ import annotations

import numpy as np

from calibrate.simulation.imaging import Exposure, expose, ray_grid
from ipm.camera import CameraModel

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
DISTORTED = CameraModel(640, 480, K, "plumb_bob", np.array([-0.25, 0.07, 0.0005, -0.0005, -0.01]))


def test_ray_grid_is_cached_and_consistent() -> None:
    rx, ry = ray_grid(DISTORTED, 2)
    assert ray_grid(DISTORTED, 2)[0] is rx
    assert rx.shape == (960, 1280)
    # Sub-pixel (1, 1) of pixel (0, 0) sits at (0.25, 0.25).
    expected = DISTORTED.undistort(np.array([[0.25, 0.25]]))[0]
    np.testing.assert_allclose([rx[1, 1], ry[1, 1]], expected, rtol=1e-6)


def test_exposure_gains_contrast_and_cast_without_noise() -> None:
    grey = np.full((4, 6), 100.0, np.float32)
    clean = Exposure(blur_sigma_px=0.0, noise_std=0.0, brightness=1.5, contrast=0.5)
    image = expose(grey.copy(), clean, np.random.default_rng(0))
    assert image.dtype == np.uint8 and image.shape == (4, 6)
    assert (image == round(((100.0 - 128.0) * 0.5 + 128.0) * 1.5)).all()
    colour = np.full((4, 6, 3), 100.0, np.float32)
    cast = Exposure(blur_sigma_px=0.0, noise_std=0.0, cast=(1.0, 0.5, 2.0))
    bgr = expose(colour, cast, np.random.default_rng(0))
    assert bgr[0, 0].tolist() == [100, 50, 200]


def test_exposure_noise_is_seeded_and_clipped() -> None:
    scene = np.full((50, 50), 250.0, np.float32)
    noisy = Exposure(blur_sigma_px=0.0, noise_std=20.0)
    a = expose(scene.copy(), noisy, np.random.default_rng(1))
    b = expose(scene.copy(), noisy, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert a.max() == 255 and a.min() < 250
