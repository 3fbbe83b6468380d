"""Messages decoded: images to grey (``sensor_msgs/Image``, ``CompressedImage``) and the
intrinsics of ``sensor_msgs/CameraInfo``."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from calibrate.exceptions import BagMessageError
from ipm.camera import CameraModel
from robot_description.plumbing.errors import IpmcalError

#: sensor_msgs/Image encoding -> (channels, cv2 conversion to grey or None).
#: ROS Bayer names are the top-left 2x2 pattern; OpenCV names the second row's
#: pattern (cv_bridge's mapping), hence rggb8 -> BayerBG.
GREY_CONVERSIONS: dict[str, tuple[int, int | None]] = {
    "mono8": (1, None),
    "8UC1": (1, None),
    "bgr8": (3, cv2.COLOR_BGR2GRAY),
    "8UC3": (3, cv2.COLOR_BGR2GRAY),
    "rgb8": (3, cv2.COLOR_RGB2GRAY),
    "bgra8": (4, cv2.COLOR_BGRA2GRAY),
    "8UC4": (4, cv2.COLOR_BGRA2GRAY),
    "rgba8": (4, cv2.COLOR_RGBA2GRAY),
    "bayer_rggb8": (1, cv2.COLOR_BayerBG2GRAY),
    "bayer_bggr8": (1, cv2.COLOR_BayerRG2GRAY),
    "bayer_gbrg8": (1, cv2.COLOR_BayerGR2GRAY),
    "bayer_grbg8": (1, cv2.COLOR_BayerGB2GRAY),
    "yuv422": (2, cv2.COLOR_YUV2GRAY_UYVY),
    "uyvy": (2, cv2.COLOR_YUV2GRAY_UYVY),
    "yuv422_yuy2": (2, cv2.COLOR_YUV2GRAY_YUY2),
    "yuyv": (2, cv2.COLOR_YUV2GRAY_YUY2),
}


def image_to_grey(message: Any, where: str) -> np.ndarray:
    """(H, W) uint8 grey image of a ``sensor_msgs/Image``; BagMessageError names ``where``."""
    encoding = str(message.encoding)
    if encoding not in GREY_CONVERSIONS:
        raise BagMessageError(
            f"{where}: image encoding '{encoding}' is not supported; supported: "
            f"{', '.join(GREY_CONVERSIONS)}"
        )
    channels, code = GREY_CONVERSIONS[encoding]
    height, width, step = int(message.height), int(message.width), int(message.step)
    data = np.asarray(message.data, dtype=np.uint8)
    if height <= 0 or width <= 0:
        raise BagMessageError(f"{where}: empty image ({width} x {height})")
    if step < width * channels or data.size < step * height:
        raise BagMessageError(
            f"{where}: {encoding} image of {width} x {height} px needs step >= "
            f"{width * channels} and {step * height} bytes, got step {step} and {data.size} bytes"
        )
    rows = data[: step * height].reshape(height, step)[:, : width * channels]
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows
    grey = pixels if code is None else cv2.cvtColor(pixels, code)
    return np.ascontiguousarray(grey)


def decode_compressed(message: Any, where: str) -> tuple[np.ndarray, bytes, str]:
    """A ``sensor_msgs/CompressedImage``: (grey (H, W) uint8, the file bytes, '.png' or '.jpg')."""
    data = np.asarray(message.data, dtype=np.uint8)
    raw = data.tobytes()
    if raw.startswith(b"\x89PNG\r\n\x1a\n"):
        suffix = ".png"
    elif raw.startswith(b"\xff\xd8"):
        suffix = ".jpg"
    else:
        raise BagMessageError(
            f"{where}: compressed image (format '{message.format}') is neither PNG nor JPEG; "
            f"supported: png, jpeg (compressedDepth is not an image for marker detection)"
        )
    grey = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise BagMessageError(f"{where}: cannot decode the {suffix[1:]} image (corrupt data)")
    return grey, raw, suffix


def camera_from_info(message: Any, where: str) -> CameraModel:
    """The camera model of a ``sensor_msgs/CameraInfo`` (k, d, distortion_model, size)."""
    if int(message.binning_x) > 1 or int(message.binning_y) > 1:
        raise BagMessageError(
            f"{where}: binning {message.binning_x} x {message.binning_y} is not supported; "
            f"record the full-resolution image"
        )
    roi = message.roi
    full = (int(roi.width), int(roi.height)) in ((0, 0), (int(message.width), int(message.height)))
    if not full or int(roi.x_offset) or int(roi.y_offset):
        raise BagMessageError(f"{where}: a region of interest is not supported (roi {roi})")
    k = np.asarray(message.k, dtype=float)
    if k.shape != (9,) or not np.any(k):
        raise BagMessageError(
            f"{where}: k is {k.tolist()}; the camera is not calibrated (calibrate its "
            f"intrinsics first, e.g. with ROS camera_calibration, or pass a camera file)"
        )
    try:
        return CameraModel(
            width=int(message.width),
            height=int(message.height),
            camera_matrix=k.reshape(3, 3),
            distortion_model=str(message.distortion_model),
            distortion=np.asarray(message.d, dtype=float),
        )
    except IpmcalError as error:
        raise BagMessageError(f"{where}: {error}") from None


def _same_camera(a: Any, b: Any) -> bool:
    return (
        (int(a.width), int(a.height), str(a.distortion_model))
        == (int(b.width), int(b.height), str(b.distortion_model))
        and np.array_equal(np.asarray(a.k), np.asarray(b.k))
        and np.array_equal(np.asarray(a.d), np.asarray(b.d))
    )


def camera_model_of(infos: list[Any], where: str) -> CameraModel:
    """The intrinsics of CameraInfo messages ``infos`` (all must be the same)."""
    if not infos:
        raise BagMessageError(f"{where}: no CameraInfo message")
    first = infos[0]
    for index, message in enumerate(infos):
        if not _same_camera(first, message):
            raise BagMessageError(
                f"{where}: message {index} has other intrinsics than message 0; the "
                f"calibration needs one camera model for the whole bag"
            )
    return camera_from_info(first, f"{where} message 0")


def image_file(message: Any, compressed: bool, where: str) -> tuple[np.ndarray, bytes, str]:
    """(grey image, file bytes, suffix): compressed images as they are, raw ones as grey PNG."""
    if compressed:
        return decode_compressed(message, where)
    grey = image_to_grey(message, where)
    ok, buffer = cv2.imencode(".png", grey)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise BagMessageError(f"{where}: cannot encode the image as PNG")
    return grey, buffer.tobytes(), ".png"
