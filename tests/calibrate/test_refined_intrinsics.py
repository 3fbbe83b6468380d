"""Refined intrinsics written where the robot needs them, and used: calibration.yaml's
``intrinsics:``, the camera_info files, the rebuilt run, ``ipmcal ipm``, ``ipmcal apply``,
``ipmcal report`` and ``GroundMapper`` (a run with ``intrinsics`` set by hand: estimating
them is the pipeline's)."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from calibrate.exceptions import CalibrationError
from calibrate.pipeline import calibrate_dataset, rebuild_run
from calibrate.results import (
    RefinedCamera,
    dataset_with_intrinsics,
    read_calibration,
    write_camera_files,
    write_results,
)
from calibrate.session.binding import bind
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from calibrate.targets.carpet.target import CARPET
from ipm.camera import CameraModel
from ipm.ground import pixels_to_ground
from ipm.runtime import GroundMapper
from robot_description.model import RobotModel
from robot_description.plumbing.files import output_folder

#: the standard errors of the refined parameters [px, and unitless for k1, k2]
SE = {"fx": 0.41, "fy": 0.39, "cx": 0.27, "cy": 0.31, "k1": 0.0012, "k2": float("inf")}


def _refined(camera: CameraModel) -> CameraModel:
    """``camera`` as a refinement leaves it: f +1.5 %, principal point +6/-4 px, k1 changed."""
    k = camera.camera_matrix.copy()
    k[0, 0] *= 1.015
    k[1, 1] *= 1.015
    k[0, 2] += 6.0
    k[1, 2] -= 4.0
    distortion = camera.distortion.copy()
    if distortion.size:
        distortion[0] += 0.01
    return dataclasses.replace(camera, camera_matrix=k, distortion=distortion)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):  # noqa: ANN201
    """A dataset, its run, and the run with the camera's intrinsics refined."""
    root = tmp_path_factory.mktemp("refined")
    robot = RobotModel.load("kidsize")
    settings = SimulationSettings(n_frames=80, seed=7)
    write_dataset(simulate(robot, paper_truth(robot.offsets), settings).dataset, root / "data")
    run = calibrate_dataset(load_dataset(root / "data"))
    camera = RefinedCamera("camera", _refined(run.bound.dataset.camera), dict(SE))
    return root, run, dataclasses.replace(run, intrinsics=(camera,))


def _written(calibrated, folder: Path) -> Path:
    """The refined run written as ipmcal calibrate writes it; calibration.yaml's path."""
    root, _, refined = calibrated
    with output_folder(folder, CARPET.calibration_outputs) as tmp:
        write_results(refined, tmp, dataset_path=str(root / "data"), shown_dir=folder)
    return folder / "calibration.yaml"


def test_calibration_yaml_and_camera_file_round_trip(calibrated, tmp_path) -> None:
    root, run, refined = calibrated
    camera = refined.intrinsics[0]
    paths = write_results(refined, tmp_path / "out", dataset_path=str(root / "data"))
    assert set(paths) == {"calibration", "urdf", "camera_info.camera"}
    assert paths["camera_info.camera"] == tmp_path / "out" / "camera.yaml"
    mapping = yaml.safe_load(paths["calibration"].read_text())
    assert list(mapping["intrinsics"]["camera"]) == [
        "width", "height", "camera_matrix", "distortion_model", "distortion_coefficients"
    ]  # fmt: skip
    assert mapping["intrinsics_standard_errors"] == {"camera": {**SE, "k2": "inf"}}
    saved = read_calibration(tmp_path / "out")
    [back] = saved.intrinsics
    assert back.name == "camera" and back.standard_errors == SE
    for model in (back.model, CameraModel.from_file(paths["camera_info.camera"])):
        np.testing.assert_allclose(model.camera_matrix, camera.model.camera_matrix, atol=1e-12)
        np.testing.assert_allclose(model.distortion, camera.model.distortion, atol=1e-12)
        assert model == camera.model
    assert saved.to_mapping()["intrinsics"] == mapping["intrinsics"]
    # nothing refined: no key, no file
    assert "intrinsics" not in run.to_mapping() and "intrinsics_standard_errors" not in run.to_mapping()
    assert set(write_results(run, tmp_path / "plain")) == {"calibration", "urdf"}
    assert sorted(p.name for p in (tmp_path / "plain").iterdir()) == [
        "calibrated.urdf", "calibration.yaml"
    ]  # fmt: skip
    assert read_calibration(tmp_path / "plain").intrinsics == ()


def test_implausible_writes_no_camera_file(calibrated, tmp_path) -> None:
    """The URDF carries the extrinsics, the camera file the intrinsics: neither alone."""
    from calibrate.exceptions import ImplausibleResultError

    _, _, refined = calibrated
    strict = dataclasses.replace(refined, plausibility_limit_deg=1e-6)
    (tmp_path / "camera.yaml").write_text("an earlier calibration's\n")
    with pytest.raises(ImplausibleResultError):
        write_results(strict, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calibration.yaml"]
    written = write_results(strict, tmp_path, accept_implausible=True)
    assert written["camera_info.camera"].is_file()


def test_the_rebuilt_run_uses_the_refined_intrinsics(calibrated, tmp_path) -> None:
    root, run, refined = calibrated
    rebuilt, _ = rebuild_run(_written(calibrated, tmp_path / "cal").parent)
    model = refined.intrinsics[0].model
    assert rebuilt.problem.camera == model and rebuilt.bound.camera_models == [model]
    assert [c.name for c in rebuilt.intrinsics] == ["camera"]
    assert rebuilt.intrinsics[0].model == model
    assert rebuilt.intrinsics[0].standard_errors == SE
    # the problem's rays are the refined camera's: its ground points are pixels_to_ground's
    x = rebuilt.result.x
    poses = rebuilt.bound.poses(x)
    points, _ = rebuilt.problem.ground_points(x, inliers_only=False)
    expected, _ = pixels_to_ground(
        model, poses.R_world_camera, poses.t_world_camera,
        rebuilt.bound.dataset.detections.pixels, rebuilt.bound.detection_frames,
    )  # fmt: skip
    np.testing.assert_allclose(points, expected, atol=1e-9, equal_nan=True)
    assert rebuilt.after["J"] != pytest.approx(run.after["J"], rel=1e-6)
    # the dataset's own intrinsics are not the refined ones
    assert load_dataset(root / "data").camera != model


def test_ipm_command_and_ground_mapper_use_them(calibrated, tmp_path, capsys) -> None:
    root, run, refined = calibrated
    calibration = _written(calibrated, tmp_path / "cal")
    model = refined.intrinsics[0].model
    csv = tmp_path / "ground.csv"
    assert main(["ipm", str(root / "data"), "--offsets", str(calibration), "--out", str(csv)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == f"intrinsics: the refined ones of {calibration} (camera)"
    rows = np.array([line.split(",") for line in csv.read_text().splitlines()[1:]], dtype=float)
    dataset = load_dataset(root / "data")
    bound = bind(dataset, run.bound.robot)
    poses = bound.poses(np.array([run.offsets[n] for n in bound.robot.offsets]))
    expected, valid = pixels_to_ground(
        model, poses.R_world_camera, poses.t_world_camera, dataset.detections.pixels,
        bound.detection_frames,
    )  # fmt: skip
    np.testing.assert_array_equal(rows[:, 6].astype(bool), valid)
    np.testing.assert_allclose(rows[valid][:, 4:6], expected[valid][:, :2], atol=1e-12)
    # GroundMapper with the calibration.yaml: the same point for a detection
    mapper = GroundMapper("kidsize", dataset.camera, offsets=calibration)
    assert mapper.camera == model and mapper.intrinsics_source == str(calibration)
    i = int(np.flatnonzero(valid)[len(valid) // 3])
    frame = bound.detection_frames[i]
    joints = {k: float(v[frame]) for k, v in dataset.frames.joints.items()}
    point = mapper.ground_point(dataset.detections.pixels[i], joints, bound.quaternions[frame])
    np.testing.assert_allclose(point[:2], rows[i, 4:6], atol=1e-9)
    # --json names the refined cameras; the dataset's intrinsics without them
    assert main(["ipm", str(root / "data"), "--offsets", str(calibration), "--out", str(csv),
                 "--json"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["refined_intrinsics"] == ["camera"]
    plain = write_results(run, tmp_path / "plain")["calibration"]
    assert main(["ipm", str(root / "data"), "--offsets", str(plain), "--out", str(csv)]) == 0
    assert "intrinsics" not in capsys.readouterr().out
    rows_plain = np.array([r.split(",") for r in csv.read_text().splitlines()[1:]], dtype=float)
    assert np.abs(rows_plain[valid][:, 4:6] - rows[valid][:, 4:6]).max() > 1e-3


def test_apply_writes_the_camera_file_beside_the_urdf(calibrated, tmp_path, capsys) -> None:
    _, _, refined = calibrated
    calibration = _written(calibrated, tmp_path / "cal")
    urdf = tmp_path / "robot" / "calibrated.urdf"
    assert main(["apply", str(calibration), "--out", str(urdf)]) == 0
    lines = capsys.readouterr().out.splitlines()
    camera_file = tmp_path / "robot" / "camera.yaml"
    assert lines[-1] == f"wrote {camera_file} (the refined intrinsics of {calibration})"
    assert CameraModel.from_file(camera_file) == refined.intrinsics[0].model
    assert urdf.is_file()
    assert main(["apply", str(calibration), "--out", str(urdf), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["camera_info"] == {"camera": str(camera_file)}
    # a camera file that is an input is refused before anything is written
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    shutil.copy(calibration, inputs / "camera.yaml")
    assert main(["apply", str(inputs / "camera.yaml"), "--out", str(inputs / "c.urdf")]) == 2
    assert "camera file" in capsys.readouterr().err
    assert not (inputs / "c.urdf").exists()


def test_report_says_it_rebuilt_with_them(calibrated, tmp_path, capsys) -> None:
    calibration = _written(calibrated, tmp_path / "cal")
    argv = ["report", str(calibration.parent), "--holdout", "none", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == f"intrinsics: the refined ones of {calibration} (camera)"
    assert (tmp_path / "r" / "report.md").is_file()


def test_a_rerun_without_intrinsics_removes_the_camera_files(calibrated, tmp_path) -> None:
    """Old and new never mix: camera.yaml and camera_<name>.yaml of an earlier calibration
    go with it; a file of the user's stays."""
    root, _, _ = calibrated
    out = tmp_path / "cal"
    _written(calibrated, out)
    (out / "camera_top.yaml").write_text("an earlier two-camera calibration's\n")
    (out / "notes.txt").write_text("mine\n")
    assert (out / "camera.yaml").is_file()
    argv = ["calibrate", str(root / "data"), "--out", str(out), "--no-report"]
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "calibrated.urdf", "calibration.yaml", "notes.txt"
    ]  # fmt: skip
    assert "intrinsics" not in yaml.safe_load((out / "calibration.yaml").read_text())
    assert (out / "notes.txt").read_text() == "mine\n"


def test_several_cameras_by_name(tmp_path) -> None:
    """With several cameras: camera_<name>.yaml of each refined camera; the dataset gets
    each camera's own; a refined camera of another size or not in the dataset is refused."""
    from tests.calibrate.test_cameras import small_session

    dataset = small_session(n_frames=4).dataset
    bottom = _refined(dataset.camera_models["bottom"])
    replaced, names = dataset_with_intrinsics(dataset, {"bottom": bottom}, "c.yaml")
    assert names == ("bottom",)
    assert replaced.camera_models == {"top": dataset.camera_models["top"], "bottom": bottom}
    assert replaced.camera == dataset.camera  # the first camera, unrefined
    cameras = (RefinedCamera("top", _refined(dataset.camera), {}), RefinedCamera("bottom", bottom, {}))
    written = write_camera_files(cameras, tmp_path)
    assert {k: p.name for k, p in written.items()} == {
        "camera_info.top": "camera_top.yaml", "camera_info.bottom": "camera_bottom.yaml"
    }  # fmt: skip
    assert CameraModel.from_file(tmp_path / "camera_bottom.yaml") == bottom
    small = CameraModel(320, 240, [300.0, 0, 160.0, 0, 300.0, 120.0, 0, 0, 1])
    with pytest.raises(CalibrationError, match=r"c.yaml: key 'intrinsics.top': 320x240 px, but "
                       r"the dataset's camera 'top' is 640x480 px"):  # fmt: skip
        dataset_with_intrinsics(dataset, {"top": small}, "c.yaml")
    assert dataset_with_intrinsics(dataset, {"side": bottom}, "c.yaml") == (dataset, ())
    with pytest.raises(CalibrationError, match=r"the dataset has no camera 'side'"):
        dataset_with_intrinsics(dataset, {"side": bottom}, "c.yaml", every=True)


@pytest.mark.parametrize("foreign", [False, True])
def test_output_folder_owns_a_pattern(tmp_path, foreign: bool) -> None:
    """Owned patterns are replaced whether the folder is swapped whole or entry by entry."""
    out = tmp_path / "out"
    out.mkdir()
    for name in ("camera_top.yaml", "camera.yaml", *(["notes.txt"] if foreign else [])):
        (out / name).write_text("old\n")
    with output_folder(out, ("camera.yaml", "camera_*.yaml")) as folder:
        (folder / "camera_bottom.yaml").write_text("new\n")
    expected = ["camera_bottom.yaml", *(["notes.txt"] if foreign else [])]
    assert sorted(p.name for p in out.iterdir()) == expected


def test_calibrate_refuses_an_out_whose_camera_files_would_replace_an_input(
    calibrated, tmp_path, capsys
) -> None:
    from robot_description.urdf import bundled_path

    root, _, _ = calibrated
    out = tmp_path / "out"
    out.mkdir()
    config = out / "camera_robot.yaml"  # a robot config where camera files go
    shutil.copy(bundled_path("kidsize").with_suffix(".yaml"), config)
    text = config.read_text().replace("urdf: kidsize.urdf", f"urdf: {bundled_path('kidsize')}")
    config.write_text(text)
    argv = ["calibrate", str(root / "data"), "--out", str(out), "--config", str(config)]
    assert main(argv) == 2
    assert "is an input of this command" in capsys.readouterr().err
    assert config.read_text() == text


@pytest.mark.parametrize(
    ("errors", "message"),
    [
        ({"top": {"fx": 0.3}}, r"c.yaml: key 'intrinsics_standard_errors' must map cameras of "
                               r"'intrinsics' \(camera\)"),
        ({"camera": [0.3]}, r"key 'intrinsics_standard_errors.camera' must map parameters"),
        ({"camera": {"fx": -1.0}}, r"key 'intrinsics_standard_errors.camera': negative for \['fx'\]"),
        ({"camera": {"fx": "x"}}, r"key 'intrinsics_standard_errors.camera.fx' must be a finite"),
    ],
)  # fmt: skip
def test_malformed_standard_errors_are_one_line_errors(errors, message) -> None:
    from calibrate.results import CalibrationFileError, refined_from_mapping

    camera = CameraModel(640, 480, [500.0, 0, 320.0, 0, 500.0, 240.0, 0, 0, 1])
    mapping = {"intrinsics": {"camera": camera.to_mapping()}, "intrinsics_standard_errors": errors}
    with pytest.raises(CalibrationFileError, match=message):
        refined_from_mapping(mapping, "c.yaml")
    [back] = refined_from_mapping({"intrinsics": mapping["intrinsics"]}, "c.yaml")
    assert back.model == camera and back.standard_errors == {}
