"""The dataset rules across rows and files: unique frame ids, unit quaternions, an IMU log
covering every frame."""

from __future__ import annotations

from pathlib import Path

from calibrate.session.checks import QUATERNION_TOLERANCE
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from tests.calibrate.session.datasets import edit_line, expect, make_dataset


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
