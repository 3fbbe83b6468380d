"""Messages decoded: every image encoding to the same grey, CameraInfo to a camera model."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calibrate.exceptions import (
    BagMessageError,
)
from calibrate.session.rosbag.messages import camera_from_info, decode_compressed, image_to_grey
from calibrate.simulation.settings import default_camera
from tests.calibrate.session.rosbag.bags import compressed_msg, image_msg, info_msg


def test_every_image_encoding_gives_the_same_grey(tmp_path) -> None:
    rng = np.random.default_rng(1)
    bgr = cv2.GaussianBlur(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (5, 5), 2)
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    assert np.array_equal(image_to_grey(image_msg(bgr, 1, "bgr8"), "x"), grey)
    assert np.array_equal(image_to_grey(image_msg(bgr[..., ::-1], 1, "rgb8"), "x"), grey)
    padded = image_msg(grey, 1, "mono8", step=40)  # rows padded to 40 bytes
    assert np.array_equal(image_to_grey(padded, "x"), grey)
    # UYVY: U Y0 V Y1 per pixel pair; the grey image is the Y bytes
    uyvy = np.zeros((24, 32, 2), np.uint8)
    uyvy[..., 1] = grey
    uyvy[..., 0] = 128
    assert np.array_equal(image_to_grey(image_msg(uyvy, 1, "yuv422"), "x"), grey)
    # RGGB Bayer mosaic of a flat colour: the grey of that colour
    flat = np.zeros((24, 32, 3), np.uint8)
    flat[...] = (40, 120, 200)  # BGR
    mosaic = np.zeros((24, 32), np.uint8)
    mosaic[0::2, 0::2], mosaic[1::2, 1::2] = 200, 40  # R, B
    mosaic[0::2, 1::2] = mosaic[1::2, 0::2] = 120  # G
    out = image_to_grey(image_msg(mosaic, 1, "bayer_rggb8"), "x")
    expected = cv2.cvtColor(flat, cv2.COLOR_BGR2GRAY)
    assert np.abs(out[4:-4, 4:-4].astype(int) - expected[4:-4, 4:-4]).max() <= 1
    decoded, raw, suffix = decode_compressed(compressed_msg(bgr, 1, ".jpg"), "x")
    assert suffix == ".jpg" and raw.startswith(b"\xff\xd8")
    assert np.abs(decoded.astype(int) - grey).mean() < 3  # JPEG loss
    with pytest.raises(
        BagMessageError, match="encoding '16UC1' is not supported; supported: mono8"
    ):
        image_to_grey(image_msg(grey, 1, "16UC1"), "cam")
    with pytest.raises(BagMessageError, match="step"):
        image_to_grey(image_msg(grey, 1, "bgr8"), "cam")  # 1 byte per pixel for bgr8


def test_camera_from_camera_info() -> None:
    camera = default_camera()
    assert camera_from_info(info_msg(camera, 1), "info") == camera
    with pytest.raises(BagMessageError, match="not calibrated"):
        camera_from_info(info_msg(camera, 1, k=np.zeros(9)), "/camera/camera_info")
