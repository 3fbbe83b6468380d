"""Marker detection: accuracy on rendered images, dataset detection, CLI and errors."""

from __future__ import annotations

import io
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibrate.cli.program import main
from calibrate.exceptions import DatasetError, DetectionError
from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.targets.carpet.detect import detect_dataset, detect_markers, diagonal_intersection
from calibrate.targets.carpet.layout import Carpet, default_carpet, marker_corners
from calibrate.targets.carpet.render import look_pose, render_frame
from ipm.camera import CameraModel

CAMERA = CameraModel(
    640,
    480,
    np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]),
    "plumb_bob",
    np.array([-0.25, 0.07, 0.0005, -0.0005, -0.01]),
)


def realistic_poses(rng: np.random.Generator, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Camera ~0.45 m high, pitched down 20-60 deg, yaw within +-60 deg, a little roll."""
    return [
        look_pose(
            rng.uniform(0.42, 0.48),
            math.radians(rng.uniform(20, 60)),
            math.radians(rng.uniform(-60, 60)),
            x=rng.normal(0, 0.01),
            y=rng.normal(0, 0.01),
            roll=rng.normal(0, 0.03),
        )
        for _ in range(count)
    ]


def truth(carpet: Carpet, R_world_camera, t_world_camera):
    """Per marker: smallest projected side [px] (0 if not wholly in view) and true centre."""
    sides = np.zeros(len(carpet.markers))
    centres = np.full((len(carpet.markers), 2), np.nan)
    for index, marker in enumerate(carpet.markers):
        corners_world = np.column_stack([marker_corners(marker), np.zeros(4)])
        pixels, valid = CAMERA.project((corners_world - t_world_camera) @ R_world_camera)
        if not valid.all() or not CAMERA.in_image(pixels).all():
            continue
        sides[index] = np.linalg.norm(pixels - np.roll(pixels, -1, axis=0), axis=1).min()
        centre_world = np.array([[marker.x, marker.y, 0.0]])
        centres[index] = CAMERA.project((centre_world - t_world_camera) @ R_world_camera)[0][0]
    return sides, centres


def test_rendered_markers_are_detected_accurately() -> None:
    carpet = default_carpet()
    rng = np.random.default_rng(11)
    wanted = found = 0
    errors = []
    for R_world_camera, t_world_camera in realistic_poses(rng, 16):
        image = render_frame(carpet, CAMERA, R_world_camera, t_world_camera, rng)
        detected = detect_markers(image, carpet)
        sides, centres = truth(carpet, R_world_camera, t_world_camera)
        big = sides >= 16.0
        rows = carpet.index_of(detected.ids)
        # No false positives: every detection is a marker in view.
        assert (sides[rows] > 0).all()
        hit = np.zeros(len(carpet.markers), dtype=bool)
        hit[rows] = True
        wanted += int(big.sum())
        found += int((big & hit).sum())
        keep = big[rows]
        errors.append(detected.centres[keep] - centres[rows[keep]])
    errors = np.concatenate(errors)
    rms = math.sqrt((errors**2).sum(axis=1).mean())
    print(f"detected {found}/{wanted} markers >= 16 px, centre RMS {rms:.3f} px")
    assert wanted > 300
    assert found / wanted >= 0.90
    assert rms <= 0.5


def test_corners_are_in_aruco_order() -> None:
    carpet = default_carpet()
    R_world_camera, t_world_camera = look_pose(0.45, math.radians(40), math.radians(10))
    image = render_frame(carpet, CAMERA, R_world_camera, t_world_camera, np.random.default_rng(0))
    detected = detect_markers(image, carpet)
    assert len(detected) > 20
    for marker_id, corners in zip(detected.ids, detected.corners, strict=True):
        marker = carpet.marker(int(marker_id))
        world = np.column_stack([marker_corners(marker), np.zeros(4)])
        expected, _ = CAMERA.project((world - t_world_camera) @ R_world_camera)
        assert np.linalg.norm(corners - expected, axis=1).max() < 2.5


def test_diagonal_intersection_against_homogeneous_lines() -> None:
    rng = np.random.default_rng(3)
    quads = rng.uniform(0, 100, (50, 4, 2))
    quads[:, 2] = quads[:, 0] + rng.uniform(20, 40, (50, 2))  # keep diagonals crossing
    homogeneous = np.concatenate([quads, np.ones((50, 4, 1))], axis=2)
    diagonal_a = np.cross(homogeneous[:, 0], homogeneous[:, 2])
    diagonal_b = np.cross(homogeneous[:, 1], homogeneous[:, 3])
    point = np.cross(diagonal_a, diagonal_b)
    np.testing.assert_allclose(diagonal_intersection(quads), point[:, :2] / point[:, 2:], rtol=1e-9)
    square = np.array([[[0, 0], [4, 0], [4, 4], [0, 4]]], float)
    np.testing.assert_allclose(diagonal_intersection(square), [[2, 2]])


def test_colour_images_and_unknown_ids() -> None:
    carpet = default_carpet()
    R_world_camera, t_world_camera = look_pose(0.45, math.radians(35), 0.0)
    image = render_frame(carpet, CAMERA, R_world_camera, t_world_camera, np.random.default_rng(0))
    grey = detect_markers(image, carpet)
    colour = detect_markers(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), carpet)
    np.testing.assert_array_equal(grey.ids, colour.ids)
    # A layout with only the even ids: the odd ones seen are left out and counted.
    even = Carpet(carpet.dictionary, carpet.size, tuple(m for m in carpet.markers if m.id % 2 == 0))
    partial = detect_markers(image, even)
    assert set(partial.ids.tolist()) == {i for i in grey.ids.tolist() if i % 2 == 0}
    assert sorted(partial.unknown_ids.tolist()) == sorted(i for i in grey.ids.tolist() if i % 2)


def test_bad_images() -> None:
    carpet = default_carpet()
    with pytest.raises(DetectionError, match="expected an \\(H, W\\) or \\(H, W, 3\\) uint8 image"):
        detect_markers(np.zeros((10, 10), dtype=np.float32), carpet)
    with pytest.raises(DetectionError, match="expected 3 channels, got 4"):
        detect_markers(np.zeros((10, 10, 4), dtype=np.uint8), carpet)
    assert len(detect_markers(np.full((48, 64), 200, dtype=np.uint8), carpet)) == 0


# ------------------------------------------------------------------------ datasets


def rendered_dataset(path: Path, frames: int = 6) -> Path:
    """A dataset directory with rendered images/frame_%04d.png and no detections."""
    carpet = default_carpet()
    rng = np.random.default_rng(21)
    frame_ids = np.arange(frames) + 1
    table = FrameTable(
        frame_ids=frame_ids,
        stamps=frame_ids * 0.1,
        joints={"neck_yaw": np.zeros(frames)},
        imu_quaternions=np.tile([0.0, 0.0, 0.0, 1.0], (frames, 1)),
    )
    dataset = Dataset(
        root=None,
        robot_urdf="kidsize",
        robot_config=None,
        camera=CAMERA,
        carpet=carpet,
        placement=Placement(),
        orientation="frames",
        frames=table,
        detections=Detections.empty(),
    )
    write_dataset(dataset, path)
    (path / "detections.csv").unlink()
    (path / "images").mkdir()
    for frame_id, pose in zip(frame_ids, realistic_poses(rng, frames), strict=True):
        image = render_frame(carpet, CAMERA, *pose, rng)
        cv2.imwrite(str(path / "images" / f"frame_{frame_id:04d}.png"), image)
    return path


def test_detect_dataset_writes_detections(tmp_path: Path) -> None:
    path = rendered_dataset(tmp_path / "ds")
    stream = io.StringIO()
    detections, report = detect_dataset(path, progress=True, stream=stream)
    assert "\rdetect: 6/6 frames (100 %)\n" in stream.getvalue()
    assert report.frames == 6 and report.images == 6 and report.frames_without_image == 0
    assert report.detections == len(detections) > 60
    assert set(detections.frame_ids.tolist()) <= set(range(1, 7))
    loaded = load_dataset(path)
    np.testing.assert_array_equal(loaded.detections.pixels, detections.pixels)
    np.testing.assert_array_equal(loaded.detections.corners, detections.corners)
    # Per frame the same as detecting the image directly.
    image = cv2.imread(str(path / "images" / "frame_0003.png"), cv2.IMREAD_GRAYSCALE)
    direct = detect_markers(image, default_carpet())
    mine = detections.frame_ids == 3
    np.testing.assert_array_equal(detections.marker_ids[mine], direct.ids)
    np.testing.assert_array_equal(detections.pixels[mine], direct.centres)
    # Two worker processes give the same result.
    parallel, _ = detect_dataset(path, workers=2, write=False)
    np.testing.assert_array_equal(parallel.frame_ids, detections.frame_ids)
    np.testing.assert_array_equal(parallel.pixels, detections.pixels)


def test_detect_cli(tmp_path: Path, capsys) -> None:
    path = rendered_dataset(tmp_path / "ds", frames=3)
    assert main(["detect", str(path), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "3 frames, 3 images read" in out and "detections.csv" in out
    assert len(load_dataset(path).detections) > 20


def test_detect_errors(tmp_path: Path, capsys) -> None:
    path = rendered_dataset(tmp_path / "ds", frames=2)
    (path / "images" / "frame_0002.png").write_bytes(b"not a png")
    with pytest.raises(DetectionError, match=r"frame_0002.png: cannot read the image"):
        detect_dataset(path)
    assert main(["detect", str(path)]) == 2
    assert "frame_0002.png: cannot read the image" in capsys.readouterr().err
    (path / "images" / "frame_0002.png").unlink()
    with pytest.raises(DetectionError, match=r"images/frame_0002.png: image not found"):
        detect_dataset(path)
    with pytest.raises(DatasetError, match=r"frames.csv:3: image 'images/frame_0002.png' of frame"):
        load_dataset(path, require_detections=False)
    for image in (path / "images").iterdir():
        image.unlink()
    (path / "images").rmdir()
    with pytest.raises(DetectionError, match="no images: expected an 'images/' directory"):
        detect_dataset(path)
    with pytest.raises(DetectionError, match="workers must be >= 1"):
        detect_dataset(path, workers=0)
