"""Inputs that must not give a wrong answer with exit code 0, and errors that must name
what and where.

Each case runs the real command line (``calibrate.cli.program.main``) on a copy of the
small simulated datasets of tests/cli/test_bad_input.py, broken in one way.
Bad input: exit code 2, one stderr line naming what and where, no traceback,
inputs unchanged. Counted skips: exit code 0 and the count in the summary /
report. docs/reliability.md counts these cases per class.
"""

from __future__ import annotations

import errno
import logging
import os
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest

from robot_description.exceptions import UrdfParseError
from robot_description.urdf import UrdfTree, read_urdf
from tests.cli.test_bad_input import (  # noqa: F401 - deadline: the autouse fixture
    KIDSIZE_URDF,
    ROS_CAMERA,
    append,
    apply_cmd,
    camera_info_file,
    deadline,
    digest,
    edit_csv,
    ipm,
    one_line_error,
    replace,
    robot_cmd,
    run_cli,
)

Case = Callable[[Path], tuple[list[str], str]]
OFFSETS_HEAD = "format: ipm-calibration-offsets\nversion: 1\n"


def calibrate_cmd(r: Path, dataset: str = "data", *extra: str) -> list[str]:
    return ["calibrate", str(r / dataset), "--out", str(r / "out" / "cal"), *extra]


def set_column(path: Path, column: str, value: str, rows: range | tuple[int, ...] | None = None) -> None:
    """Set ``column`` of the data rows ``rows`` (1-based data rows; default all) of a CSV."""
    lines = path.read_text().splitlines()
    index = lines[0].split(",").index(column)
    for row in range(1, len(lines)) if rows is None else rows:
        fields = lines[row].split(",")
        fields[index] = value
        lines[row] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


def urdf_and_config(r: Path, old: str, new: str) -> list[str]:
    """robot.urdf edited (``old`` -> ``new``); the robot command on it with robot.yaml."""
    replace(r / "robot.urdf", old, new)
    return robot_cmd(r)


def yaml_file(r: Path, file: str) -> tuple[Path, list[str]]:
    """Path and command of each YAML reader: robot config, dataset.yaml, carpet.yaml,
    offsets file, camera_info file."""
    if file == "cam.yaml":
        camera_info_file(r, ROS_CAMERA)
        return r / "data" / "cam.yaml", ipm(r)
    return {
        "robot.yaml": (r / "robot.yaml", robot_cmd(r)),
        "dataset.yaml": (r / "data" / "dataset.yaml", ipm(r)),
        "carpet.yaml": (r / "data" / "carpet.yaml", ipm(r)),
        "offsets.yaml": (r / "offsets.yaml", apply_cmd(r)),
    }[file]


YAML_FILES = ("robot.yaml", "dataset.yaml", "carpet.yaml", "offsets.yaml", "cam.yaml")


def _duplicate_key(file: str) -> Case:
    # a key the file already has, once more at the top level
    key = {"robot.yaml": "torso_frame: torso", "dataset.yaml": "orientation: frames",
           "carpet.yaml": "dictionary: DICT_4X4_1000", "offsets.yaml": "version: 1",
           "cam.yaml": "image_width: 640"}[file]  # fmt: skip

    def case(r: Path) -> tuple[list[str], str]:
        path, argv = yaml_file(r, file)
        append(path, key + "\n")
        return argv, rf"{file}:\d+: duplicate key '{key.split(':')[0]}'"

    return case


def _typed_value(file: str, tag: str, text: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        path, argv = yaml_file(r, file)
        append(path, f"typed_value: {tag} {text}\n")
        return argv, rf"{file}:\d+: value '{text}' is not a valid {tag} \({pattern}"

    return case


TYPED = (
    ("!!float", "abc", "could not convert"),
    ("!!int", "abc", "invalid literal"),
    ("!!timestamp", "2001-13-45", "month must be in 1..12"),
)


def _version_true(file: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        path, argv = yaml_file(r, file)
        text = path.read_text()
        if "version: 1" not in text:  # carpet.yaml inline style
            text = text.replace("version:", "version: true #", 1)
        path.write_text(text.replace("version: 1", "version: true", 1))
        return argv, r"version.*(must be|expected).*\b1\b.*, got True"

    return case


def _offsets_file(text: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        (r / "offsets.yaml").write_text(OFFSETS_HEAD + text)
        return apply_cmd(r), pattern

    return case


def _config(old: str, new: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        replace(r / "robot.yaml", old, new)
        return robot_cmd(r), pattern

    return case


def _urdf(old: str, new: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        return urdf_and_config(r, old, new), pattern

    return case


def _usable_share(*extra: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        replace(r / "data" / "dataset.yaml", "distortion_coefficients: [-0.25", "distortion_coefficients: [-1000.0")
        return calibrate_cmd(r, "data", *extra), (
            r"only \d+ of 1370 detections usable \(\d+\.\d %; \d+ miss the ground, \d+ outliers\): "
            r"a calibration needs at least 25 %"
        )

    return case


def _knee_in_every_frame(command: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        set_column(r / "data" / "frames.csv", "l_knee", "10.0")
        argv = calibrate_cmd(r, "data", "--no-report") if command == "calibrate" else ipm(r)
        return argv, (
            r"frames.csv: 30 of 30 frames read joints beyond their URDF limits \(l_knee 30; more "
            r"than 10 %\): joint 'l_knee' reads 10 rad in frame 0, beyond its URDF <limit> \[0, 2.6\]"
        )

    return case


def _floating(joint: str, kind: str, key: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        text = (r / "robot.urdf").read_text()
        start = text.index(f'<joint name="{joint}" type="')
        end = text.index('"', start + len(f'<joint name="{joint}" type="'))
        (r / "robot.urdf").write_text(text[: start] + f'<joint name="{joint}" type="{kind}' + text[end:])
        return robot_cmd(r), (
            rf"robot.yaml: key '{key}': joint '{joint}' between 'torso' and '\w+' is {kind}: one "
            r"frames.csv column cannot drive it"
        )

    return case


def _apply_implausible(degrees: str, pattern: str) -> Case:
    def case(r: Path) -> tuple[list[str], str]:
        (r / "offsets.yaml").write_text(OFFSETS_HEAD + f"offsets_deg: {{torso_roll: {degrees}}}\n")
        return apply_cmd(r), pattern

    return case


def _coverage(r: Path) -> tuple[list[str], str]:
    set_column(r / "imu" / "frames.csv", "stamp", "500.0", (5,))
    return ipm(r, "imu"), r"frames.csv:6: stamp 500.0 is outside the IMU samples \(0.0 \.\. [\d.]+ s in imu.csv\)"


def _zero_accel(r: Path) -> tuple[list[str], str]:
    for column in ("accel_x", "accel_y", "accel_z"):
        set_column(r / "imu" / "imu.csv", column, "0")
    return ipm(r, "imu"), r"imu.csv: the accelerometer reads \[0.0, 0.0, 0.0\] m/s\^2 .* no gravity"


def _offset_conflict(r: Path) -> tuple[list[str], str]:
    argv = calibrate_cmd(r, "data", "--no-report", "--config", str(r / "robot.yaml"))
    return argv + ["--offsets", "neck_yaw,joint:neck_yaw"], (
        r"robot.yaml: offsets 'neck_yaw' and 'joint:neck_yaw' both act on joint 'neck_yaw'"
    )


def _config_urdf_of_its_own(r: Path) -> tuple[list[str], str]:
    # no URDF argument: the config's own urdf is checked (not the bundled kidsize)
    replace(r / "robot.yaml", "urdf: robot.urdf", "urdf: op3.urdf")
    return ["robot", "--config", str(r / "robot.yaml")], (
        r"robot.yaml: key 'urdf': file 'op3.urdf' not found"
    )


def _urdfdom_rejects(r: Path) -> tuple[list[str], str]:
    text = (r / "robot.urdf").read_text()
    start = text.index('<mass value="') + len('<mass value="')
    (r / "robot.urdf").write_text(text[:start] + "abc" + text[text.index('"', start) :])
    line = (r / "robot.urdf").read_text()[:start].count("\n") + 1
    return robot_cmd(r, config=None), rf"robot.urdf:{line}: urdfdom cannot load the URDF: .*mass \[abc\]"


def _xacro_include_latin1(r: Path) -> tuple[list[str], str]:
    (r / "inc.xacro").write_bytes(
        b'<?xml version="1.0"?>\n<robot xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
        b'  <!-- caf\xe9 -->\n  <link name="other"/>\n</robot>\n'
    )
    (r / "robot.urdf.xacro").write_text(
        '<?xml version="1.0"?>\n<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="r">\n'
        '  <xacro:include filename="inc.xacro"/>\n  <link name="base"/>\n</robot>\n'
    )
    return ["robot", str(r / "robot.urdf.xacro")], (
        r"inc.xacro:3: not UTF-8 text \(byte 0xe9 at line 3, column 11\); save it as UTF-8 "
        r"\(included from .*robot.urdf.xacro\)"
    )


WRONG_RESULTS: dict[str, Case] = {
    "usable-share-no-report": _usable_share("--no-report"),
    "usable-share-report": _usable_share(),
    "knee-beyond-limit-calibrate": _knee_in_every_frame("calibrate"),
    "knee-beyond-limit-ipm": _knee_in_every_frame("ipm"),
    "sole-on-the-head": _config(
        "sole_frames: [l_sole, r_sole]", "sole_frames: [head, r_sole]",
        r"robot.yaml: key 'sole_frames': 'head' is not the lowest point of its leg at the standing "
        r"posture \(joint positions zero\)",
    ),
    "sole-on-a-hand": _config(
        "sole_frames: [l_sole, r_sole]", "sole_frames: [l_sole, r_lower_arm]",
        r"robot.yaml: key 'sole_frames': 'r_lower_arm' is [\d.]+ m above 'l_sole' at the standing "
        r"posture .*is 'r_lower_arm' a sole frame\?",
    ),
    "soles-the-same": _config(
        "sole_frames: [l_sole, r_sole]", "sole_frames: [l_sole, l_sole]",
        r"robot.yaml: key 'sole_frames': left and right are the same frame 'l_sole'",
    ),
    "apply-30-deg": _apply_implausible(
        "30", r"offsets.yaml: implausible offsets \(torso_roll \+30.00 deg; limit 15 deg\): no URDF written"
    ),
    "apply-1e9-deg": _apply_implausible(
        "1e9", r"offsets.yaml: key 'offsets_deg.torso_roll' must be a finite number of degrees"
    ),
    "floating-knee": _floating("l_knee", "floating", "sole_frames"),
    "planar-knee": _floating("r_knee", "planar", "sole_frames"),
    "floating-camera-mount": _floating("camera_joint", "floating", "camera_frame"),
    "fixed-joints-1e999-string": _config(
        "fixed_joints: {}", 'fixed_joints: {l_elbow: "1e999"}',
        r"robot.yaml: key 'fixed_joints.l_elbow' must be a finite number .*got '1e999'",
    ),
    "fixed-joints-true": _config(
        "fixed_joints: {}", "fixed_joints: {l_elbow: true}",
        r"robot.yaml: key 'fixed_joints.l_elbow' must be a finite number .*got True",
    ),
    "fixed-joints-401-digits": _config(
        "fixed_joints: {}", "fixed_joints: {l_elbow: " + "9" * 401 + "}",
        r"robot.yaml: key 'fixed_joints.l_elbow' must be a finite number .*got 9+\.\.\.\(401 characters\)",
    ),
}  # fmt: skip
for _file in YAML_FILES:
    WRONG_RESULTS[f"duplicate-key-{_file}"] = _duplicate_key(_file)
for _file in ("robot.yaml", "dataset.yaml", "offsets.yaml"):
    WRONG_RESULTS[f"version-true-{_file}"] = _version_true(_file)

TRACEBACKS: dict[str, Case] = {
    f"typed-{tag[2:]}-{file}": _typed_value(file, tag, text, pattern)
    for file in YAML_FILES
    for tag, text, pattern in TYPED
}
TRACEBACKS.update({
    "offsets-int-key": _offsets_file(
        "offsets_deg: {1: 1.4}\n", r"offsets.yaml: key 'offsets_deg': 1 is not an offset name"
    ),
    "offsets-401-digits": _offsets_file(
        "offsets_deg: {torso_roll: " + "9" * 401 + "}\n",
        r"offsets.yaml: key 'offsets_deg.torso_roll' must be a finite number of degrees .*401 characters",
    ),
    "cli-offsets-empty": lambda r: (
        calibrate_cmd(r, "data", "--offsets", ""), r"ipmcal calibrate: error: --offsets: '' names no offset"
    ),
    "cli-offsets-unknown": lambda r: (
        calibrate_cmd(r, "data", "--offsets", "torso_rol"), r"--offsets: unknown offset 'torso_rol'"
    ),
    "xacro-include-latin1": _xacro_include_latin1,
})  # fmt: skip

MESSAGES: dict[str, Case] = {
    "frame-1e20": lambda r: (
        edit_csv(r / "data" / "detections.csv", 3, "frame", "1e20"),
        (ipm(r), r"detections.csv:3: column 'frame': expected an integer, got 1e\+20"),
    )[1],
    "u-1_0": lambda r: (
        edit_csv(r / "data" / "detections.csv", 4, "u", "1_0"),
        (ipm(r), r"detections.csv:4: column 'u': expected a number, got '1_0'"),
    )[1],
    "joint-1_0": lambda r: (
        edit_csv(r / "data" / "frames.csv", 4, "l_knee", "1_0"),
        (ipm(r), r"frames.csv:4: column 'l_knee': expected a number, got '1_0'"),
    )[1],
    "imu-coverage-plain-numbers": _coverage,
    "duplicate-joint-name": _urdf(
        '<joint name="l_knee" ', '<joint name="l_hip_pitch" ', r"robot.urdf: two joints are named 'l_hip_pitch'"
    ),
    "urdfdom-names-the-element": _urdfdom_rejects,
    "robot-config-names-its-urdf": _config_urdf_of_its_own,
    "offsets-a-string": _config(
        "fixed_joints: {}", "fixed_joints: {}\noffsets: torso_roll",
        r"robot.yaml: key 'offsets' must be a list of offset names or 'auto'",
    ),
    "offset-conflict-names-the-config": _offset_conflict,
    "neck-joints-the-same-names-the-config": _config(
        "neck_pitch_joint: neck_pitch", "neck_pitch_joint: neck_yaw",
        r"robot.yaml: keys 'neck_yaw_joint' and 'neck_pitch_joint' name the same joint 'neck_yaw'",
    ),
    "zero-accel-names-imu.csv": _zero_accel,
}  # fmt: skip

#: class name -> cases; docs/reliability.md counts these.
CLASSES: dict[str, dict[str, Case]] = {
    "wrong-results": WRONG_RESULTS,
    "tracebacks": TRACEBACKS,
    "messages": MESSAGES,
}
CASES = [
    pytest.param(case, id=f"{cls}:{name}") for cls, cases in CLASSES.items() for name, case in cases.items()
]  # fmt: skip


@pytest.mark.parametrize("case", CASES)
def test_each_case_gives_one_line_and_exit_2(
    case: Case, root: Path, capsys: pytest.CaptureFixture
) -> None:
    argv, pattern = case(root)
    before = digest(root)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # "frame -9223372036854775808"
        code, _, err = run_cli(argv, capsys)
    line = one_line_error(code, err, pattern)
    assert "np.float" not in line and "np.int" not in line  # plain numbers, not numpy reprs
    assert digest(root) == before  # inputs are never modified
    # decided before any file is written: no result in --out
    assert not any((root / "out").rglob("*.yaml")), list((root / "out").rglob("*"))
    assert not any((root / "out").rglob("*.urdf"))


# ------------------------------------------------------------ counted, reported skips


def warnings_of(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


def test_joint_readings_beyond_limits_in_a_few_frames_are_counted_and_reported(
    root: Path, capsys: pytest.CaptureFixture, caplog: pytest.LogCaptureFixture
) -> None:
    set_column(root / "data" / "frames.csv", "l_knee", "10.0", (3, 7))
    code, out, err = run_cli(calibrate_cmd(root), capsys)
    assert code == 0, err
    note = (
        "frames.csv: 2 of 30 frames read joints beyond their URDF limits (l_knee 2; kept): "
        "joint 'l_knee' reads 10 rad in frame 2"
    )
    assert note in out  # the summary
    assert note in (root / "out" / "cal" / "report.md").read_text()
    assert sum(note in w for w in warnings_of(caplog)) == 1


def test_imu_samples_out_of_range_are_counted_in_summary_and_report(
    root: Path, capsys: pytest.CaptureFixture
) -> None:
    edit_csv(root / "imu" / "imu.csv", 10, "gyro_x", "1e300")
    edit_csv(root / "imu" / "imu.csv", 20, "accel_z", "nan")
    code, out, err = run_cli(calibrate_cmd(root, "imu"), capsys)
    assert code == 0, err
    note = "imu.csv: 2 of"
    assert note in out and "samples skipped (a gyro or accel value not finite or beyond" in out
    assert "first: data row 9)" in out  # line 10 of the file
    assert note in (root / "out" / "cal" / "report.md").read_text()


def test_unknown_joint_column_is_reported_once(
    root: Path, capsys: pytest.CaptureFixture, caplog: pytest.LogCaptureFixture
) -> None:
    path = root / "data" / "frames.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0] + ",l_kne"] + [line + ",0.5" for line in lines[1:]]) + "\n")
    code, _, err = run_cli(ipm(root), capsys)
    assert code == 0, err
    found = [w for w in warnings_of(caplog) if "'l_kne'" in w]
    assert found == [
        "frames.csv: column(s) 'l_kne' name no joint of kidsize.urdf; ignored (a typo? closest "
        "joints to 'l_kne': l_knee, r_knee, l_elbow)"
    ], found


def test_a_joint_named_like_a_role_link_takes_the_link(
    root: Path, capsys: pytest.CaptureFixture
) -> None:
    # Pinocchio has a JOINT and a BODY frame 'l_sole' then ("Several frames match")
    replace(root / "robot.urdf", 'name="l_sole_joint"', 'name="l_sole"')
    replace(root / "robot.urdf", 'name="camera_optical_joint"', 'name="camera_optical"')
    code, out, err = run_cli(robot_cmd(root), capsys)
    assert code == 0, err
    sim = ["simulate", "--robot", str(root / "robot.urdf"), "--config", str(root / "robot.yaml")]
    code, _, err = run_cli([*sim, "--out", str(root / "out" / "s"), "--frames", "4"], capsys)
    assert code == 0, err
    # the same poses as the original robot: the link frames were used, not the joints
    ref = ["simulate", "--robot", "kidsize", "--out", str(root / "out" / "k"), "--frames", "4"]
    assert run_cli(ref, capsys)[0] == 0
    same = (root / "out" / "s" / "detections.csv").read_text()
    assert same == (root / "out" / "k" / "detections.csv").read_text()


def test_doctype_is_dropped_on_export(root: Path, capsys: pytest.CaptureFixture) -> None:
    replace(root / "robot.urdf", "<robot", '<!DOCTYPE robot SYSTEM "http://example.com/robot.dtd">\n<robot')
    out = root / "out" / "c.urdf"
    argv = ["apply", str(root / "offsets.yaml"), "--robot", str(root / "robot.urdf")]
    code, _, err = run_cli([*argv, "--config", str(root / "robot.yaml"), "--out", str(out)], capsys)
    assert code == 0, err
    text = out.read_text()
    assert "DOCTYPE" not in text and "robot.dtd" not in text
    assert text.startswith('<?xml version="1.0"?>')
    assert read_urdf(out)[1].get("name") == "kidsize"


def test_apply_accepts_implausible_offsets_when_asked(root: Path, capsys: pytest.CaptureFixture) -> None:
    (root / "offsets.yaml").write_text(OFFSETS_HEAD + "offsets_deg: {torso_roll: 30}\n")
    code, _, err = run_cli([*apply_cmd(root), "--accept-implausible"], capsys)
    assert code == 0, err
    assert (root / "out" / "c.urdf").is_file()
    code, _, err = run_cli([*apply_cmd(root), "--plausibility-deg", "40"], capsys)
    assert code == 0, err


def test_robot_with_only_a_config_uses_its_urdf(root: Path, capsys: pytest.CaptureFixture) -> None:
    # the config's urdf is a renamed copy: shown, not the bundled robot
    (root / "robot.urdf").rename(root / "other.urdf")
    replace(root / "robot.yaml", "urdf: robot.urdf", "urdf: other.urdf")
    code, out, err = run_cli(["robot", "--config", str(root / "robot.yaml")], capsys)
    assert code == 0, err
    assert str(root / "other.urdf") in out and "bundled" not in out


def test_not_an_ancestor_names_the_file() -> None:
    tree = UrdfTree.from_element(read_urdf(KIDSIZE_URDF)[1], str(KIDSIZE_URDF))
    with pytest.raises(UrdfParseError, match=r"kidsize.urdf: link 'head' is not an ancestor of 'l_sole'"):
        tree.path("head", "l_sole")


# ------------------------------------------------------------ unwritable outputs


@pytest.fixture
def locked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder nothing can be written into: chmod 0500 and, for root (who may write
    anyway), the file system calls below it raise EACCES like the kernel would."""
    folder = (tmp_path / "locked").resolve()
    folder.mkdir()
    folder.chmod(0o500)

    def guard(name: str, *path_args: int) -> None:
        real = getattr(os, name)

        def call(*args: object, **kwargs: object) -> object:
            for index in path_args:
                if index < len(args) and Path(str(args[index])).resolve().is_relative_to(folder):
                    if name != "open" or int(args[1]) & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):  # type: ignore[call-overload]
                        raise PermissionError(errno.EACCES, "Permission denied", str(args[index]))
            return real(*args, **kwargs)

        monkeypatch.setattr(os, name, call)

    if os.geteuid() == 0:
        for name, indices in (("mkdir", (0,)), ("open", (0,)), ("replace", (0, 1)), ("rename", (0, 1))):
            guard(name, *indices)
    yield folder
    monkeypatch.undo()
    folder.chmod(0o700)


@pytest.mark.parametrize("command", ["calibrate", "apply", "simulate", "ipm"])
def test_unwritable_output_dir_is_one_line(
    command: str, locked: Path, root: Path, capsys: pytest.CaptureFixture
) -> None:
    argv = {
        "calibrate": ["calibrate", str(root / "data"), "--out", str(locked / "cal"), "--no-report"],
        "apply": [*apply_cmd(root)[:-1], str(locked / "c.urdf")],
        "simulate": ["simulate", "--out", str(locked / "sim"), "--frames", "3"],
        "ipm": ["ipm", str(root / "data"), "--out", str(locked / "ground.csv")],
    }[command]
    before = digest(root)
    code, _, err = run_cli(argv, capsys)
    one_line_error(code, err, rf"{locked}: cannot write {locked}/\S+: Permission denied \(PermissionError\)")
    assert digest(root) == before
    assert list(locked.iterdir()) == []


# ------------------------------------------------------------ interrupted reruns


@pytest.mark.parametrize("command", ["calibrate", "report"])
def test_interrupted_rerun_never_mixes_calibration_and_report(
    command: str, root: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    import calibrate.output.report as report_module

    out = root / "out" / "cal"
    assert run_cli(calibrate_cmd(root), capsys)[0] == 0
    old = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert set(old) == {"calibration.yaml", "calibrated.urdf", "report.md"}
    # the rerun on other data is interrupted when the report has half its figures
    set_column(root / "data" / "frames.csv", "neck_pitch", "0.3")
    real = report_module.write_report

    def interrupted(run: object, folder: Path, **kwargs: object) -> object:
        (Path(folder) / "report.md").write_text("half a report")
        raise KeyboardInterrupt

    monkeypatch.setattr(report_module, "write_report", interrupted)
    argv = calibrate_cmd(root) if command == "calibrate" else ["report", str(out)]
    code, _, err = run_cli(argv, capsys)
    assert code == 130, err
    assert err.strip() == "ipmcal: interrupted"
    monkeypatch.setattr(report_module, "write_report", real)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == old
    assert sorted(p.name for p in (root / "out").iterdir()) == ["cal"]  # no temporary left


def test_from_bag_rerun_replaces_the_dataset_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from tests.calibrate.session.rosbag.bags import EPOCH_NS, NS, small_recording, write_bag

    def snapshot(folder: Path) -> dict[str, bytes]:
        return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip

    out = tmp_path / "ds"
    argv = ["--out", str(out), "--robot", "kidsize", "--no-detect"]
    assert run_cli(["from-bag", str(write_bag(tmp_path / "a", small_recording(n_images=8))), *argv], capsys)[0] == 0
    assert len(list((out / "images").iterdir())) == 8
    # a rerun with fewer images (--force): no image of the first import is left
    bag = write_bag(tmp_path / "b", small_recording(n_images=4))
    assert run_cli(["from-bag", str(bag), *argv], capsys)[0] == 2  # non-empty: needs --force
    assert run_cli(["from-bag", str(bag), *argv, "--force"], capsys)[0] == 0
    assert sorted(p.name for p in (out / "images").iterdir()) == [f"frame_{i:04d}.png" for i in range(4)]
    before = snapshot(out)
    # a rerun that fails after writing images: the previous dataset stays whole
    rec = small_recording(n_images=8)
    cut = rec.joint_stamps < EPOCH_NS + int(1.38 * NS)
    rec.joint_stamps, rec.joint_values = rec.joint_stamps[cut], rec.joint_values[cut]
    code, _, err = run_cli(["from-bag", str(write_bag(tmp_path / "c", rec)), *argv, "--force"], capsys)
    one_line_error(code, err, r"message 4 at stamp 1700000001\.400000000")
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "c", "ds"]  # no temporary


@pytest.mark.parametrize("error", [ValueError, RuntimeError])
def test_shared_yaml_loader_names_typed_values_whatever_the_error_class(error: type) -> None:
    from robot_description.plumbing.safe_yaml import parse_yaml

    for text, message in (
        ("a: 1\na: 2\n", "x.yaml:2: duplicate key 'a'"),
        ("a: {b: [!!int x]}\n", "x.yaml:1: value 'x' is not a valid !!int (invalid literal"),
        ("a: !!bool maybe\n", "x.yaml:1: value 'maybe' is not a valid !!bool (not a value of that type)"),
        ("a: !!timestamp 2001-02-30x\n", "x.yaml:1: value '2001-02-30x' is not a valid !!timestamp"),
    ):
        for fast in (False, True):
            with pytest.raises(error) as caught:
                parse_yaml(text, error, "x.yaml", fast=fast)
            assert str(caught.value).startswith(message), caught.value
