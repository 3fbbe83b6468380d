"""load_dataset: dataset.yaml keys and their errors, missing files, camera files and inline
carpets, images, loading speed."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.targets.carpet.layout import default_carpet
from tests.calibrate.session.datasets import CAMERA, edit_line, edit_yaml, expect, make_dataset


def test_camera_info_file_and_inline_carpet(written: Path) -> None:
    meta = yaml.safe_load((written / "dataset.yaml").read_text())
    camera = meta.pop("camera")
    (written / "camera.yaml").write_text(
        yaml.safe_dump(
            {
                "image_width": camera["width"],
                "image_height": camera["height"],
                "camera_matrix": {"rows": 3, "cols": 3, "data": camera["camera_matrix"]},
                "distortion_model": "plumb_bob",
                "distortion_coefficients": {
                    "rows": 1,
                    "cols": 5,
                    "data": camera["distortion_coefficients"],
                },
            }
        )
    )
    meta["camera"] = {"camera_info": "camera.yaml"}
    carpet = yaml.safe_load((written / "carpet.yaml").read_text())
    meta["carpet"] = {k: carpet[k] for k in ("dictionary", "size", "markers")}
    (written / "carpet.yaml").unlink()
    (written / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    loaded = load_dataset(written)
    assert loaded.camera == CAMERA and loaded.carpet == default_carpet()
    meta["camera_info"] = meta.pop("camera")["camera_info"]  # top-level form
    (written / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    assert load_dataset(written).camera == CAMERA


def test_loading_60k_detections(tmp_path: Path, rng) -> None:
    dataset = make_dataset(rng, frames=3000, detections=60000)
    write_dataset(dataset, tmp_path / "big")
    start = time.perf_counter()
    loaded = load_dataset(tmp_path / "big")
    elapsed = time.perf_counter() - start
    print(f"load_dataset: 3000 frames, 60000 detections in {elapsed:.3f} s")
    assert len(loaded.detections) == 60000 and len(loaded.frames) == 3000
    np.testing.assert_array_equal(loaded.detections.corners, dataset.detections.corners)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"format": "other"},
            r"^dataset.yaml: format: expected 'ipm-calibration-dataset', got 'other'",
        ),
        ({"version": 3}, r"^dataset.yaml: version: expected one of 1, 2, got 3"),
        ({"robot": None}, r"^dataset.yaml: robot: expected a mapping with 'urdf'"),
        ({"robot": {"config": "x"}}, r"^dataset.yaml: robot.urdf: missing"),
        (
            {"robot": {"urdf": "nothere.urdf"}},
            r"^dataset.yaml: robot.urdf: file 'nothere.urdf' not found",
        ),
        (
            {"robot": {"urdf": "kidsize", "cfg": 1}},
            r"^dataset.yaml: robot: unknown key\(s\) cfg; valid: urdf, config",
        ),
        (
            {"robot": {"urdf": "kidsize", "config": "r.yaml"}},
            r"^dataset.yaml: robot.config: file 'r.yaml' not found",
        ),
        ({"camera": None}, r"^dataset.yaml: missing key 'camera'"),
        ({"camera": {"width": 640}}, r"^dataset.yaml: camera: missing key 'height'"),
        (
            {"camera_info": "cam.yaml"},
            r"^dataset.yaml: give either 'camera' or 'camera_info', not both",
        ),
        (
            {"camera": {"camera_info": "cam.yaml"}},
            r"^dataset.yaml: camera.camera_info: file 'cam.yaml' not found",
        ),
        ({"carpet": None}, r"^dataset.yaml: missing key 'carpet'"),
        ({"carpet": "other.yaml"}, r"^dataset.yaml: carpet: file 'other.yaml' not found"),
        (
            {
                "carpet": {
                    "dictionary": "DICT_5X5_250",
                    "size": [1, 1],
                    "markers": [{"id": 1, "x": 5, "y": 0, "size": 0.1}],
                }
            },
            r"^dataset.yaml: carpet: markers\[0\] \(id 1\): .* outside the carpet",
        ),
        ({"carpet": 3}, r"^dataset.yaml: carpet: expected a file name"),
        (
            {"placement": {"x": 0.1, "z": 1}},
            r"^dataset.yaml: placement: unknown key\(s\) z; valid: x, y, yaw",
        ),
        ({"placement": {"x": ".nan"}}, r"^dataset.yaml: placement.x: expected a finite number"),
        (
            {"orientation": "gyro"},
            r"^dataset.yaml: orientation: expected one of frames, imu, got 'gyro'",
        ),
        ({"orientation": "imu"}, r"^dataset.yaml: orientation: 'imu' needs imu.csv"),
    ],
)
def test_yaml_errors(written: Path, changes: dict, message: str) -> None:
    edit_yaml(written / "dataset.yaml", **changes)
    expect(written, message)


def test_missing_files(tmp_path: Path, written: Path) -> None:
    expect(tmp_path / "nothing", r"no such dataset directory")
    (tmp_path / "empty").mkdir()
    expect(tmp_path / "empty", r"dataset.yaml: file not found")
    (written / "detections.csv").unlink()
    expect(written, r"^detections.csv: file not found")
    assert len(load_dataset(written, require_detections=False).detections) == 0
    (written / "frames.csv").unlink()
    expect(written, r"^frames.csv: file not found")


def test_yaml_syntax_and_duplicate_keys(written: Path) -> None:
    path = written / "dataset.yaml"
    text = path.read_text()
    path.write_text(text + "orientation: imu\n")
    expect(written, r"^dataset.yaml:\d+: duplicate key 'orientation'")
    path.write_text(text + "camera: [\n")
    expect(written, r"^dataset.yaml: not valid YAML")
    path.write_text("- a list\n")
    expect(written, r"^dataset.yaml: expected a mapping")


def test_frames_without_quaternions_need_imu(written: Path) -> None:
    path = written / "frames.csv"
    lines = [",".join(line.split(",")[:4]) for line in path.read_text().splitlines()]
    path.write_text("\n".join(lines) + "\n")
    expect(
        written,
        r"^frames.csv:1: 'orientation: frames' needs the columns imu_qx,imu_qy,imu_qz,imu_qw",
    )
    edit_yaml(written / "dataset.yaml", orientation=None)
    expect(written, r"orientation: 'imu' needs imu.csv")  # auto: no quaternions -> imu


def test_image_errors(written: Path) -> None:
    (written / "images").mkdir()
    expect(
        written, r"^frames.csv:2: image 'images/frame_\d{4}.png' of frame \d+ not found \(40 of 40"
    )
    path = written / "frames.csv"
    lines = path.read_text().splitlines()
    lines[0] += ",image"
    lines[1:] = [line + "," for line in lines[1:]]
    lines[3] = lines[3] + "shots/a.png"
    path.write_text("\n".join(lines) + "\n")
    expect(written, r"^frames.csv:4: image 'shots/a.png' of frame \d+ not found")
    (written / "shots").mkdir()
    (written / "shots" / "a.png").write_bytes(b"x")
    frame_id = int(lines[3].split(",")[0])
    assert load_dataset(written).images == {frame_id: "shots/a.png"}  # empty cells: no image


def test_error_messages_are_shown_by_the_cli_style(written: Path) -> None:
    # Messages name the file without the directory prefix noise and contain no repr junk.
    edit_line(written / "detections.csv", 10, "marker_id", "311")
    with pytest.raises(DatasetError) as info:
        load_dataset(written)
    assert re.fullmatch(
        r"detections.csv:10: marker_id 311 is not in carpet.yaml \(1 .*\)", str(info.value)
    )
