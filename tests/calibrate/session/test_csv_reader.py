"""frames.csv and detections.csv read: header, field counts and cell errors named by file
and line (blank lines counted)."""

from __future__ import annotations

from pathlib import Path

import pytest

from calibrate.exceptions import DatasetError
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from tests.calibrate.session.datasets import edit_line, expect, make_dataset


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
