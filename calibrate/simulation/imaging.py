"""How a simulated camera turns the scene into an image: the rays of its (sub-)pixels,
and the exposure (optics blur, contrast, brightness, colour cast, sensor noise).

A target's renderer looks the ground up along :func:`ray_grid`'s rays, averages the
supersampled image down to the camera's pixels and hands it to :func:`expose`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from ipm.camera import CameraModel

#: The grey level about which ``contrast`` scales.
MID_GREY = 128.0


@dataclass(frozen=True)
class Exposure:
    """A camera's exposure of one image.

    ``supersample``: sub-pixels per pixel side (anti-aliasing); ``blur_sigma_px``:
    Gaussian blur sigma [px] (0: none); ``noise_std``: sensor noise standard deviation
    [grey levels]; ``brightness``: a gain on the grey levels; ``contrast`` scales
    about mid-grey (128); ``cast``: a per-channel gain (B, G, R) of a colour image.
    """

    supersample: int = 2
    blur_sigma_px: float = 0.5
    noise_std: float = 2.0
    brightness: float = 1.0
    contrast: float = 1.0
    cast: tuple[float, float, float] = (1.0, 1.0, 1.0)


@functools.lru_cache(maxsize=4)
def ray_grid(camera: CameraModel, supersample: int) -> tuple[np.ndarray, np.ndarray]:
    """(H*s, W*s) float32 normalized ray coordinates (x/z, y/z) of every sub-pixel centre.

    Sub-pixel (i, j) of pixel (u, v) sits at u + (j + 0.5) / s - 0.5 (OpenCV
    pixel centres), so averaging s x s blocks gives the pixel's value. NaN where
    the pixel has no ray (outside the distortion's valid domain).
    """
    s = supersample
    u = (np.arange(camera.width * s) + 0.5) / s - 0.5
    v = (np.arange(camera.height * s) + 0.5) / s - 0.5
    uu, vv = np.meshgrid(u, v)
    normalized = camera.undistort(np.column_stack([uu.ravel(), vv.ravel()]))
    shape = (camera.height * s, camera.width * s)
    rx = normalized[:, 0].reshape(shape).astype(np.float32)
    ry = normalized[:, 1].reshape(shape).astype(np.float32)
    rx.setflags(write=False)
    ry.setflags(write=False)
    return rx, ry


def expose(image: np.ndarray, exposure: Exposure, rng: np.random.Generator) -> np.ndarray:
    """The camera's uint8 image of the float32 scene ``image`` ((H, W) grey or (H, W, 3)
    BGR, grey levels) at its pixels: blurred, contrast, brightness and (colour only)
    cast applied, sensor noise from ``rng`` added, clipped to 0..255 and rounded."""
    if exposure.blur_sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), exposure.blur_sigma_px)
    image = (image - MID_GREY) * np.float32(exposure.contrast) + MID_GREY
    gain = np.float32(exposure.brightness)
    if image.ndim == 3:
        gain = gain * np.asarray(exposure.cast, np.float32)
    image *= gain
    if exposure.noise_std > 0:
        image += rng.standard_normal(image.shape, dtype=np.float32) * np.float32(exposure.noise_std)
    np.clip(image, 0.0, 255.0, out=image)
    return (image + 0.5).astype(np.uint8)
