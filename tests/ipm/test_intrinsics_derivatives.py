"""Derivatives w.r.t. the intrinsics (fx, fy, cx, cy, k1, k2): the projection's against
OpenCV's own Jacobian, the undistortion's against central differences of OpenCV's
undistortion, the coefficients' against central differences of the distortion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ipm.camera import CameraModel
from ipm.distortion import INTRINSICS, distortion_kernel, pixel_jacobian
from ipm.undistortion import undistortion_jacobian
from tests.conftest import opencv_undistort
from tests.ipm.cameras import CAMERAS, image_grid

#: The points of these tests lie within this angle of the optical axis [deg] (beyond
#: 80 deg cv2.fisheye.undistortPoints loses digits: 1e-7 of a normalized unit).
MAX_OFF_AXIS_DEG = 70.0


def _with_coefficients(camera: CameraModel) -> CameraModel:
    """``camera`` with k1, k2 of its own (plumb_bob without coefficients: five zeros)."""
    if camera.distortion.size:
        return camera
    return CameraModel(camera.width, camera.height, camera.camera_matrix, "plumb_bob", np.zeros(5))


def _kernel(camera: CameraModel):  # noqa: ANN202
    return distortion_kernel(camera.distortion_model, camera.distortion)


def _moved(camera: CameraModel, parameter: int, step: float) -> CameraModel:
    """``camera`` with INTRINSICS[parameter] changed by ``step`` (px, or unitless)."""
    matrix = camera.camera_matrix.copy()
    distortion = camera.distortion.copy()
    if parameter < 4:
        row, column = [(0, 0), (1, 1), (0, 2), (1, 2)][parameter]
        matrix[row, column] += step
    else:
        distortion[parameter - 4] += step
    return CameraModel(camera.width, camera.height, matrix, camera.distortion_model, distortion)


def _image_rays(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Pixels on a grid over the image and their rays' normalized coordinates, within
    MAX_OFF_AXIS_DEG of the axis."""
    pixels = image_grid(camera, 23.0)
    normalized = camera.undistort(pixels)
    keep = np.isfinite(normalized).all(axis=1)
    keep[keep] = np.degrees(np.arctan(np.hypot(*normalized[keep].T))) < MAX_OFF_AXIS_DEG
    return pixels[keep], normalized[keep]


def test_the_intrinsics_are_named_in_opencv_order() -> None:
    assert INTRINSICS == ("fx", "fy", "cx", "cy", "k1", "k2")


@pytest.mark.parametrize("name", list(CAMERAS))
def test_pixel_jacobian_equals_opencv(name: str) -> None:
    camera = _with_coefficients(CAMERAS[name])
    _, normalized = _image_rays(camera)
    points = np.column_stack([normalized, np.ones(len(normalized))]) * 1.7
    zero = np.zeros(3)
    if camera.distortion_model == "equidistant":
        _, jac = cv2.fisheye.projectPoints(
            points.reshape(-1, 1, 3), zero, zero, camera.camera_matrix, camera.distortion
        )
        columns = [0, 1, 2, 3, 4, 5]  # f, c, k1..k4, rotation, translation, alpha
    else:
        _, jac = cv2.projectPoints(points, zero, zero, camera.camera_matrix, camera.distortion)
        columns = [6, 7, 8, 9, 10, 11]  # rotation, translation, f, c, coefficients
    reference = jac.reshape(-1, 2, jac.shape[1])[:, :, columns]
    ours = pixel_jacobian(_kernel(camera), camera.fx, camera.fy, *normalized.T)
    assert ours.shape == (len(normalized), 2, 6)
    np.testing.assert_allclose(ours, reference, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", list(CAMERAS))
def test_coefficient_jacobian_matches_central_differences(name: str) -> None:
    camera = _with_coefficients(CAMERAS[name])
    _, normalized = _image_rays(camera)
    # near the optical axis (the fisheye's theta / r -> 1) and exactly on it
    normalized = np.vstack([normalized, [[1e-5, -2e-5], [0.0, 0.0], [3e-4, 4e-4]]])
    ours = _kernel(camera).coefficient_jacobian(*normalized.T)
    step = 1e-6
    for k in range(2):
        plus = _kernel(_moved(camera, 4 + k, step)).distort(*normalized.T)
        minus = _kernel(_moved(camera, 4 + k, -step)).distort(*normalized.T)
        numeric = (np.column_stack(plus) - np.column_stack(minus)) / (2 * step)
        np.testing.assert_allclose(ours[:, :, k], numeric, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", list(CAMERAS))
def test_undistortion_jacobian_matches_differences_of_opencv(name: str) -> None:
    camera = _with_coefficients(CAMERAS[name])
    pixels, normalized = _image_rays(camera)
    ours = undistortion_jacobian(_kernel(camera), camera.fx, camera.fy, *normalized.T)
    for parameter in range(6):
        step = 1e-2 if parameter < 4 else 1e-5  # [px] or unitless
        plus = opencv_undistort(_moved(camera, parameter, step), pixels)
        minus = opencv_undistort(_moved(camera, parameter, -step), pixels)
        numeric = (plus - minus) / (2 * step)
        scale = np.abs(numeric).max()
        np.testing.assert_allclose(
            ours[:, :, parameter], numeric, rtol=0, atol=1e-6 * scale, err_msg=INTRINSICS[parameter]
        )
