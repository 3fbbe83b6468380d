"""write_dataset: an exact round trip, the files of the contract, images and robot files
carried along, nothing written for an invalid dataset."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from tests.calibrate.session.datasets import assert_same, make_dataset


@pytest.mark.parametrize(
    ("corners", "orientation"), [(True, "frames"), (False, "frames"), (True, "imu")]
)
def test_round_trip_is_exact(tmp_path: Path, rng, corners: bool, orientation: str) -> None:
    original = make_dataset(rng, corners=corners, orientation=orientation)
    write_dataset(original, tmp_path / "a")
    loaded = load_dataset(tmp_path / "a")
    assert loaded.root == tmp_path / "a"
    assert_same(original, loaded)
    # ... and again from the loaded copy, to another place (and via dataset.yaml).
    write_dataset(loaded, tmp_path / "b")
    assert_same(original, load_dataset(tmp_path / "b" / "dataset.yaml"))
    assert (tmp_path / "a" / "frames.csv").read_text() == (
        tmp_path / "b" / "frames.csv"
    ).read_text()


def test_written_files_follow_the_contract(written: Path) -> None:
    meta = yaml.safe_load((written / "dataset.yaml").read_text())
    assert meta["format"] == "ipm-calibration-dataset" and meta["version"] == 1
    assert meta["robot"] == {"urdf": "kidsize"}
    assert meta["carpet"] == "carpet.yaml" and (written / "carpet.yaml").is_file()
    assert meta["camera"]["distortion_coefficients"] == [-0.25, 0.07, 1e-05, -0.0005, -0.01]
    assert meta["orientation"] == "frames" and meta["team"] == "ITAndroids"
    header = (written / "frames.csv").read_text().splitlines()[0]
    assert header == "frame,stamp,neck_yaw,neck_pitch,imu_qx,imu_qy,imu_qz,imu_qw,extra_temperature"
    header = (written / "detections.csv").read_text().splitlines()[0]
    assert header == "frame,marker_id,u,v,u0,v0,u1,v1,u2,v2,u3,v3"
    assert not (written / "imu.csv").exists()


def test_images_are_found_and_copied(tmp_path: Path, rng) -> None:
    original = make_dataset(rng, frames=3, detections=5)
    write_dataset(original, tmp_path / "a")
    (tmp_path / "a" / "images").mkdir()
    for frame_id in original.frames.frame_ids:
        (tmp_path / "a" / "images" / f"frame_{frame_id:04d}.png").write_bytes(b"png")
    loaded = load_dataset(tmp_path / "a")
    assert loaded.images == {int(i): f"images/frame_{i:04d}.png" for i in original.frames.frame_ids}
    write_dataset(loaded, tmp_path / "b")
    assert "image" not in (tmp_path / "b" / "frames.csv").read_text().splitlines()[0]
    assert load_dataset(tmp_path / "b").images == loaded.images
    # Explicit paths (not the default names) go to an image column.
    first = int(original.frames.frame_ids[0])
    custom = replace(loaded, images={first: f"images/frame_{first:04d}.png"})
    write_dataset(custom, tmp_path / "c")
    assert (tmp_path / "c" / "frames.csv").read_text().splitlines()[0].endswith(",image")
    assert load_dataset(tmp_path / "c").images == custom.images


def test_relative_robot_files_follow_the_dataset(tmp_path: Path, rng) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "robot.urdf").write_text("<robot name='r'/>")
    write_dataset(replace(make_dataset(rng), robot_urdf="robot.urdf"), tmp_path / "a")
    loaded = load_dataset(tmp_path / "a")
    write_dataset(loaded, tmp_path / "deeper" / "b")
    moved = load_dataset(tmp_path / "deeper" / "b")
    assert moved.resolve(moved.robot_urdf).resolve() == (tmp_path / "a" / "robot.urdf").resolve()


def test_images_dir_copy_needs_a_source(tmp_path: Path, rng) -> None:
    dataset = replace(make_dataset(rng, frames=2, detections=2), images={})
    write_dataset(dataset, tmp_path / "a")
    assert load_dataset(tmp_path / "a").images == {}
    first = int(dataset.frames.frame_ids[0])
    with pytest.raises(DatasetError, match="no directory to copy it from"):
        write_dataset(replace(dataset, images={first: "images/x.png"}), tmp_path / "b")
    shutil.rmtree(tmp_path / "a")


def test_writer_validates(tmp_path: Path, rng) -> None:
    dataset = make_dataset(rng)
    bad = replace(
        dataset,
        detections=replace(dataset.detections, marker_ids=np.full(len(dataset.detections), 300)),
    )
    with pytest.raises(
        DatasetError, match=r"^detections.csv:2: marker_id 300 is not in carpet.yaml"
    ):
        write_dataset(bad, tmp_path)
    assert not (tmp_path / "dataset.yaml").exists()
    with pytest.raises(DatasetError, match="orientation: 'imu' needs imu.csv"):
        write_dataset(replace(dataset, orientation="imu"), tmp_path)
    with pytest.raises(DatasetError, match="metadata key 'camera' is reserved"):
        write_dataset(replace(dataset, metadata={"camera": 1}), tmp_path)
