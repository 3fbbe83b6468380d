"""imu.csv reading / writing and ImuSamples validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation import IMU_COLUMNS, ImuDataError, ImuSamples, read_imu_csv, write_imu_csv

HEADER = ",".join(IMU_COLUMNS)


def _samples(m: int, seed: int = 0) -> ImuSamples:
    rng = np.random.default_rng(seed)
    stamps = np.cumsum(rng.uniform(1e-3, 1e-2, m)) + 1.7e9  # ROS-like epoch stamps
    gyro = rng.standard_normal((m, 3)) * 10.0 ** rng.integers(-8, 3, (m, 3))
    accel = rng.standard_normal((m, 3)) * 10.0 ** rng.integers(-300, 300, (m, 3))
    return ImuSamples(stamps=stamps, gyro=gyro, accel=accel)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.all(a.view(np.uint64) == b.view(np.uint64)))


def test_round_trip_is_bit_exact_including_nan_and_negative_zero(tmp_path: Path) -> None:
    samples = _samples(500)
    gyro = samples.gyro.copy()
    accel = samples.accel.copy()
    gyro[7, 1] = np.nan
    accel[9] = [-0.0, np.inf, 5e-324]
    samples = ImuSamples(samples.stamps, gyro, accel)
    path = tmp_path / "imu.csv"
    write_imu_csv(path, samples)
    back = read_imu_csv(path)
    assert _same_bits(back.stamps, samples.stamps)
    assert np.array_equal(back.gyro, samples.gyro, equal_nan=True)
    finite = np.isfinite(samples.gyro)
    assert _same_bits(back.gyro[finite], samples.gyro[finite])
    assert _same_bits(back.accel, samples.accel)
    assert path.read_text().splitlines()[0] == HEADER


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(*[st.floats(allow_nan=False, allow_infinity=False, width=64)] * 6),
        min_size=1,
        max_size=20,
    )
)
def test_round_trip_property(rows: list[tuple[float, ...]]) -> None:
    import tempfile

    values = np.array(rows, dtype=np.float64)
    stamps = np.arange(len(rows)) * 0.005 + 0.1
    samples = ImuSamples(stamps, values[:, :3], values[:, 3:])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "imu.csv"
        write_imu_csv(path, samples)
        back = read_imu_csv(path)
    assert _same_bits(back.gyro, samples.gyro)
    assert _same_bits(back.accel, samples.accel)
    assert _same_bits(back.stamps, samples.stamps)


def test_reads_100k_rows_and_columns_in_any_order(tmp_path: Path) -> None:
    samples = _samples(100_000, seed=1)
    order = [3, 0, 6, 1, 5, 2, 4]
    table = np.column_stack([samples.stamps, samples.gyro, samples.accel])[:, order]
    lines = [",".join(IMU_COLUMNS[i] for i in order)]
    lines += [",".join(repr(v) for v in row) for row in table.tolist()]
    path = tmp_path / "imu.csv"
    path.write_text("\n".join(lines) + "\n")
    back = read_imu_csv(path)
    assert len(back) == 100_000
    assert _same_bits(back.stamps, samples.stamps)
    assert _same_bits(back.gyro, samples.gyro)
    assert _same_bits(back.accel, samples.accel)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "imu.csv"
    path.write_text(text)
    return path


GOOD_ROWS = ["0.00,0,0,0,0,0,9.8", "0.01,0,0,0,0,0,9.8", "0.02,0,0,0,0,0,9.8"]


@pytest.mark.parametrize(
    ("header", "expected_parts"),
    [
        ("stamp,gyro_x,gyro_y,accel_x,accel_y,accel_z", ["missing column(s) gyro_z"]),
        (
            "stamp,gyro_x,gyro_y,accel_x,accel_y,accel_z,temp",
            ["missing column(s) gyro_z", "'temp'"],
        ),
        ("stamp,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,gyro_x", ["duplicate column(s)"]),
        (
            "time,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z",
            ["missing column(s) stamp", "'time'"],
        ),
    ],
)
def test_header_errors_name_file_line_and_expected_columns(
    tmp_path: Path, header: str, expected_parts: list[str]
) -> None:
    path = _write(tmp_path, header + "\n" + "\n".join(GOOD_ROWS) + "\n")
    with pytest.raises(ImuDataError) as info:
        read_imu_csv(path)
    message = str(info.value)
    assert message.startswith(f"{path}:1:")
    assert f"expected columns: {HEADER}" in message
    for part in expected_parts:
        assert part in message


def test_added_optional_columns_are_ignored(tmp_path: Path) -> None:
    rows = [row + ",21.5,ok" for row in GOOD_ROWS]
    path = _write(tmp_path, HEADER + ",temperature,status\n" + "\n".join(rows) + "\n")
    samples = read_imu_csv(path)
    np.testing.assert_array_equal(samples.stamps, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(samples.accel[:, 2], [9.8, 9.8, 9.8])


@pytest.mark.parametrize(
    ("bad_row", "expected"),
    [
        ("0.015,0,0,0,0,0", "6 fields, expected 7"),
        ("0.015,0,0,0,0,0,9.8,1", "8 fields, expected 7"),
        ("0.015,0,abc,0,0,0,9.8", "column 'gyro_y': cannot parse 'abc'"),
        ("0.015,0,0,0,0,,9.8", "column 'accel_y': cannot parse ''"),
        ("0.015,0,0,1_0,0,0,9.8", "column 'gyro_z': cannot parse '1_0'"),
    ],
)
def test_row_errors_name_the_line_after_blank_lines(
    tmp_path: Path, bad_row: str, expected: str
) -> None:
    # Line 1 header, 2-3 good, 4 blank, 5 bad.
    text = "\n".join([HEADER, GOOD_ROWS[0], GOOD_ROWS[1], "", bad_row, "0.03,0,0,0,0,0,9.8"])
    path = _write(tmp_path, text + "\n")
    with pytest.raises(ImuDataError) as info:
        read_imu_csv(path)
    assert str(info.value).startswith(f"{path}:5:")
    assert expected in str(info.value)


def test_non_monotonic_stamps_name_the_line(tmp_path: Path) -> None:
    rows = [f"{0.01 * i!r},0,0,0,0,0,9.8" for i in range(10)]
    rows[6] = "0.045,0,0,0,0,0,9.8"  # before row 5 (0.05)
    path = _write(tmp_path, HEADER + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(ImuDataError) as info:
        read_imu_csv(path)
    message = str(info.value)
    assert message.startswith(f"{path}:8:")
    assert "(line 7)" in message and "increase strictly" in message


def test_repeated_and_nan_stamps_are_errors(tmp_path: Path) -> None:
    path = _write(tmp_path, HEADER + "\n" + GOOD_ROWS[0] + "\n" + GOOD_ROWS[0] + "\n")
    with pytest.raises(ImuDataError, match=r":3: stamp 0.0 is not after"):
        read_imu_csv(path)
    path = _write(tmp_path, HEADER + "\n" + GOOD_ROWS[0] + "\nnan,0,0,0,0,0,9.8\n")
    with pytest.raises(ImuDataError, match=r":3: stamp is nan; stamps must be finite"):
        read_imu_csv(path)


def test_nan_samples_are_kept(tmp_path: Path) -> None:
    path = _write(tmp_path, HEADER + "\n" + GOOD_ROWS[0] + "\n0.01,nan,0,0,0,0,NaN\n")
    samples = read_imu_csv(path)
    assert len(samples) == 2
    assert np.isnan(samples.gyro[1, 0]) and np.isnan(samples.accel[1, 2])
    assert samples.finite_mask().tolist() == [True, False]


def test_empty_files_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ImuDataError, match=r":1: empty header; expected columns: stamp,"):
        read_imu_csv(_write(tmp_path, ""))
    with pytest.raises(ImuDataError, match="no samples after the header"):
        read_imu_csv(_write(tmp_path, HEADER + "\n\n"))
    with pytest.raises(ImuDataError, match="cannot read the IMU log"):
        read_imu_csv(tmp_path / "missing.csv")


def test_imu_samples_validates_shapes_and_copies_inputs() -> None:
    stamps = np.array([0.0, 0.01])
    gyro = np.zeros((2, 3))
    with pytest.raises(ImuDataError, match=r"accel must have shape \(2, 3\)"):
        ImuSamples(stamps, gyro, np.zeros((3, 3)))
    with pytest.raises(ImuDataError, match=r"stamps must have shape \(M,\)"):
        ImuSamples(np.zeros((2, 1)), gyro, gyro)
    with pytest.raises(ImuDataError, match="stamp of sample 1 is inf"):
        ImuSamples(np.array([0.0, np.inf]), gyro, gyro)
    with pytest.raises(ImuDataError, match="gyro is not an array of numbers"):
        ImuSamples(stamps, [["a", "b", "c"]] * 2, gyro)
    samples = ImuSamples(stamps, gyro, gyro)
    gyro[0, 0] = 5.0
    assert samples.gyro[0, 0] == 0.0
    with pytest.raises(ValueError):
        samples.gyro[0, 0] = 1.0


def test_write_rejects_other_objects_and_keeps_the_old_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "old")
    with pytest.raises(ImuDataError, match="needs ImuSamples"):
        write_imu_csv(path, {"stamps": []})  # type: ignore[arg-type]
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["imu.csv"]
