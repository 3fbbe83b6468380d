"""Dataset v2 joints.csv: round trip, interpolation at stamp + time_offset, every error."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.dataset import FrameTable
from calibrate.session.joint_stream import JointStream
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from tests.calibrate.session.datasets import assert_same, make_dataset


def with_stream(rng: np.random.Generator, keep_frame_joints: bool = False):  # noqa: ANN201
    dataset = make_dataset(rng)
    stamps = np.arange(0.5, 9.5, 0.01) + 0.0031
    stream = JointStream(
        stamps, {"neck_yaw": np.sin(stamps), "neck_pitch": 0.2 * stamps, "head_tilt": 0 * stamps}
    )
    frames = dataset.frames
    if not keep_frame_joints:
        frames = FrameTable(frames.frame_ids, frames.stamps, {}, frames.imu_quaternions)
    return replace(dataset, frames=frames, joint_stream=stream)


def test_round_trip_and_interpolation(tmp_path: Path) -> None:
    original = with_stream(np.random.default_rng(1))
    write_dataset(original, tmp_path / "a")
    meta = yaml.safe_load((tmp_path / "a" / "dataset.yaml").read_text())
    assert meta["version"] == 2
    assert (
        (tmp_path / "a" / "frames.csv").read_text().splitlines()[0].startswith("frame,stamp,imu_qx")
    )  # no joint columns: they come from joints.csv
    loaded = load_dataset(tmp_path / "a")
    assert_same(original, loaded)
    np.testing.assert_array_equal(loaded.joint_stream.stamps, original.joint_stream.stamps)
    for name, values in original.joint_stream.joints.items():
        np.testing.assert_array_equal(loaded.joint_stream.joints[name], values)
    # frames' joints at stamp + time_offset: the 50 ms average (5 samples here: sin
    # within 1e-4), linear between samples (within h^2/8)
    stamps = loaded.frames.stamps
    for offset in (0.0, -0.025):
        joints = loaded.frame_joints(offset)
        np.testing.assert_allclose(joints["neck_yaw"], np.sin(stamps + offset), atol=1.2e-4)
        np.testing.assert_allclose(joints["neck_pitch"], 0.2 * (stamps + offset), atol=1e-12)
        raw = loaded.joint_stream.at(stamps + offset)["neck_yaw"]
        np.testing.assert_allclose(raw, np.sin(stamps + offset), atol=1.3e-5)
    # the average does not delay the trajectory: a ramp stays exactly itself
    smooth = loaded.joint_stream.trajectory
    assert smooth is loaded.joint_stream.trajectory  # computed once
    np.testing.assert_allclose(
        smooth.joints["neck_pitch"], loaded.joint_stream.joints["neck_pitch"]
    )
    velocity = loaded.joint_stream.velocity(stamps)
    np.testing.assert_allclose(velocity["neck_yaw"], np.cos(stamps), atol=6e-3)
    # finite differences of the interpolant are its velocity (away from the samples)
    t, h = stamps + 0.0004, 1e-7
    diff = loaded.joint_stream.at(t + h)["neck_yaw"] - loaded.joint_stream.at(t - h)["neck_yaw"]
    np.testing.assert_allclose(
        diff / (2 * h), loaded.joint_stream.velocity(t)["neck_yaw"], rtol=1e-6
    )
    # a version-1 dataset: no stream, frames.csv joints, version 1 written
    plain = make_dataset(np.random.default_rng(1))
    write_dataset(plain, tmp_path / "b")
    assert yaml.safe_load((tmp_path / "b" / "dataset.yaml").read_text())["version"] == 1
    assert load_dataset(tmp_path / "b").joint_stream is None
    assert plain.frame_joints(-0.1)["neck_yaw"] is plain.frames.joints["neck_yaw"]
    # rewriting without the stream removes the stale joints.csv
    write_dataset(plain, tmp_path / "a")
    assert not (tmp_path / "a" / "joints.csv").exists()


def test_stream_shadows_frame_columns(tmp_path: Path) -> None:
    dataset = with_stream(np.random.default_rng(2), keep_frame_joints=True)
    joints = dataset.frame_joints()
    np.testing.assert_allclose(joints["neck_yaw"], np.sin(dataset.frames.stamps), atol=1.2e-4)
    dataset.require_joints(["neck_yaw", "neck_pitch", "head_tilt"], {})
    with pytest.raises(DatasetError, match=r"^joints.csv \(and frames.csv\): missing joint .*knee"):
        dataset.require_joints(["neck_yaw", "knee"], {})


def expect(path: Path, pattern: str) -> None:
    with pytest.raises(DatasetError) as info:
        load_dataset(path)
    assert re.search(pattern, str(info.value)), str(info.value)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("stamp,", "time,", 1), r"^joints.csv:1: the first column must be 'stamp'"),
        (lambda t: t.splitlines()[0] + "\n", r"^joints.csv: 0 sample\(s\) after the header"),
        (lambda t: "stamp\n1.0\n2.0\n", r"^joints.csv:1: no joint columns"),
        (lambda t: t.replace("\n", "\n1e9,0,0,0\n", 1), r"^joints.csv:3: stamp 0.5031 is not after the previous one 1000000000.0"),
        (lambda t: _line(t, 5, "x"), r"^joints.csv:5: column 'neck_yaw': expected a number, got 'x'"),
        (lambda t: _line(t, 6, "inf"), r"^joints.csv:6: column 'neck_yaw': non-finite value"),
        (lambda t: _line(t, 7, "5000"), r"^joints.csv:7: column 'neck_yaw': joint reading 5000.0"),
        (lambda t: "\n".join(t.splitlines()[:3] + t.splitlines()[400:]) + "\n", r"falls in a gap of"),
        (lambda t: "\n".join(t.splitlines()[:300]) + "\n", r"^frames.csv:\d+: stamp .* is outside the joint stream"),
    ],
)  # fmt: skip
def test_errors(tmp_path: Path, edit, message: str) -> None:  # noqa: ANN001
    write_dataset(with_stream(np.random.default_rng(3)), tmp_path)
    path = tmp_path / "joints.csv"
    path.write_text(edit(path.read_text()))
    expect(tmp_path, message)


def _line(text: str, number: int, value: str) -> str:
    lines = text.splitlines()
    fields = lines[number - 1].split(",")
    fields[1] = value
    lines[number - 1] = ",".join(fields)
    return "\n".join(lines) + "\n"


def test_version_1_with_joints_csv(tmp_path: Path) -> None:
    write_dataset(with_stream(np.random.default_rng(4)), tmp_path)
    path = tmp_path / "dataset.yaml"
    path.write_text(path.read_text().replace("version: 2", "version: 1"))
    expect(tmp_path, r"^dataset.yaml: version: joints.csv is a version-2 file")
