"""Bad input gives ONE clear line naming what and where, exit code 2.

Every case runs the real command line (``calibrate.cli.program.main``) on a copy of a
small simulated dataset (or the bundled robot's files) broken in one way, and
checks: exit code 2, exactly one stderr line, no traceback, no hang, and the
input files left as they were. docs/reliability.md counts these cases per class.
"""

from __future__ import annotations

import hashlib
import signal
import time
import tracemalloc
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from ipm.camera import CameraModel
from robot_description.urdf import bundled_path

KIDSIZE_URDF = bundled_path("kidsize")
KIDSIZE_CONFIG = KIDSIZE_URDF.with_suffix(".yaml")

#: "billion laughs": 9 levels of 9 aliases, 9^9 = 387 million strings once expanded.
BOMB = 'lol0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n' + "".join(
    f"lol{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 9)
)
RECURSIVE = "loop: &r [1, *r]\n"
DEEP = "deep: " + "[" * 50000 + "]" * 50000 + "\n"
PYTHON_TAG = 'evil: !!python/object/apply:os.system ["touch {sentinel}"]\n'


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(autouse=True)
def deadline() -> Iterator[None]:
    """A hang fails the case instead of the whole run."""

    def expire(signum: int, frame: object) -> None:
        raise TimeoutError("the command hung (over 60 s)")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def digest(folder: Path) -> dict[str, str]:
    """sha256 of every input file below ``folder`` (out/ excluded)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "out" not in p.relative_to(folder).parts
    }


def run_cli(argv: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line_error(code: int, err: str, pattern: str) -> str:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    import re

    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


# ------------------------------------------------------------------------ the commands


def ipm(root: Path, dataset: str = "data") -> list[str]:
    return ["ipm", str(root / dataset), "--out", str(root / "out" / "ground.csv")]


def robot_cmd(root: Path, urdf: str = "robot.urdf", config: str | None = "robot.yaml") -> list[str]:
    argv = ["robot", str(root / urdf)]
    return argv + (["--config", str(root / config)] if config else [])


def apply_cmd(root: Path) -> list[str]:
    return ["apply", str(root / "offsets.yaml"), "--robot", "kidsize", "--out", str(root / "out" / "c.urdf")]  # fmt: skip


# -------------------------------------------------------------------------- breakers


def append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def replace(path: Path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, count))


def write_bytes(path: Path, data: bytes) -> None:
    path.write_bytes(data)


def set_yaml(path: Path, **keys: object) -> None:
    mapping = yaml.safe_load(path.read_text())
    for key, value in keys.items():
        target = mapping
        *parents, last = key.split("__")
        for parent in parents:
            target = target[parent]
        target[last] = value
    path.write_text(yaml.safe_dump(mapping, sort_keys=False))


def edit_csv(path: Path, line: int, column: str, value: str) -> None:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    fields = lines[line - 1].split(",")
    fields[header.index(column)] = value
    lines[line - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


def camera_info_file(root: Path, text: str, name: str = "cam.yaml") -> None:
    """dataset.yaml's camera replaced by ``camera_info: NAME`` holding ``text``."""
    (root / "data" / name).write_text(text)
    mapping = yaml.safe_load((root / "data" / "dataset.yaml").read_text())
    del mapping["camera"]
    mapping["camera_info"] = name
    (root / "data" / "dataset.yaml").write_text(yaml.safe_dump(mapping, sort_keys=False))


ROS_CAMERA = """image_width: 640
image_height: 480
camera_name: cam
camera_matrix: {rows: 3, cols: 3, data: [480.0, 0.0, 319.5, 0.0, 480.0, 239.5, 0.0, 0.0, 1.0]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [-0.25, 0.08, 0.0005, -0.0003, -0.01]}
"""

STORAGE_CAMERA = """%YAML:1.0
---
image_width: {width}
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 480., 0., 319.5, 0., 480., 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: {rows}
   cols: 1
   dt: d
   data: [ {coefficients} ]
{extra}"""


def storage_camera(width: int = 640, fisheye: bool = False, extra: str = "") -> str:
    coefficients = "0.1, 0.01, -0.002, 0.0005" if fisheye else "-0.25, 0.08, 0.0005, -0.0003, -0.01"
    rows = 4 if fisheye else 5
    return STORAGE_CAMERA.format(width=width, rows=rows, coefficients=coefficients, extra=extra)


def loop_urdf(root: Path, kind: str) -> None:
    """robot.urdf with a kinematic loop on the camera path."""
    path = root / "robot.urdf"
    if kind == "second parent":
        # the head gets a second parent: the torso, beside neck_yaw -> neck_pitch
        extra = (
            '  <joint name="head_strut" type="fixed">\n    <parent link="torso"/>\n'
            '    <child link="head"/>\n  </joint>\n</robot>'
        )
    elif kind == "cycle":
        # camera_link -> neck_link closes neck_link -> head -> camera_link; neck_yaw
        # is renamed away so neck_link has one parent: the cycle is all there is
        replace(path, '<child link="neck_link"/>', '<child link="spare"/>')
        extra = (
            '  <link name="spare"/>\n  <joint name="strut" type="fixed">\n'
            '    <parent link="camera_link"/>\n    <child link="neck_link"/>\n  </joint>\n</robot>'
        )
    elif kind == "unknown link":
        extra = (
            '  <joint name="ghost" type="fixed">\n    <parent link="head"/>\n'
            '    <child link="nowhere"/>\n  </joint>\n</robot>'
        )
    else:  # a joint defined twice
        extra = (
            '  <link name="extra"/>\n  <joint name="neck_pitch" type="fixed">\n'
            '    <parent link="head"/>\n    <child link="extra"/>\n  </joint>\n</robot>'
        )
    replace(path, "</robot>", extra)


Case = Callable[[Path], tuple[list[str], str]]


def _bomb_robot(r: Path) -> tuple[list[str], str]:
    append(r / "robot.yaml", BOMB)
    return robot_cmd(r), r"robot.yaml:\d+: YAML expands to more than \d+ values"


def _bomb_dataset(r: Path) -> tuple[list[str], str]:
    append(r / "data" / "dataset.yaml", BOMB)
    return ipm(r), r"dataset.yaml:\d+: YAML expands to more than"


def _bomb_carpet(r: Path) -> tuple[list[str], str]:
    append(r / "data" / "carpet.yaml", BOMB)
    return ipm(r), r"carpet.yaml:\d+: YAML expands to more than"


def _bomb_camera(r: Path) -> tuple[list[str], str]:
    camera_info_file(r, ROS_CAMERA + BOMB)
    return ipm(r), r"cam.yaml:\d+: YAML expands to more than"


def _recursive_alias(r: Path) -> tuple[list[str], str]:
    append(r / "robot.yaml", RECURSIVE)
    return robot_cmd(r), r"robot.yaml:\d+: recursive YAML alias"


def _deep_nesting(r: Path) -> tuple[list[str], str]:
    append(r / "data" / "carpet.yaml", DEEP)
    return ipm(r), r"carpet.yaml: YAML nested deeper than"


BOMBS: dict[str, Case] = {
    "robot-config": _bomb_robot,
    "dataset.yaml": _bomb_dataset,
    "carpet.yaml": _bomb_carpet,
    "camera_info": _bomb_camera,
    "recursive-alias": _recursive_alias,
    "deep-nesting": _deep_nesting,
}


def _yaml_case(file: str, text: str, mode: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        paths = {
            "robot.yaml": (r / "robot.yaml", robot_cmd(r)),
            "dataset.yaml": (r / "data" / "dataset.yaml", ipm(r)),
            "carpet.yaml": (r / "data" / "carpet.yaml", ipm(r)),
            "offsets.yaml": (r / "offsets.yaml", apply_cmd(r)),
        }
        if file == "cam.yaml":
            camera_info_file(r, ROS_CAMERA + text if mode == "append" else text)
            return ipm(r), pattern
        path, argv = paths[file]
        if mode == "append":
            append(path, text)
        else:
            path.write_text(text)
        return argv, pattern

    return case


YAML_ERRORS: dict[str, Case] = {
    "robot-malformed": _yaml_case(
        "robot.yaml", "offsets: [torso_roll\n", "append",
        r"robot.yaml: not valid YAML at line \d+, column \d+: .*flow sequence",
    ),
    "robot-tab-indent": _yaml_case(
        "robot.yaml", "fixed_joints:\n\tneck_yaw: 0.1\n", "append",
        r"robot.yaml: not valid YAML at line 14, column 1: .*tab",
    ),
    "dataset-malformed": _yaml_case(
        "dataset.yaml", "placement: {x: 0\n", "append",
        r"dataset.yaml: not valid YAML at line \d+, column \d+",
    ),
    "dataset-tab-indent": _yaml_case(
        "dataset.yaml", "extra:\n\tvalue: 1\n", "append",
        r"dataset.yaml: not valid YAML at line \d+, column 1: .*tab",
    ),
    "carpet-malformed": _yaml_case(
        "carpet.yaml", "  - {id: 999, x: 0.5\n", "append",
        r"carpet.yaml: not valid YAML at line \d+, column \d+",
    ),
    "camera-tab-indent": _yaml_case(
        "cam.yaml", "extra:\n\tvalue: 1\n", "append",
        r"cam.yaml: not valid YAML at line \d+, column 1: .*tab",
    ),
    "offsets-malformed": _yaml_case(
        "offsets.yaml", "format: [\n", "write",
        r"offsets.yaml: not valid YAML at line 2, column 1",
    ),
    "duplicate-key": _yaml_case(
        "robot.yaml", "camera_frame: head\n", "append", r"robot.yaml:13: duplicate key 'camera_frame'"
    ),
}  # fmt: skip

#: ``!!python/...`` tags: refused by name, and never run (the sentinel is not created).
PYTHON_TAG_FILES = ("robot.yaml", "dataset.yaml", "carpet.yaml", "cam.yaml", "offsets.yaml")


def _encoding_case(file: str, data: Callable[[bytes], bytes], pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        targets = {
            "robot.urdf": (r / "robot.urdf", robot_cmd(r, config=None)),
            "robot.yaml": (r / "robot.yaml", robot_cmd(r)),
            "carpet.yaml": (r / "data" / "carpet.yaml", ipm(r)),
            "dataset.yaml": (r / "data" / "dataset.yaml", ipm(r)),
            "frames.csv": (r / "data" / "frames.csv", ipm(r)),
            "detections.csv": (r / "data" / "detections.csv", ipm(r)),
            "imu.csv": (r / "imu" / "imu.csv", ipm(r, "imu")),
            "offsets.yaml": (r / "offsets.yaml", apply_cmd(r)),
        }
        if file == "cam.yaml":
            camera_info_file(r, ROS_CAMERA)
            path, argv = r / "data" / "cam.yaml", ipm(r)
        else:
            path, argv = targets[file]
        path.write_bytes(data(path.read_bytes()))
        return argv, pattern

    return case


def latin1_comment(raw: bytes) -> bytes:
    """A Latin-1 'é' in a comment on line 3."""
    lines = raw.split(b"\n")
    comment = b"<!-- caf\xe9 -->" if raw.lstrip().startswith(b"<") else b"# caf\xe9"
    return b"\n".join([*lines[:2], comment, *lines[2:]])


def ff_on_line_3(raw: bytes) -> bytes:
    lines = raw.split(b"\n")
    comment = b"<!-- \xff -->" if raw.lstrip().startswith(b"<") else b"# \xff"
    return b"\n".join([*lines[:2], comment, *lines[2:]])


def utf16_without_bom(raw: bytes) -> bytes:
    return raw.decode("utf-8").encode("utf-16-le")


def csv_latin1(raw: bytes) -> bytes:
    """A Latin-1 byte in a CSV cell of line 3."""
    lines = raw.split(b"\n")
    lines[2] = lines[2].replace(b",", b"\xe9,", 1)
    return b"\n".join(lines)


NOT_UTF8 = r"not UTF-8 text \(byte 0x{byte} at line {line}, column \d+\)"
ENCODINGS: dict[str, Case] = {
    "urdf-latin1": _encoding_case("robot.urdf", latin1_comment, r"robot.urdf: " + NOT_UTF8.format(byte="e9", line=3)),
    "urdf-0xff-comment": _encoding_case("robot.urdf", ff_on_line_3, NOT_UTF8.format(byte="ff", line=3)),
    "urdf-utf16-no-bom": _encoding_case("robot.urdf", utf16_without_bom, r"robot.urdf: not UTF-8 text \(byte 0x00 at line 1, column 2; UTF-16 without a byte-order mark\?\)"),
    "config-latin1": _encoding_case("robot.yaml", latin1_comment, r"robot.yaml: " + NOT_UTF8.format(byte="e9", line=3)),
    "config-0xff-comment": _encoding_case("robot.yaml", ff_on_line_3, NOT_UTF8.format(byte="ff", line=3)),
    "config-utf16-no-bom": _encoding_case("robot.yaml", utf16_without_bom, r"robot.yaml: not UTF-8 text \(byte 0x00 at line 1, column 2"),
    "carpet-0xff-comment": _encoding_case("carpet.yaml", ff_on_line_3, r"carpet.yaml: " + NOT_UTF8.format(byte="ff", line=3)),
    "carpet-latin1": _encoding_case("carpet.yaml", latin1_comment, NOT_UTF8.format(byte="e9", line=3)),
    "dataset.yaml-0xff": _encoding_case("dataset.yaml", ff_on_line_3, r"dataset.yaml: " + NOT_UTF8.format(byte="ff", line=3)),
    "frames.csv-latin1": _encoding_case("frames.csv", csv_latin1, r"frames.csv: " + NOT_UTF8.format(byte="e9", line=3)),
    "detections.csv-latin1": _encoding_case("detections.csv", csv_latin1, r"detections.csv: " + NOT_UTF8.format(byte="e9", line=3)),
    "imu.csv-latin1": _encoding_case("imu.csv", csv_latin1, r"imu.csv: " + NOT_UTF8.format(byte="e9", line=3)),
    "camera-0xff": _encoding_case("cam.yaml", ff_on_line_3, r"cam.yaml: " + NOT_UTF8.format(byte="ff", line=3)),
    "offsets-latin1": _encoding_case("offsets.yaml", latin1_comment, r"offsets.yaml: " + NOT_UTF8.format(byte="e9", line=3)),
}  # fmt: skip


def _loop_case(kind: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        loop_urdf(r, kind)
        return robot_cmd(r, config=None), pattern

    return case


URDF_LOOPS: dict[str, Case] = {
    "second-parent": _loop_case(
        "second parent",
        r"robot.urdf: link 'head' is the child of two joints, 'neck_pitch' and 'head_strut'",
    ),
    "cycle": _loop_case("cycle", r"robot.urdf: kinematic loop through links .*neck_link"),
    "unknown-link": _loop_case("unknown link", r"joint 'ghost' <child>: link 'nowhere' does not exist"),
    "duplicate-joint": _loop_case("duplicate joint", r"robot.urdf: two joints are named 'neck_pitch'"),
}  # fmt: skip


def _camera_case(edit: Callable[[Path], None], pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        edit(r)
        return ipm(r), pattern

    return case


IMAGE_SIZES: dict[str, Case] = {
    "inline-width-100000": _camera_case(
        lambda r: set_yaml(r / "data" / "dataset.yaml", camera__width=100000),
        r"camera: width: 100000 px is not an image size \(1 \.\. 20000 px\)",
    ),
    "inline-1e6-x-1": _camera_case(
        lambda r: set_yaml(r / "data" / "dataset.yaml", camera__width=1000000, camera__height=1),
        r"camera: width: 1000000 px is not an image size",
    ),
    "inline-width-1e18": _camera_case(
        lambda r: set_yaml(r / "data" / "dataset.yaml", camera__width=1e18),
        r"camera: width: 1000000000000000000 px is not an image size",
    ),
    "inline-20000-x-20000": _camera_case(
        lambda r: set_yaml(r / "data" / "dataset.yaml", camera__width=20000, camera__height=20000),
        r"20000 x 20000 px is not an image size \(at most 100 Mpx\)",
    ),
    "camera_info-width-100000": _camera_case(
        lambda r: camera_info_file(r, ROS_CAMERA.replace("image_width: 640", "image_width: 100000")),
        r"cam.yaml:1: image_width: 100000 px is not an image size",
    ),
    "filestorage-width-1e6": _camera_case(
        lambda r: camera_info_file(r, storage_camera(width=1000000)),
        r"cam.yaml: image_width: 1000000 px is not an image size",
    ),
}  # fmt: skip


def _config_case(edit: Callable[[Path], None], pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        edit(r)
        return robot_cmd(r), pattern

    return case


ROBOT_CONFIGS: dict[str, Case] = {
    "unknown-keys-int-and-str": _config_case(
        lambda r: append(r / "robot.yaml", "1: a\ncolour: b\nnull: c\n"),
        r"robot.yaml: unknown key\(s\) \['1', 'None', 'colour'\]; valid keys:",
    ),
    "unhashable-key": _config_case(
        lambda r: append(r / "robot.yaml", "? [a, b]\n: 1\n"),
        r"robot.yaml:13: a list cannot be a mapping key",
    ),
    "offsets-empty": _config_case(
        lambda r: append(r / "robot.yaml", "offsets: []\n"),
        r"robot.yaml: key 'offsets' is empty; give at least one offset name or 'auto'",
    ),
    "offsets-unknown-name": _config_case(
        lambda r: append(r / "robot.yaml", "offsets: [torso_roll, neck_rol, neck_pitch]\n"),
        r"robot.yaml: key 'offsets': unknown offset 'neck_rol'",
    ),
    "fixed-joints-nan": _config_case(
        lambda r: replace(r / "robot.yaml", "fixed_joints: {}", "fixed_joints: {l_elbow: .nan}"),
        r"robot.yaml: key 'fixed_joints.l_elbow' must be a finite number",
    ),
    "fixed-joints-not-a-name": _config_case(
        lambda r: replace(r / "robot.yaml", "fixed_joints: {}", "fixed_joints: {1: 0.5}"),
        r"robot.yaml: key 'fixed_joints': 1 is not a joint name",
    ),
    "neck-joints-swapped": _config_case(
        lambda r: (
            replace(r / "robot.yaml", "neck_yaw_joint: neck_yaw", "neck_yaw_joint: NECK"),
            replace(r / "robot.yaml", "neck_pitch_joint: neck_pitch", "neck_pitch_joint: neck_yaw"),
            replace(r / "robot.yaml", "neck_yaw_joint: NECK", "neck_yaw_joint: neck_pitch"),
        ),
        r"key 'neck_yaw_joint': joint 'neck_pitch' turns about \[0, 1, 0\] in the torso frame "
        r"'torso', 90 deg from its z axis \(horizontal\).*swapped\?",
    ),
    "sole-frames-a-string": _config_case(
        lambda r: replace(r / "robot.yaml", "sole_frames: [l_sole, r_sole]", "sole_frames: lr"),
        r"robot.yaml: key 'sole_frames' must be \[left, right\], got 'lr'",
    ),
}  # fmt: skip


def _data_case(dataset: str, edit: Callable[[Path], None], pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        edit(r / dataset)
        return ipm(r, dataset), pattern

    return case


def long_field(d: Path) -> None:
    edit_csv(d / "frames.csv", 4, "stamp", '"' + "1" * 200000 + '"')


def huge_gyro_everywhere(d: Path) -> None:
    lines = (d / "imu.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    for row in rows:
        row[1] = "1e300"
    (d / "imu.csv").write_text(lines[0] + "\n" + "\n".join(",".join(r) for r in rows) + "\n")


DATASETS: dict[str, Case] = {
    "dataset.yaml-unhashable-key": _data_case(
        "data", lambda d: append(d / "dataset.yaml", "? {a: 1}\n: 2\n"),
        r"dataset.yaml:\d+: a dict cannot be a mapping key",
    ),
    "frames.csv-field-over-131072": _data_case(
        "data", long_field, r"frames.csv:4: not a CSV row: field larger than field limit",
    ),
    "imu.csv-every-gyro-1e300": _data_case(
        "imu", huge_gyro_everywhere, r"none of the \d+ samples is finite",
    ),
    "joint-1e308": _data_case(
        "data", lambda d: edit_csv(d / "frames.csv", 5, "neck_yaw", "1e308"),
        r"frames.csv:5: column 'neck_yaw': joint reading 1e\+308 is not a joint position",
    ),
    "pixel-1e308": _data_case(
        "data", lambda d: edit_csv(d / "detections.csv", 6, "u", "1e308"),
        r"detections.csv:6: column 'u/v': pixel \[1e\+308, .*\] is far outside the 640 x 480 image",
    ),
    "pixel-far-outside": _data_case(
        "data", lambda d: edit_csv(d / "detections.csv", 3, "v", "-2000"),
        r"detections.csv:3: column 'u/v': pixel .* is far outside the 640 x 480 image",
    ),
    "frame-id-1e300": _data_case(
        "data", lambda d: edit_csv(d / "detections.csv", 3, "frame", "1e300"),
        r"detections.csv:3: column 'frame': expected an integer",
    ),
}  # fmt: skip


def _camera_model_case(text: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        camera_info_file(r, text)
        return ipm(r), pattern

    return case


CAMERA_FILES: dict[str, Case] = {
    "fisheye_model-2": _camera_model_case(
        storage_camera(fisheye=True, extra="fisheye_model: 2\n"),
        r"cam.yaml: fisheye_model: expected 0 \(plumb_bob\) or 1 \(equidistant\), got 2",
    ),
    "fisheye_model-contradicts": _camera_model_case(
        storage_camera(fisheye=True, extra='fisheye_model: 1\ndistortion_model: "plumb_bob"\n'),
        r"cam.yaml: distortion_model 'plumb_bob' contradicts fisheye_model: 1",
    ),
}  # fmt: skip


def _offsets_case(text: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        (r / "offsets.yaml").write_text(text)
        return apply_cmd(r), pattern

    return case


OFFSETS: dict[str, Case] = {
    "offsets-int-name": _offsets_case(
        "format: ipm-calibration-offsets\nversion: 1\noffsets_deg: {1: 2.0}\n",
        r"offsets.yaml: key 'offsets_deg': 1 is not an offset name",
    ),
    "offsets-1e308-deg": _offsets_case(
        "format: ipm-calibration-offsets\nversion: 1\noffsets_deg: {torso_roll: 1e308}\n",
        r"offsets.yaml: key 'offsets_deg.torso_roll' must be a finite number of degrees",
    ),
}  # fmt: skip

def _config_urdf_missing(r: Path) -> tuple[list[str], str]:
    # apply with only --config: the one command path where the config's own urdf is used
    replace(r / "robot.yaml", "urdf: robot.urdf", "urdf: nothere.urdf")
    argv = ["apply", str(r / "offsets.yaml"), "--config", str(r / "robot.yaml")]
    return argv + ["--out", str(r / "out" / "c.urdf")], (
        r"robot.yaml: key 'urdf': file 'nothere.urdf' not found"
    )


ROBOT_CONFIGS["urdf-missing"] = _config_urdf_missing

#: class name -> cases; docs/reliability.md counts these.
CLASSES: dict[str, dict[str, Case]] = {
    "yaml-bombs": BOMBS,
    "yaml-errors": YAML_ERRORS,
    "encodings": ENCODINGS,
    "urdf-loops": URDF_LOOPS,
    "image-sizes": IMAGE_SIZES,
    "robot-config": ROBOT_CONFIGS,
    "dataset": DATASETS,
    "camera-files": CAMERA_FILES,
    "offsets": OFFSETS,
}
CASES = [
    pytest.param(case, id=f"{cls}:{name}") for cls, cases in CLASSES.items() for name, case in cases.items()
]  # fmt: skip


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize("case", CASES)
def test_bad_input_gives_one_line_and_exit_2(
    case: Case, root: Path, capsys: pytest.CaptureFixture
) -> None:
    argv, pattern = case(root)
    before = digest(root)
    start = time.perf_counter()
    code, _, err = run_cli(argv, capsys)
    assert time.perf_counter() - start < 10.0
    one_line_error(code, err, pattern)
    assert digest(root) == before  # inputs are never modified


@pytest.mark.parametrize("name", list(BOMBS)[:4])
def test_alias_bombs_are_refused_within_1s_and_100mb(
    name: str, root: Path, capsys: pytest.CaptureFixture
) -> None:
    argv, _ = BOMBS[name](root)
    run_cli(argv, capsys)  # warm up: the command's lazy imports are not the bomb's cost
    tracemalloc.start()
    # CPU time of this process: other jobs on a loaded machine do not count
    start = time.process_time()
    try:
        code, _, err = run_cli(argv, capsys)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.process_time() - start < 1.0
    assert peak < 100e6
    one_line_error(code, err, "YAML expands to more than")


@pytest.mark.parametrize("file", PYTHON_TAG_FILES)
def test_python_tags_are_refused_and_never_run(
    file: str, root: Path, capsys: pytest.CaptureFixture
) -> None:
    sentinel = root / "out" / "ran"
    text = PYTHON_TAG.format(sentinel=sentinel)
    argv, _ = _yaml_case(file, text, "append", "")(root)
    code, _, err = run_cli(argv, capsys)
    one_line_error(
        code, err, rf"{file}: not valid YAML at line \d+, column \d+: tag '!!python/object/apply:os.system' is not allowed"
    )  # fmt: skip
    assert not sentinel.exists()


def test_utf16_with_bom_is_decoded(root: Path, capsys: pytest.CaptureFixture) -> None:
    for path in (root / "robot.yaml", root / "robot.urdf"):
        path.write_bytes(path.read_text().encode("utf-16"))  # with BOM
    code, out, err = run_cli(robot_cmd(root), capsys)
    assert code == 0, err
    assert "neck_yaw" in out


def test_nan_and_huge_gyro_samples_are_skipped_and_counted(
    root: Path, capsys: pytest.CaptureFixture, caplog: pytest.LogCaptureFixture
) -> None:
    path = root / "imu" / "imu.csv"
    edit_csv(path, 10, "gyro_x", "nan")
    edit_csv(path, 20, "gyro_y", "1e300")
    edit_csv(path, 30, "accel_z", "-1e200")
    with caplog.at_level("INFO"):
        code, _, err = run_cli(ipm(root, "imu"), capsys)
    assert code == 0, err
    assert "Traceback" not in err
    assert any("skipped 3 of" in r.getMessage() for r in caplog.records), caplog.text


def test_pixels_just_outside_the_image_are_kept_with_a_warning(
    root: Path, capsys: pytest.CaptureFixture, caplog: pytest.LogCaptureFixture
) -> None:
    edit_csv(root / "data" / "detections.csv", 3, "u", "700.0")
    code, _, err = run_cli(ipm(root), capsys)
    assert code == 0, err
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any(
        "detections.csv: 1 of" in w and "outside the 640 x 480 image (first: line 3)" in w
        for w in warnings
    ), warnings


def test_filestorage_fisheye_model_1_is_equidistant(tmp_path: Path) -> None:
    path = tmp_path / "cam.yaml"
    path.write_text(storage_camera(fisheye=True, extra="fisheye_model: 1\n"))
    camera = CameraModel.from_file(path)
    assert camera.distortion_model == "equidistant"
    path.write_text(storage_camera(extra="fisheye_model: 0\n"))
    assert CameraModel.from_file(path).distortion_model == "plumb_bob"


def test_camera_info_without_distortion_model_is_plumb_bob(tmp_path: Path) -> None:
    path = tmp_path / "cam.yaml"
    path.write_text(ROS_CAMERA.replace("distortion_model: plumb_bob\n", ""))
    camera = CameraModel.from_file(path)
    assert camera.distortion_model == "plumb_bob"
    assert np.allclose(camera.distortion, [-0.25, 0.08, 0.0005, -0.0003, -0.01])
    message = "width: 640\nheight: 480\nK: [480.0, 0, 319.5, 0, 480.0, 239.5, 0, 0, 1]\nD: []\n"
    path.write_text(message)
    assert CameraModel.from_file(path).distortion_model == "plumb_bob"


def test_big_images_build_a_bounded_table_quickly() -> None:
    camera = CameraModel(
        10000, 10000, np.array([[5000.0, 0, 4999.5], [0, 5000.0, 4999.5], [0, 0, 1]]),
        distortion=np.array([-0.25, 0.08, 0.0005, -0.0003, -0.01]),
    )  # fmt: skip
    start = time.perf_counter()
    pixels = np.array([[3000.0, 4000.0], [9000.0, 5000.0]])
    xy = camera.undistort(pixels)
    assert time.perf_counter() - start < 15.0
    table = camera._undistorter.plumb_bob_table
    assert table.cells_u * table.cells_v < 100_000
    assert np.allclose(camera.distort(xy), pixels, atol=1e-4)
