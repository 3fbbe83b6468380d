"""Fuzz every input loader: whatever the bytes, only ipmcal's own errors come out.

Each loader reads a valid file mutated by hypothesis (bytes replaced, inserted
or deleted, numbers swapped for absurd ones, YAML/XML/CSV syntax tokens
spliced in). It may accept the file or raise an ``IpmcalError`` subclass
(which the CLI prints as one line, exit code 2); anything else (KeyError,
TypeError, RecursionError, a numpy error, a hang) fails the test. 2000 examples
per loader, derandomized so CI runs are reproducible.
"""

from __future__ import annotations

import functools
import random
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calibrate.session.checks import validate_detections, validate_frames
from calibrate.session.csv_reader import read_detections, read_frames
from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.targets.carpet.layout import Carpet, default_carpet, load_carpet
from estimation.imu_log import ImuSamples, read_imu_csv
from ipm.camera import CameraModel
from robot_description.config import load_config
from robot_description.offsets import read_offsets
from robot_description.plumbing.errors import IpmcalError
from robot_description.urdf import UrdfTree, bundled_path, read_urdf

FUZZ = settings(
    max_examples=2000,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

#: Tokens that break parsers and validators: YAML/XML/CSV syntax, absurd numbers,
#: aliases, tags, bad encodings.
TOKENS = [
    b"", b" ", b"\t", b"\n", b"\r", b",", b":", b": ", b"- ", b"[", b"]", b"{", b"}", b"'", b'"',
    b"#", b"?", b"&a ", b"*a", b"&a [*a] ", b"!!python/object:os.system ", b"!!binary ", b"<<: ",
    b"nan", b".nan", b"inf", b"-.inf", b"1e308", b"-1e308", b"1e999", b"1e18", b"0", b"-0", b"-1",
    b"99999999999999999999", b"0x10", b"1_0", b"true", b"null", b"~", b"[]", b"{}", b"[1, [2]]",
    b"\xff", b"\x00", b"\xc3", b"\xef\xbb\xbf", b"<", b">", b"/>", b"</robot>", b"<joint ",
    b"<link name=\"x\"/>", b"<!ENTITY ", b"&amp;", b'"' * 3, b"%YAML:1.0", b"!!opencv-matrix",
    b"!!float ", b"!!int ", b"!!timestamp ", b"!!bool ", b"!!float abc", b"!!int 0x",
    b"!!timestamp 2001-13-45", b"!!bool maybe", b"!!str ", b"!!null ", b"!!set ", b"!!omap ",
]  # fmt: skip
#: Typed YAML values: tags whose constructors raise ValueError / KeyError /
#: OverflowError on these texts, and texts they accept.
TAGS = [b"!!float", b"!!int", b"!!timestamp", b"!!bool", b"!!str", b"!!null", b"!!binary",
        b"!!seq", b"!!map", b"!!set", b"!!omap", b"!!pairs", b"!!merge", b"!!value"]  # fmt: skip
TYPED_TEXTS = [
    b"abc", b"0x", b"0b2", b"0o9", b"1e999", b"-", b".", b"2001-13-45", b"2001-02-30",
    b"2001-01-01 25:00:00", b"maybe", b"1_0", b"9" * 401, b"''", b"[]", b"{}", b"@@@", b"7.0",
    b"0", b"yes", b"",
]  # fmt: skip
NUMBERS = [
    b"nan", b"inf", b"-inf", b"1e308", b"-1e308", b"1e999", b"1e18", b"100000", b"0", b"-0",
    b"-1", b"1.5", b"0.5", b"3", b"99999999999999999999", b"1e-320", b"", b"x",
]  # fmt: skip
#: A small robot with the bundled robot's frame and joint names (kidsize.yaml fits it).
SMALL_URDF = """<?xml version="1.0"?>
<robot name="small">
  <link name="torso"/>
  <link name="imu_link"/>
  <link name="neck_link"/>
  <link name="head"/>
  <link name="camera_link"/>
  <link name="camera_optical"/>
  <link name="l_sole"/>
  <link name="r_sole"/>
  <joint name="imu_joint" type="fixed">
    <parent link="torso"/><child link="imu_link"/><origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <joint name="neck_yaw" type="revolute">
    <parent link="torso"/><child link="neck_link"/><origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="neck_pitch" type="revolute">
    <parent link="neck_link"/><child link="head"/><origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="head"/><child link="camera_link"/><origin xyz="0.03 0 0.03" rpy="0 0 0"/>
  </joint>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_link"/><child link="camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963 0 -1.5707963"/>
  </joint>
  <joint name="l_leg" type="fixed">
    <parent link="torso"/><child link="l_sole"/><origin xyz="0 0.05 -0.4" rpy="0 0 0"/>
  </joint>
  <joint name="r_leg" type="fixed">
    <parent link="torso"/><child link="r_sole"/><origin xyz="0 -0.05 -0.4" rpy="0 0 0"/>
  </joint>
</robot>
"""
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


_SPLICES = ("number", "number", "replace", "insert", "delete", "bytes", "line")


def mutate(base: bytes, numbers: list[tuple[int, int]], seed: int) -> bytes:
    """``base`` with 1..4 edits (mostly one) chosen by ``seed``: numbers swapped for absurd ones,
    tokens spliced in, bytes deleted, a line repeated.

    Hypothesis draws only the seed (drawing every edit from hypothesis costs ~2 ms
    an example; this ~0.5 ms), so 2000 examples stay within seconds.
    """
    rng = random.Random(seed)
    edits = [rng.choice(_SPLICES) for _ in range(rng.choice((1, 1, 1, 2, 2, 3, 4)))]
    data = bytearray(base)
    # number swaps first, from the end, so that the spans found in ``base`` stay valid
    swaps = sorted(
        (rng.choice(numbers) for kind in edits if kind == "number" and numbers), reverse=True
    )
    for start, end in dict.fromkeys(swaps):
        data[start:end] = rng.choice(NUMBERS)
    for kind in edits:
        if kind == "number":
            continue
        pos = rng.randint(0, len(data))
        length = rng.randint(0, 12)
        if kind == "line":
            lines = bytes(data).split(b"\n")
            k = rng.randrange(len(lines))
            lines.insert(k, lines[rng.randrange(len(lines))])
            data = bytearray(b"\n".join(lines))
        elif kind == "insert":
            data[pos:pos] = rng.choice(TOKENS)
        elif kind == "delete":
            del data[pos : pos + length]
        elif kind == "bytes":
            data[pos : pos + length] = rng.randbytes(rng.randint(0, 6))
        else:
            data[pos : pos + length] = rng.choice(TOKENS)
    return bytes(data)


_SCALAR = re.compile(rb"(?<=: )[^\s,\]\}#][^,\]\}\n#]*|-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def mutate_typed(base: bytes, scalars: list[tuple[int, int]], seed: int) -> bytes:
    """``base`` with 1..3 of its scalar values replaced by ``TAG TEXT`` (``!!float abc``)."""
    rng = random.Random(seed)
    data = bytearray(base)
    for start, end in sorted({rng.choice(scalars) for _ in range(rng.choice((1, 1, 2, 3)))})[::-1]:
        text = rng.choice(TYPED_TEXTS) if rng.random() < 0.7 else bytes(data[start:end])
        data[start:end] = rng.choice(TAGS) + b" " + text
    return bytes(data)


def only_ipmcal_errors(load: Callable[[], Any]) -> None:
    try:
        load()
    except IpmcalError:
        pass


# ----------------------------------------------------------------------------- inputs


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny dataset (3 markers, 3 frames, imu.csv) and copies of the robot files."""
    root = tmp_path_factory.mktemp("fuzz")
    full = default_carpet()
    carpet = Carpet(dictionary=full.dictionary, size=full.size, markers=full.markers[:3])
    camera = CameraModel(
        640, 480, np.array([[480.0, 0, 319.5], [0, 480.0, 239.5], [0, 0, 1]]),
        distortion=np.array([-0.25, 0.08, 0.0005, -0.0003, -0.01]),
    )  # fmt: skip
    stamps = np.array([1.0, 1.1, 1.2])
    frames = FrameTable(
        frame_ids=np.array([0, 1, 2]),
        stamps=stamps,
        joints={"neck_yaw": np.array([0.1, -0.2, 0.3]), "neck_pitch": np.array([0.4, 0.5, 0.6])},
        imu_quaternions=np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)),
    )
    detections = Detections(
        frame_ids=np.array([0, 1, 2, 2]),
        marker_ids=carpet.ids[[0, 1, 2, 0]],
        pixels=np.array([[100.5, 200.25], [320.0, 240.0], [50.0, 400.0], [600.0, 30.0]]),
        corners=np.tile(np.array([[0.0, 0], [10, 0], [10, 10], [0, 10]]), (4, 1, 1)) + 100.0,
    )
    t = np.linspace(0.9, 1.3, 9)
    imu = ImuSamples(t, np.full((9, 3), 0.01), np.tile([0.0, 0.0, 9.81], (9, 1)))
    dataset = Dataset(
        root=None, robot_urdf="kidsize", robot_config=None, camera=camera, carpet=carpet,
        placement=Placement(), orientation="frames", frames=frames, detections=detections,
        imu=imu,
    )  # fmt: skip
    write_dataset(dataset, root / "data")
    # dataset.yaml's fuzz gets the carpet inline: its keys are fuzzed too, and one
    # file fewer to read keeps 2000 loads within seconds
    inline = yaml.safe_load((root / "data" / "dataset.yaml").read_text())
    inline["carpet"] = carpet.to_mapping()
    (root / "data_inline").mkdir()
    for name in ("frames.csv", "detections.csv", "imu.csv"):
        shutil.copy(root / "data" / name, root / "data_inline" / name)
    text = yaml.safe_dump(inline, sort_keys=False, default_flow_style=None)
    (root / "data_inline" / "dataset.yaml").write_text(text)
    (root / "robot.urdf").write_text(SMALL_URDF)
    config = bundled_path("kidsize").with_suffix(".yaml").read_text()
    (root / "robot.yaml").write_text(config.replace("urdf: kidsize.urdf", "urdf: robot.urdf"))
    (root / "offsets.yaml").write_text(
        "format: ipm-calibration-offsets\nversion: 1\n"
        "offsets_deg: {torso_roll: 7.0, neck_yaw: -1.4, 'joint:neck_pitch': 0.5}\n"
    )
    (root / "ros_camera.yaml").write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: cam\n"
        "camera_matrix: {rows: 3, cols: 3, data: [480.0, 0.0, 319.5, 0.0, 480.0, 239.5, 0, 0, 1]}\n"
        "distortion_model: plumb_bob\n"
        "distortion_coefficients: {rows: 1, cols: 5, data: [-0.25, 0.08, 0.0005, -0.0003, -0.01]}\n"
    )
    (root / "storage_camera.yaml").write_text(
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
        "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
        "   data: [ 480., 0., 319.5, 0., 480., 239.5, 0., 0., 1. ]\n"
        "distortion_coefficients: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n"
        "   data: [ 0.1, 0.01, -0.002, 0.0005 ]\nfisheye_model: 1\n"
    )
    load_dataset(root / "data", check_images=False)  # the unmutated inputs are valid
    load_dataset(root / "data_inline", check_images=False)
    load_config(root / "robot.yaml")
    return root


class Scratch:
    """A copy of the inputs that one loader's examples overwrite in turn."""

    def __init__(self, folder: Path, tmp: Path) -> None:
        self.root = tmp
        if not (tmp / "data").exists():
            shutil.copytree(folder, tmp, dirs_exist_ok=True)
        self.folder = folder

    def put(self, relative: str, data: bytes) -> Path:
        path = self.root / relative
        path.write_bytes(data)
        return path


def original(folder: Path, relative: str) -> bytes:
    return (folder / relative).read_bytes()


def scratch(folder: Path, name: str) -> Scratch:
    tmp = folder.parent / f"{folder.name}-{name}"
    tmp.mkdir(exist_ok=True)
    return Scratch(folder, tmp)


# ------------------------------------------------------------------------------ tests
# One test per loader: hypothesis draws from the file's own bytes, so each test
# builds its strategy from the fixture inside (st.data()).


def _fuzz(folder: Path, name: str, relative: str, load: Callable[[Path], Any]) -> None:
    box = scratch(folder, name)
    base = original(folder, relative)
    numbers = [m.span() for m in _NUMBER.finditer(base)]

    @FUZZ
    @given(st.integers(0, 2**64 - 1))
    def run(seed: int) -> None:
        path = box.put(relative, mutate(base, numbers, seed))
        only_ipmcal_errors(lambda: load(path))

    try:
        run()
    finally:
        box.put(relative, base)


def _urdf(path: Path) -> None:
    text, robot = read_urdf(path)
    tree = UrdfTree.from_element(robot, str(path))
    for link in tree.links[:: max(1, len(tree.links) // 8)]:
        tree.path_from_root(link)


def _dataset(path: Path) -> None:
    load_dataset(path.parent, check_images=False)


def _frames(path: Path) -> None:
    frames = read_frames(path)
    validate_frames(frames.table, frames.lines)


def _detections(path: Path) -> None:
    # the frames, carpet and camera of the unmutated dataset, as load_dataset has them
    reference = _reference(path.parents[1] / "data")
    detections, lines = read_detections(path)
    validate_detections(
        detections, reference.frames, reference.carpet, lines, "carpet.yaml",
        camera=reference.camera,
    )  # fmt: skip


@functools.cache
def _reference(folder: Path) -> Dataset:
    return load_dataset(folder, check_images=False)


def _camera(path: Path) -> None:
    CameraModel.from_file(path)


LOADERS: dict[str, tuple[str, Callable[[Path], Any]]] = {
    "urdf": ("robot.urdf", _urdf),
    "robot-config": ("robot.yaml", lambda p: load_config(p)),
    "dataset.yaml": ("data_inline/dataset.yaml", _dataset),
    "frames.csv": ("data/frames.csv", _frames),
    "detections.csv": ("data/detections.csv", _detections),
    "imu.csv": ("data/imu.csv", lambda p: read_imu_csv(p).finite_mask()),
    "carpet.yaml": ("data/carpet.yaml", lambda p: load_carpet(p)),
    "ros-camera": ("ros_camera.yaml", _camera),
    "filestorage-camera": ("storage_camera.yaml", _camera),
    "offsets": ("offsets.yaml", lambda p: read_offsets(p)),
}


@pytest.mark.parametrize("loader", list(LOADERS))
def test_loader_raises_only_ipmcal_errors(loader: str, folder: Path) -> None:
    relative, load = LOADERS[loader]
    _fuzz(folder, loader, relative, load)


#: The YAML readers (one shared loader, robot_description.plumbing.safe_yaml.parse_yaml) and how many
#: typed-value examples each: fewer than the byte fuzz's 2000 (which splices typed tags
#: too), as every example here reaches a constructor.
YAML_LOADERS = ("robot-config", "dataset.yaml", "carpet.yaml", "ros-camera", "offsets")
TYPED_EXAMPLES = 300


@pytest.mark.parametrize("loader", YAML_LOADERS)
def test_typed_yaml_values_raise_only_ipmcal_errors(loader: str, folder: Path) -> None:
    relative, load = LOADERS[loader]
    box = scratch(folder, f"typed-{loader}")
    base = original(folder, relative)
    scalars = [m.span() for m in _SCALAR.finditer(base)]
    assert len(scalars) >= 5, scalars
    refused = []

    @settings(FUZZ, max_examples=TYPED_EXAMPLES)
    @given(st.integers(0, 2**64 - 1))
    def run(seed: int) -> None:
        path = box.put(relative, mutate_typed(base, scalars, seed))
        try:
            load(path)
        except IpmcalError as error:
            refused.append(str(error))

    try:
        run()
    finally:
        box.put(relative, base)
    # the typed values reach the constructors: many are refused, by line, as one line
    typed = [m for m in refused if "is not a valid !!" in m]
    assert typed, refused[:5]
    assert all("\n" not in m for m in refused)
