"""Datasets for the session tests: a random valid dataset, a field-by-field comparison,
edits of written files, and the expected load error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement
from calibrate.session.reader import load_dataset
from calibrate.targets.carpet.layout import default_carpet
from estimation.imu_log import ImuSamples
from ipm.camera import CameraModel

CAMERA = CameraModel(
    width=640,
    height=480,
    camera_matrix=np.array([[502.5, 0.0, 319.7], [0.0, 501.25, 241.3], [0.0, 0.0, 1.0]]),
    distortion_model="plumb_bob",
    distortion=np.array([-0.25, 0.07, 1e-05, -0.0005, -0.01]),
)


def make_dataset(
    rng: np.random.Generator,
    frames: int = 40,
    detections: int = 300,
    corners: bool = True,
    orientation: str = "frames",
) -> Dataset:
    """A random but valid dataset (values need not be physically consistent)."""
    carpet = default_carpet()
    quaternions = rng.normal(size=(frames, 4))
    quaternions /= np.linalg.norm(quaternions, axis=1, keepdims=True)
    table = FrameTable(
        frame_ids=rng.permutation(frames * 3)[:frames] + 1,
        stamps=np.sort(rng.uniform(1.0, 9.0, frames)),
        joints={"neck_yaw": rng.normal(size=frames), "neck_pitch": rng.normal(size=frames)},
        imu_quaternions=quaternions if orientation == "frames" else None,
        extra_columns={"extra_temperature": rng.normal(size=frames)},
    )
    imu = None
    if orientation == "imu":
        stamps = np.linspace(0.5, 9.5, 200)
        imu = ImuSamples(stamps, rng.normal(size=(200, 3)), rng.normal(size=(200, 3)))
    return Dataset(
        root=None,
        robot_urdf="kidsize",
        robot_config=None,
        camera=CAMERA,
        carpet=carpet,
        placement=Placement(0.01, -0.02, 0.003),
        orientation=orientation,
        frames=table,
        detections=Detections(
            frame_ids=rng.choice(table.frame_ids, detections),
            marker_ids=rng.choice(carpet.ids, detections),
            pixels=rng.uniform(0, 640, (detections, 2)),
            corners=rng.uniform(0, 640, (detections, 4, 2)) if corners else None,
        ),
        imu=imu,
        metadata={"team": "ITAndroids", "robot_serial": 7},
    )


def assert_same(a: Dataset, b: Dataset) -> None:
    """Field by field, arrays bit-exact."""
    assert a.robot_urdf == b.robot_urdf and a.robot_config == b.robot_config
    assert a.camera == b.camera and a.carpet == b.carpet and a.placement == b.placement
    assert a.orientation == b.orientation and a.metadata == b.metadata and a.images == b.images
    np.testing.assert_array_equal(a.frames.frame_ids, b.frames.frame_ids)
    assert a.frames.frame_ids.dtype == b.frames.frame_ids.dtype == np.int64
    np.testing.assert_array_equal(a.frames.stamps, b.frames.stamps)
    assert list(a.frames.joints) == list(b.frames.joints)
    for name in a.frames.joints:
        np.testing.assert_array_equal(a.frames.joints[name], b.frames.joints[name])
    assert list(a.frames.extra_columns) == list(b.frames.extra_columns)
    for name in a.frames.extra_columns:
        np.testing.assert_array_equal(a.frames.extra_columns[name], b.frames.extra_columns[name])
    if a.frames.imu_quaternions is None:
        assert b.frames.imu_quaternions is None
    else:
        np.testing.assert_array_equal(a.frames.imu_quaternions, b.frames.imu_quaternions)
    for field in ("frame_ids", "marker_ids", "pixels"):
        np.testing.assert_array_equal(getattr(a.detections, field), getattr(b.detections, field))
    if a.detections.corners is None:
        assert b.detections.corners is None
    else:
        np.testing.assert_array_equal(a.detections.corners, b.detections.corners)
    if a.imu is None:
        assert b.imu is None
    else:
        for field in ("stamps", "gyro", "accel"):
            np.testing.assert_array_equal(getattr(a.imu, field), getattr(b.imu, field))


def edit_line(path: Path, number: int, column: str, value: str) -> None:
    """Set ``column`` of line ``number`` (1-based) of a CSV file."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    fields = lines[number - 1].split(",")
    fields[header.index(column)] = value
    lines[number - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


def edit_yaml(path: Path, **changes: object) -> None:
    meta = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        if value is None:
            meta.pop(key, None)
        else:
            meta[key] = value
    path.write_text(yaml.safe_dump(meta, sort_keys=False))


def expect(path: Path, message: str) -> None:
    with pytest.raises(DatasetError, match=message) as info:
        load_dataset(path)
    assert "Traceback" not in str(info.value)
