"""Tests of ipm.camera_files (through CameraModel.from_file): ROS camera_calibration and
CameraInfo YAML, dataset-style mappings, OpenCV FileStorage, errors naming file, line and key."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from ipm.camera import CameraModel
from ipm.exceptions import CameraModelError
from tests.ipm.cameras import CAMERAS, K500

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


def test_from_file_opencv_yaml_1_0_header(tmp_path: Path) -> None:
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
