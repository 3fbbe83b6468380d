"""A calibration's refined intrinsics on the robot's side: the ROS camera_info file written
and read back, calibration.yaml's ``intrinsics:`` key, and GroundMapper using it."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import yaml

from ipm.camera import CameraModel
from ipm.camera_files import camera_info_mapping, write_camera_info
from ipm.exceptions import CameraModelError, IpmError
from ipm.ground import pixel_to_ground
from ipm.refined_intrinsics import (
    camera_info_files,
    intrinsics_from_mapping,
    intrinsics_mapping,
    read_refined_intrinsics,
    refined_camera,
)
from ipm.runtime import GroundMapper
from tests.ipm.cameras import CAMERAS

#: a refined camera with numbers that are not short decimals
REFINED = CameraModel(
    640,
    480,
    [609.1234567891234, 0.0, 978.03 / 3, 0.0, 608.7654321, 235.9999999999999, 0.0, 0.0, 1.0],
    "plumb_bob",
    [-0.2857142857142857, 0.0912345678901, 1.1e-4, -7.3e-5, 0.0],
)

ROS_KEYS = [
    "image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
    "distortion_coefficients", "rectification_matrix", "projection_matrix",
]  # fmt: skip


def _same(a: CameraModel, b: CameraModel) -> None:
    assert (a.width, a.height, a.distortion_model) == (b.width, b.height, b.distortion_model)
    np.testing.assert_allclose(a.camera_matrix, b.camera_matrix, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.distortion, b.distortion, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", [*CAMERAS, "refined"])
def test_camera_info_reads_back_equal(name: str, tmp_path: Path) -> None:
    camera = REFINED if name == "refined" else CAMERAS[name]
    path = write_camera_info(tmp_path / "camera.yaml", camera, "head")
    back = CameraModel.from_file(path)
    _same(back, camera)
    assert back == camera  # YAML writes the float64 values exactly
    text = yaml.safe_load(path.read_text())
    assert list(text) == ROS_KEYS
    assert text["camera_name"] == "head"
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


def test_camera_info_is_what_ros_reads() -> None:
    """The layout of camera_calibration_parsers: {rows, cols, data} matrices, identity
    rectification, P = [K | 0], ROS's model names."""
    info = camera_info_mapping(CAMERAS["typical"], "camera")
    k = CAMERAS["typical"].camera_matrix
    assert info["camera_matrix"] == {"rows": 3, "cols": 3, "data": k.ravel().tolist()}
    assert info["distortion_coefficients"]["rows"] == 1
    assert info["distortion_coefficients"]["cols"] == 5
    assert info["rectification_matrix"]["data"] == np.eye(3).ravel().tolist()
    p = np.array(info["projection_matrix"]["data"]).reshape(3, 4)
    np.testing.assert_array_equal(p, np.hstack([k, np.zeros((3, 1))]))
    assert info["distortion_model"] == "plumb_bob"
    assert camera_info_mapping(CAMERAS["rational"], "c")["distortion_model"] == (
        "rational_polynomial"
    )
    assert camera_info_mapping(CAMERAS["fisheye"], "c")["distortion_model"] == "equidistant"
    assert camera_info_mapping(CAMERAS["pinhole"], "c")["distortion_coefficients"] == {
        "rows": 1, "cols": 0, "data": []
    }  # fmt: skip


def test_camera_info_file_names() -> None:
    assert camera_info_files(["camera"]) == {"camera": "camera.yaml"}
    assert camera_info_files(["top", "bottom"]) == {
        "top": "camera_top.yaml", "bottom": "camera_bottom.yaml"
    }  # fmt: skip
    assert camera_info_files(["bottom"]) == {"bottom": "camera_bottom.yaml"}


def test_refined_camera_pairs_by_name_or_the_one_camera() -> None:
    top, bottom = CAMERAS["typical"], CAMERAS["four"]
    assert refined_camera({"top": top, "bottom": bottom}, "bottom", 2) is bottom
    assert refined_camera({"top": top}, "bottom", 2) is None
    # a one-camera calibration's camera is the one camera, whatever its name
    assert refined_camera({"camera": top}, "head", 1) is top
    assert refined_camera({"camera": top}, "head", 2) is None
    assert refined_camera({"top": top}, "head", 1) is None


def _calibration(tmp_path: Path, intrinsics: object, name: str = "calibration.yaml") -> Path:
    """A calibration.yaml's offsets keys with ``intrinsics``."""
    mapping = {
        "format": "ipm-calibration-offsets",
        "version": 1,
        "offsets_deg": {"torso_roll": 0.4, "neck_pitch": -0.3},
        "intrinsics": intrinsics,
    }
    path = tmp_path / name
    path.write_text(yaml.safe_dump(mapping, sort_keys=False))
    return path


def test_calibration_yaml_intrinsics_round_trip(tmp_path: Path) -> None:
    cameras = {"top": REFINED, "bottom": CAMERAS["fisheye"]}
    path = _calibration(tmp_path, intrinsics_mapping(cameras))
    back = read_refined_intrinsics(path)
    assert list(back) == ["top", "bottom"]
    for name, camera in cameras.items():
        _same(back[name], camera)
        assert back[name] == camera
    assert intrinsics_mapping(cameras)["top"] == REFINED.to_mapping()
    assert intrinsics_from_mapping({"format": "ipm-calibration-offsets"}, "x") == {}


@pytest.mark.parametrize(
    ("intrinsics", "message"),
    [
        ([1, 2], r"c.yaml: key 'intrinsics' must map camera names to intrinsics"),
        ({"top": 3}, r"c.yaml: key 'intrinsics.top' must map a camera name to its intrinsics"),
        (
            {"top": {**REFINED.to_mapping(), "camera_matrix": [1.0] * 8}},
            r"c.yaml: key 'intrinsics.top': camera_matrix",
        ),
        (
            {"top": {k: v for k, v in REFINED.to_mapping().items() if k != "width"}},
            r"c.yaml: key 'intrinsics.top'.*width",
        ),
    ],
)
def test_malformed_intrinsics_are_one_line_errors(tmp_path, intrinsics, message) -> None:
    path = _calibration(tmp_path, intrinsics, "c.yaml")
    with pytest.raises(CameraModelError, match=message) as error:
        read_refined_intrinsics(path)
    assert "\n" not in str(error.value)


def test_ground_mapper_uses_the_refined_intrinsics(tmp_path: Path, caplog) -> None:
    """offsets=calibration.yaml: the refined camera replaces the given one (or stands in
    for none), said in one log line; a pixel maps as pixel_to_ground with that camera."""
    path = _calibration(tmp_path, intrinsics_mapping({"camera": REFINED}))
    given = CAMERAS["typical"]
    with caplog.at_level(logging.INFO, logger="ipm.runtime"):
        mapper = GroundMapper("kidsize", given, offsets=path)
    assert mapper.camera == REFINED
    assert mapper.intrinsics_source == str(path)
    [line] = [r.getMessage() for r in caplog.records if r.name == "ipm.runtime"]
    assert line.startswith(f"camera 'camera': the refined intrinsics of {path}")
    assert line.endswith("not the ones given")
    assert GroundMapper("kidsize", offsets=path).camera == REFINED

    joints = {name: 0.0 for name in mapper.robot.joint_names}
    joints.update(neck_yaw=0.2, neck_pitch=0.7)
    imu = (0.0, 0.0, 0.0, 1.0)
    R, t = mapper.camera_pose(joints, imu)
    pixel = (402.5, 311.25)
    expected = pixel_to_ground(REFINED, R, t, pixel)
    np.testing.assert_allclose(mapper.ground_point(pixel, joints, imu), expected, atol=1e-12)
    plain = GroundMapper("kidsize", given, offsets={"torso_roll": np.radians(0.4),
                                                    "neck_pitch": np.radians(-0.3)})  # fmt: skip
    assert plain.intrinsics_source == "given"
    assert np.linalg.norm(plain.ground_point(pixel, joints, imu) - expected) > 1e-3


def test_ground_mapper_without_refined_intrinsics(tmp_path: Path) -> None:
    offsets = tmp_path / "offsets.yaml"
    offsets.write_text("format: ipm-calibration-offsets\nversion: 1\noffsets_deg: {torso_roll: 1}\n")
    mapper = GroundMapper("kidsize", CAMERAS["typical"], offsets=offsets)
    assert mapper.camera is CAMERAS["typical"] and mapper.intrinsics_source == "given"
    with pytest.raises(IpmError, match=r"offsets.yaml refines none of camera 'camera'"):
        GroundMapper("kidsize", offsets=offsets)
    with pytest.raises(IpmError, match=r"intrinsics: expected a CameraModel \(none given"):
        GroundMapper("kidsize")
    other = _calibration(tmp_path, intrinsics_mapping({"top": REFINED}))
    assert GroundMapper("kidsize", CAMERAS["typical"], offsets=other).intrinsics_source == "given"


def test_ground_mapper_refuses_refined_intrinsics_of_another_size(tmp_path: Path) -> None:
    small = CameraModel(320, 240, [300.0, 0, 160.0, 0, 300.0, 120.0, 0, 0, 1])
    path = _calibration(tmp_path, intrinsics_mapping({"camera": small}))
    with pytest.raises(IpmError, match=r"calibrated at 320x240 px, the intrinsics given are 640x480"):
        GroundMapper("kidsize", CAMERAS["typical"], offsets=path)


def test_ground_mapper_per_camera_takes_its_own(tmp_path: Path) -> None:
    from tests.conftest import REPO

    examples = REPO / "examples" / "robots"
    urdf, config = examples / "kidsize_two_cameras.urdf", examples / "kidsize_two_cameras.yaml"
    path = _calibration(tmp_path, intrinsics_mapping({"bottom": REFINED}))
    given = CAMERAS["typical"]
    top = GroundMapper(urdf, given, camera="top", config=config, offsets=path)
    bottom = GroundMapper(urdf, given, camera="bottom", config=config, offsets=path)
    assert top.camera is given
    assert bottom.camera == REFINED
