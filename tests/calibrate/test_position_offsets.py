"""Camera position offsets through the calibration: a simulated session with a true
camera_x of +1 cm and camera_z of -1 cm found within 3 s.e.; calibration.yaml's lengths
(offsets_m, standard_errors_m, the covariance blocks) read back by compare and report;
the summary in millimetres; apply, ipm and --fix with lengths."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from calibrate.cli.options import fixed_offsets
from calibrate.cli.program import main
from calibrate.output.compare import (
    compare_calibrations,
    history_table,
    joint_change,
    offset_changes,
)
from calibrate.output.summary import offset_rows
from calibrate.pipeline import rebuild_run
from calibrate.results import (
    CalibrationFileError,
    calibration_from_mapping,
    implausible_offsets,
    read_calibration,
    uncertainty_keys,
)
from robot_description.model import RobotModel
from robot_description.urdf import UrdfTree, read_urdf

FIVE = ("torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw")
OFFSETS = (*FIVE, "camera_x", "camera_z")
TRUTH = (
    "format: ipm-calibration-offsets\nversion: 1\n"
    "offsets_deg: {torso_roll: 7.0, torso_pitch: -1.2, neck_roll: 0.6, neck_pitch: 0.9, "
    "neck_yaw: 1.4}\noffsets_m: {camera_x: 0.01, camera_z: -0.01}\n"
)


@pytest.fixture(scope="module")
def session(tmp_path_factory):  # noqa: ANN201
    """A default simulated session with the true lengths, calibrated with them."""
    root = tmp_path_factory.mktemp("position")
    (root / "truth.yaml").write_text(TRUTH)
    data, out = root / "data", root / "calib"
    assert main(["simulate", "--truth", str(root / "truth.yaml"), "--out", str(data)]) == 0
    offsets = ",".join(OFFSETS)
    assert main(["calibrate", str(data), "--out", str(out), "--offsets", offsets, "--no-report"]) == 0
    return root, yaml.safe_load((out / "calibration.yaml").read_text())


def test_simulated_lengths_are_found_within_3_standard_errors(session) -> None:
    _, saved = session
    assert list(saved["offsets_deg"]) == list(FIVE)
    assert list(saved["offsets_m"]) == ["camera_x", "camera_z"]
    for name, true in (("camera_x", 0.01), ("camera_z", -0.01)):
        se = saved["standard_errors_m"][name]
        assert 0 < se < 1e-3  # a few tenths of a millimetre from 600 frames
        assert abs(saved["offsets_m"][name] - true) < 3 * se, name
    for name, true in zip(FIVE, (7.0, -1.2, 0.6, 0.9, 1.4), strict=True):
        assert abs(saved["offsets_deg"][name] - true) < 3 * saved["standard_errors_deg"][name]
    assert list(saved["outlier_x_m"]) == ["camera_x", "camera_z"]
    assert saved["plausible"] is True


def test_calibration_yaml_covariance_is_in_each_offsets_unit(session) -> None:
    """covariance_deg2, covariance_m2 and covariance_deg_m are the blocks of one covariance:
    the diagonal is each s.e. squared, and the correlations are at most 1."""
    _, saved = session
    se = {**saved["standard_errors_deg"], **saved["standard_errors_m"]}
    full = {a: dict(row) for a, row in saved["covariance_deg2"].items()}
    for a, row in saved["covariance_deg_m"].items():
        for b, value in row.items():
            full[a][b] = value
            full.setdefault(b, {})[a] = value
    for a, row in saved["covariance_m2"].items():
        full.setdefault(a, {}).update(row)
    assert set(full) == set(OFFSETS)
    for a in OFFSETS:
        assert full[a][a] == pytest.approx(se[a] ** 2, rel=1e-9)
        for b in OFFSETS:
            assert abs(full[a][b]) <= se[a] * se[b] * 1.000001
    read = calibration_from_mapping(saved, "calibration.yaml")
    assert read.values == pytest.approx({**saved["offsets_deg"], **saved["offsets_m"]})
    assert read.covariance["camera_x"]["torso_pitch"] == full["camera_x"]["torso_pitch"]


def test_uncertainty_keys_scale_each_parameter_by_its_unit() -> None:
    names = ("torso_roll", "camera_x", "neck_yaw", "camera_y")
    rng = np.random.default_rng(1)
    root = rng.normal(size=(4, 4))
    covariance = 1e-6 * root @ root.T  # [rad^2], [rad m], [m^2]
    keys = uncertainty_keys(names, np.sqrt(np.diag(covariance)), covariance, (*names, "camera_z"))
    scale = np.array([180 / math.pi, 1.0, 180 / math.pi, 1.0])
    expected = covariance * np.outer(scale, scale)
    index = {n: i for i, n in enumerate(names)}
    for key in ("covariance_deg2", "covariance_m2", "covariance_deg_m"):
        for a, row in keys[key].items():
            for b, value in row.items():
                assert value == pytest.approx(expected[index[a], index[b]], rel=1e-12), (key, a, b)
    assert list(keys["covariance_deg_m"]) == ["torso_roll", "neck_yaw"]
    assert list(keys["covariance_deg_m"]["torso_roll"]) == ["camera_x", "camera_y"]
    assert keys["standard_errors_m"]["camera_z"] == 0.0  # held: no s.e. from this data
    assert set(keys["standard_errors_deg"]) == {"torso_roll", "neck_yaw"}
    angles_only = uncertainty_keys(("a", "b"), np.ones(2), np.eye(2))
    assert set(angles_only) == {"standard_errors_deg", "covariance_deg2"}


def test_report_rebuilds_the_run_with_lengths(session) -> None:
    root, saved = session
    rebuilt, _ = rebuild_run(root / "calib")
    assert rebuilt.problem.offsets == OFFSETS
    found = [math.radians(saved["offsets_deg"][n]) for n in FIVE]
    found += [saved["offsets_m"][n] for n in ("camera_x", "camera_z")]
    np.testing.assert_allclose(rebuilt.result.x, found, atol=1e-12)
    again = rebuilt.to_mapping()
    for key in ("offsets_m", "standard_errors_m", "outlier_x_m", "standard_errors_deg"):
        assert again[key] == pytest.approx(saved[key], rel=1e-6), key


def test_apply_and_ipm_take_the_lengths(session, tmp_path, capsys) -> None:
    root, saved = session
    calibration = str(root / "calib" / "calibration.yaml")
    urdf = tmp_path / "calibrated.urdf"
    assert main(["apply", calibration, "--out", str(urdf)]) == 0
    line = capsys.readouterr().out
    assert f"camera_x {1000 * saved['offsets_m']['camera_x']:+.2f} mm" in line
    robot = RobotModel.load("kidsize", offsets=OFFSETS)
    mount = robot.sites[OFFSETS.index("camera_x")].joint
    _, element = read_urdf(urdf)
    moved = UrdfTree.from_element(element, str(urdf)).joints[mount]
    shift = saved["offsets_m"]["camera_x"] * np.array([0.0, 0.0, 1.0])  # optical forward
    shift += saved["offsets_m"]["camera_z"] * np.array([0.0, -1.0, 0.0])  # optical up
    before = robot.tree.joints[mount]
    np.testing.assert_allclose(moved.xyz, before.xyz + before.rotation @ shift, atol=1e-12)
    assert main(["apply", calibration, "--out", str(urdf), "--json"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["offsets_m"] == saved["offsets_m"]
    ground = tmp_path / "ground.csv"
    assert main(["ipm", str(root / "data"), "--out", str(ground), "--offsets", calibration,
                 "--json"]) == 0  # fmt: skip
    assert yaml.safe_load(capsys.readouterr().out)["offsets_m"] == saved["offsets_m"]


def test_compare_reads_lengths_and_tests_them_jointly(session, tmp_path, capsys) -> None:
    root, saved = session
    moved = dict(saved, offsets_m={"camera_x": saved["offsets_m"]["camera_x"] + 0.002,
                                   "camera_z": saved["offsets_m"]["camera_z"]})  # fmt: skip
    other = tmp_path / "moved"
    other.mkdir()
    (other / "calibration.yaml").write_text(yaml.safe_dump(moved, sort_keys=False))
    old, new = read_calibration(root / "calib"), read_calibration(other)
    changes = {c.offset: c for c in offset_changes(old, new)}
    se = saved["standard_errors_m"]["camera_x"]
    assert changes["camera_x"].change == pytest.approx(0.002)
    assert changes["camera_x"].change_se == pytest.approx(0.002 / (math.sqrt(2) * se))
    assert changes["camera_x"].flagged and not changes["torso_roll"].flagged
    text = history_table(compare_calibrations([old, new]))
    assert "camera_x [mm]" in text and "torso_roll [deg]" in text
    assert "camera_x +2.00 mm" in text  # the verdict
    mapping = changes["camera_x"].to_mapping()
    assert mapping["change_m"] == pytest.approx(0.002) and "change_deg" not in mapping
    assert main(["compare", str(root / "calib"), str(other)]) == 0
    assert "CHANGED" in capsys.readouterr().out


def _saved(values: dict, covariance: np.ndarray, lengths_in_mm: bool):  # noqa: ANN202
    """A calibration of angles a, b [deg] and lengths camera_x, camera_y, with the
    lengths written in metres, or (a wrong file, for the reference) in millimetres."""
    names = list(values)
    factor = np.array([1.0, 1.0, 1000.0, 1000.0]) if lengths_in_mm else np.ones(4)
    cov = covariance * np.outer(factor, factor)
    se = np.sqrt(np.diag(cov))
    angles, lengths = names[:2], names[2:]

    def block(rows: list[str], columns: list[str]) -> dict:
        return {a: {b: float(cov[names.index(a), names.index(b)]) for b in columns} for a in rows}

    mapping = {
        "format": "ipm-calibration-offsets",
        "version": 1,
        "robot": "kidsize",
        "offsets_deg": {n: values[n] for n in angles},
        "offsets_m": {n: values[n] * factor[names.index(n)] for n in lengths},
        "standard_errors_deg": {n: float(se[names.index(n)]) for n in angles},
        "standard_errors_m": {n: float(se[names.index(n)]) for n in lengths},
        "covariance_deg2": block(angles, angles),
        "covariance_m2": block(lengths, lengths),
        "covariance_deg_m": block(angles, lengths),
    }
    return calibration_from_mapping(mapping, "c")


def test_joint_test_does_not_depend_on_the_length_unit() -> None:
    """d^T C^-1 d over angles [deg] and lengths [m], each in one unit in d and C, is the
    same number as with the lengths in millimetres: the units are consistent per parameter."""
    rng = np.random.default_rng(7)
    root = rng.normal(size=(4, 4)) + 2 * np.eye(4)
    covariance = root @ root.T * np.outer([0.01, 0.01, 1e-4, 1e-4], [0.01, 0.01, 1e-4, 1e-4])
    zero = {"a": 0.0, "b": 0.0, "camera_x": 0.0, "camera_y": 0.0}
    step = {"a": 0.02, "b": -0.01, "camera_x": 3e-4, "camera_y": -2e-4}
    metres = joint_change(_saved(zero, covariance, False), _saved(step, covariance, False))
    millimetres = joint_change(_saved(zero, covariance, True), _saved(step, covariance, True))
    d = np.array(list(step.values()))
    expected = float(d @ np.linalg.solve(2 * covariance, d))
    assert metres.correlations and metres.dof == 4
    assert metres.distance2 == pytest.approx(expected, rel=1e-9)
    assert millimetres.distance2 == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(
    ("drop", "message"),
    [
        ("standard_errors_m", r"c: no key 'standard_errors_m'"),
        ("covariance_m2", r"c: key 'covariance_deg2' without 'covariance_m2'"),
    ],
)
def test_a_calibration_with_lengths_needs_their_keys(drop, message) -> None:
    mapping = {
        "format": "ipm-calibration-offsets", "version": 1, "robot": "kidsize",
        "offsets_deg": {"a": 1.0}, "offsets_m": {"camera_x": 0.01},
        "standard_errors_deg": {"a": 0.01}, "standard_errors_m": {"camera_x": 1e-4},
        "covariance_deg2": {"a": {"a": 1e-4}}, "covariance_m2": {"camera_x": {"camera_x": 1e-8}},
        "covariance_deg_m": {"a": {"camera_x": 0.0}},
    }  # fmt: skip
    assert calibration_from_mapping(mapping, "c").values == {"a": 1.0, "camera_x": 0.01}
    del mapping[drop]
    with pytest.raises(CalibrationFileError, match=message):
        calibration_from_mapping(mapping, "c")


def test_summary_rows_show_lengths_in_millimetres() -> None:
    run = SimpleNamespace(
        offsets={"torso_roll": math.radians(7.0), "camera_x": 0.0102}, fixed={}
    )
    truth = {"torso_roll": math.radians(7.1), "camera_x": 0.01}
    header, roll, shift = offset_rows(run, truth)
    assert header.split() == ["offset", "found", "true", "error"]
    assert roll.split() == ["torso_roll", "[deg]", "7.0000", "7.1000", "-0.1000"]
    assert shift.split() == ["camera_x", "[mm]", "10.2000", "10.0000", "+0.2000"]
    angles = offset_rows(SimpleNamespace(offsets={"neck_yaw": 0.01}, fixed={}))
    assert angles[0] == f"{'offset':<22}{'found [deg]':>12}"  # angles only: as before


def test_fix_and_plausibility_of_a_length() -> None:
    assert fixed_offsets("camera_z=-0.01,torso_roll=1", None) == pytest.approx(
        {"camera_z": -0.01, "torso_roll": math.radians(1.0)}
    )
    with pytest.raises(Exception, match=r"--fix camera_x=x: expected NAME=METRES"):
        fixed_offsets("camera_x=x", None)
    assert implausible_offsets({"camera_x": 0.06, "camera_y": 0.04, "neck_yaw": 0.06}, 15.0) == {
        "camera_x": 0.06
    }
