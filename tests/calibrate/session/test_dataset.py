"""Dataset v1: exact round trip, every validation error and its message, loading speed."""

from __future__ import annotations

import re
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.dataset import (
    QUATERNION_TOLERANCE,
    Dataset,
    Detections,
    FrameTable,
    Placement,
    load_dataset,
    write_dataset,
)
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


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240601)


@pytest.fixture
def written(tmp_path: Path, rng: np.random.Generator) -> Path:
    path = tmp_path / "ds"
    write_dataset(make_dataset(rng), path)
    return path


# --------------------------------------------------------------------------- round trip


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


def test_inputs_are_copied_not_shared(rng) -> None:
    joint = np.zeros(3)
    table = FrameTable(np.arange(3), np.arange(3.0), {"j": joint})
    joint[0] = 5.0
    assert table.joints["j"][0] == 0.0
    with pytest.raises(ValueError):
        table.stamps[0] = 1.0


def test_fractional_ids_are_refused() -> None:
    with pytest.raises(DatasetError, match="FrameTable.frame_ids: ids must be integers"):
        FrameTable([1.0, 2.5], [0.0, 1.0], {})
    with pytest.raises(DatasetError, match="Detections.marker_ids: ids must be integers"):
        Detections([1, 2], [3.0, np.nan], np.zeros((2, 2)))
    assert FrameTable([1.0, 2.0], [0.0, 1.0], {}).frame_ids.dtype == np.int64


def test_helpers_index_frames_and_markers(rng) -> None:
    dataset = make_dataset(rng)
    rows = dataset.detection_frame_index()
    np.testing.assert_array_equal(dataset.frames.frame_ids[rows], dataset.detections.frame_ids)
    positions = dataset.marker_positions()
    for marker_id, position in zip(dataset.detections.marker_ids, positions, strict=True):
        marker = dataset.carpet.marker(int(marker_id))
        assert (marker.x, marker.y) == tuple(position)


def test_resolve(written: Path) -> None:
    dataset = load_dataset(written)
    assert dataset.resolve("images/a.png") == written / "images" / "a.png"
    assert dataset.resolve("/abs/x") == Path("/abs/x")
    with pytest.raises(DatasetError, match="no directory"):
        replace(dataset, root=None).resolve("x")


def test_require_joints(written: Path) -> None:
    dataset = load_dataset(written)
    dataset.require_joints(["neck_yaw", "neck_pitch"], {})
    dataset.require_joints(["neck_yaw", "knee"], {"knee": 0.3})
    with pytest.raises(
        DatasetError,
        match=r"frames.csv: missing joint column\(s\) knee, hip; the robot has joints "
        r"neck_yaw, knee, hip; fix them with fixed_joints in the robot config",
    ):
        dataset.require_joints(["neck_yaw", "knee", "hip"], {})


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


def test_blank_lines_keep_line_numbers(written: Path) -> None:
    path = written / "detections.csv"
    lines = path.read_text().splitlines()
    lines.insert(3, "")
    fields = lines[6].split(",")
    fields[1] = "311"
    lines[6] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        DatasetError, match=r"^detections.csv:7: marker_id 311 is not in carpet.yaml"
    ):
        load_dataset(written)


def test_loading_60k_detections(tmp_path: Path, rng) -> None:
    dataset = make_dataset(rng, frames=3000, detections=60000)
    write_dataset(dataset, tmp_path / "big")
    start = time.perf_counter()
    loaded = load_dataset(tmp_path / "big")
    elapsed = time.perf_counter() - start
    print(f"load_dataset: 3000 frames, 60000 detections in {elapsed:.3f} s")
    assert len(loaded.detections) == 60000 and len(loaded.frames) == 3000
    np.testing.assert_array_equal(loaded.detections.corners, dataset.detections.corners)


# ---------------------------------------------------------------------------- errors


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


@pytest.mark.parametrize(
    ("line", "column", "value", "message"),
    [
        (5, "neck_yaw", "abc", r"^frames.csv:5: column 'neck_yaw': expected a number, got 'abc'"),
        (6, "neck_pitch", "nan", r"^frames.csv:6: column 'neck_pitch': non-finite value"),
        (7, "stamp", "inf", r"^frames.csv:7: column 'stamp': non-finite value"),
        (8, "frame", "2.5", r"^frames.csv:8: column 'frame': expected an integer, got '2.5'"),
        (3, "imu_qw", "", r"^frames.csv:3: column 'imu_qw': expected a number, got ''"),
    ],
)
def test_frames_cell_errors(
    written: Path, line: int, column: str, value: str, message: str
) -> None:
    edit_line(written / "frames.csv", line, column, value)
    expect(written, message)


def test_frames_duplicate_ids(written: Path) -> None:
    path = written / "frames.csv"
    first = path.read_text().splitlines()[1].split(",")[0]
    edit_line(path, 9, "frame", first)
    expect(
        written,
        rf"^frames.csv:9: duplicate frame id {first} \(also on line 2\); frame ids must be unique",
    )


def test_quaternion_errors(written: Path) -> None:
    path = written / "frames.csv"
    for column in ("imu_qx", "imu_qy", "imu_qz", "imu_qw"):
        edit_line(path, 4, column, "0.0")
    expect(written, r"^frames.csv:4: imu_qx..imu_qw is the zero quaternion")
    edit_line(path, 4, "imu_qw", "0.99")
    expect(
        written,
        rf"^frames.csv:4: imu_qx..imu_qw has norm 0.99; expected a unit quaternion "
        rf"\(\| \|q\| - 1 \| <= {QUATERNION_TOLERANCE:g}\)",
    )
    edit_line(path, 4, "imu_qw", "1.0005")  # within the tolerance
    load_dataset(written)


def test_frames_structure_errors(written: Path) -> None:
    path = written / "frames.csv"
    text = path.read_text()
    path.write_text(text.replace("imu_qz,", "q_z,", 1))
    expect(written, r"^frames.csv:1: incomplete quaternion: missing column\(s\) imu_qz")
    path.write_text(text.replace("stamp,", "time,", 1))
    expect(written, r"^frames.csv:1: missing required column 'stamp'")
    path.write_text(text.replace("neck_pitch,", "neck_yaw,", 1))
    expect(written, r"^frames.csv:1: duplicate column\(s\) neck_yaw")
    lines = text.splitlines()
    lines[10] += ",1.0"
    path.write_text("\n".join(lines) + "\n")
    expect(written, r"^frames.csv:11: 10 fields, expected 9")
    path.write_text(lines[0] + "\n")
    expect(written, r"^frames.csv: no frames after the header")


@pytest.mark.parametrize(
    ("line", "column", "value", "message"),
    [
        (1207, "marker_id", "311", r"^detections.csv:1207: marker_id 311 is not in carpet.yaml"),
        (20, "frame", "99999", r"^detections.csv:20: frame 99999 is not in frames.csv"),
        (30, "u", "x1", r"^detections.csv:30: column 'u': expected a number, got 'x1'"),
        (31, "v", "nan", r"^detections.csv:31: column 'u/v': non-finite value"),
        (32, "u3", "-inf", r"^detections.csv:32: column 'u0..v3': non-finite value"),
        (
            33,
            "marker_id",
            "4.5",
            r"^detections.csv:33: column 'marker_id': expected an integer, got 4.5",
        ),
    ],
)
def test_detections_cell_errors(
    tmp_path: Path, rng, line: int, column: str, value: str, message: str
) -> None:
    write_dataset(make_dataset(rng, detections=1500), tmp_path)
    edit_line(tmp_path / "detections.csv", line, column, value)
    expect(tmp_path, message)


def test_detections_structure_errors(written: Path) -> None:
    path = written / "detections.csv"
    text = path.read_text()
    path.write_text(text.replace("u,v,", "x,v,", 1))
    expect(written, r"^detections.csv:1: missing required column 'u'")
    path.write_text(text.replace(",v3", ",w3", 1))
    expect(written, r"^detections.csv:1: incomplete corners: missing column\(s\) v3")
    path.write_text(text.replace("frame,", "frame,score,", 1))
    expect(written, r"^detections.csv:1: unknown column\(s\) score; valid columns: frame,marker_id")
    lines = text.splitlines()
    lines[4] = ",".join(lines[4].split(",")[:-1])
    path.write_text("\n".join(lines) + "\n")
    expect(written, r"^detections.csv:5: 11 fields, expected 12")
    path.write_text(lines[0] + "\n")
    assert len(load_dataset(written).detections) == 0  # allowed: nothing detected


def test_imu_errors(tmp_path: Path, rng) -> None:
    write_dataset(make_dataset(rng, orientation="imu"), tmp_path)
    path = tmp_path / "imu.csv"
    good = path.read_text()
    lines = good.splitlines()
    lines[5], lines[6] = lines[6], lines[5]
    path.write_text("\n".join(lines) + "\n")
    expect(tmp_path, r"^imu.csv:7: stamp .* is not after the previous stamp")
    path.write_text("\n".join(good.splitlines()[:20]) + "\n")  # ends at 1.4 s
    expect(
        tmp_path, r"^frames.csv:\d+: stamp .* is outside the IMU samples .* must cover every frame"
    )
    path.write_text(good.replace("gyro_x", "gx", 1))
    expect(tmp_path, r"^imu.csv:1: missing column\(s\) gyro_x")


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


def test_error_messages_are_shown_by_the_cli_style(written: Path) -> None:
    # Messages name the file without the directory prefix noise and contain no repr junk.
    edit_line(written / "detections.csv", 10, "marker_id", "311")
    with pytest.raises(DatasetError) as info:
        load_dataset(written)
    assert re.fullmatch(
        r"detections.csv:10: marker_id 311 is not in carpet.yaml \(1 .*\)", str(info.value)
    )


def test_images_dir_copy_needs_a_source(tmp_path: Path, rng) -> None:
    dataset = replace(make_dataset(rng, frames=2, detections=2), images={})
    write_dataset(dataset, tmp_path / "a")
    assert load_dataset(tmp_path / "a").images == {}
    first = int(dataset.frames.frame_ids[0])
    with pytest.raises(DatasetError, match="no directory to copy it from"):
        write_dataset(replace(dataset, images={first: "images/x.png"}), tmp_path / "b")
    shutil.rmtree(tmp_path / "a")
