"""Cameras of every distortion model, shared by the ipm tests.

Module level: each camera builds its undistortion table once for all tests.
"""

from __future__ import annotations

import numpy as np

from ipm.camera import CameraModel

K600 = [600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0]
K500 = [500.0, 0.0, 319.5, 0.0, 505.0, 239.5, 0.0, 0.0, 1.0]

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

def image_grid(camera: CameraModel, step: float, margin: float = 0.0) -> np.ndarray:
    """(N, 2) pixels on a grid over the image [-0.5, size - 0.5] (corners included)."""
    u = np.append(np.arange(-0.5 - margin, camera.width - 0.5 + margin, step), camera.width - 0.5)
    v = np.append(np.arange(-0.5 - margin, camera.height - 0.5 + margin, step), camera.height - 0.5)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])
