"""The model choice's candidates beyond the mount rotations: every camera's mount yaw,
its focal length, principal point, position and radial distortion; a chosen model with
intrinsics written as refined cameras, read back by ``ipmcal report``, with the time
offset estimated again."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from calibrate import pipeline
from calibrate.pipeline import calibrate_dataset, rebuild_run
from calibrate.results import write_results
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.camera_error import CameraError
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.truth import paper_truth
from calibrate.solve.candidates import intrinsic_candidate, model_candidates
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel
from tests.conftest import EXAMPLES

DEG = math.pi / 180
#: f +1.5 %, principal point +6/-4 px (``--camera-error fx=1.5%,fy=1.5%,cx=6,cy=-4``)
CAMERA_ERROR = CameraError(fx_rel=0.015, fy_rel=0.015, cx=6.0, cy=-4.0)
TWO_URDF = EXAMPLES / "kidsize_two_cameras.urdf"
TWO_CONFIG = EXAMPLES / "kidsize_two_cameras.yaml"


def _session(extra=None, *, seed: int, frames: int = 150, two: bool = False, **settings):  # noqa: ANN001, ANN003, ANN202
    """A kid-size carpet session with the paper's truth plus ``extra`` true offsets."""
    robot = RobotModel.load(TWO_URDF, TWO_CONFIG) if two else RobotModel.load("kidsize")
    truth = {**paper_truth(robot.offsets), **(extra or {})}
    cameras = {n: default_camera() for n in robot.camera_names} if two else None
    sim = simulate(
        robot, truth, SimulationSettings(n_frames=frames, seed=seed, **settings),
        robot_reference=str(TWO_URDF) if two else "kidsize",
        robot_config_reference=str(TWO_CONFIG) if two else None, cameras=cameras,
    )  # fmt: skip
    return sim, truth


def _decision(run, word: str):  # noqa: ANN001, ANN202
    return next(d for d in run.model_choice.decisions if word in d.candidate.label)


@pytest.fixture(scope="module")
def camera_error(tmp_path_factory):  # noqa: ANN201
    """A session seen through f +1.5 %, pp +6/-4 px: calibrated with the defaults,
    written, and rebuilt as ``ipmcal report`` rebuilds it."""
    root = tmp_path_factory.mktemp("camera_error")
    sim, truth = _session(seed=1, camera_error=CAMERA_ERROR)
    write_dataset(sim.dataset, root / "data")
    run = calibrate_dataset(load_dataset(root / "data"))
    paths = write_results(run, root / "out", dataset_path=str(root / "data"))
    rebuilt, _ = rebuild_run(root / "out")
    return run, truth, paths, rebuilt


def test_the_focal_length_joins_and_is_found(camera_error) -> None:
    run, truth, _, _ = camera_error
    added = [c.parameters for c in run.model_choice.added]
    assert ("camera/fx", "camera/fy") in added
    [camera] = run.intrinsics
    assert camera.name == "camera" and set(camera.standard_errors) >= {"fx", "fy"}
    nominal = default_camera()
    for kind, true in (("fx", 1.015 * nominal.fx), ("fy", 1.015 * nominal.fy)):
        assert abs(getattr(camera.model, kind) - true) < 3 * camera.standard_errors[kind]
    # the offsets are offsets: no intrinsic parameter among them, nor in the problem
    assert not any("/" in n for n in run.offsets) and run.problem.intrinsics is None
    assert run.problem.camera == camera.model  # the offsets are fitted at these intrinsics


def test_the_principal_point_is_the_neck_pitch_on_the_carpet(camera_error) -> None:
    """A principal point shift turns every ray as a camera rotation does: cy is the neck
    pitch's copy on a carpet (the neck pitch takes it), cx the mount yaw's."""
    run, truth, _, _ = camera_error
    principal = _decision(run, "principal point")
    assert not principal.added
    assert principal.reason.startswith("not determinable") and "camera/cy" in principal.reason
    error = math.degrees(run.offsets["neck_pitch"] - truth["neck_pitch"])
    assert abs(abs(error) - math.degrees(4.0 / (1.015 * default_camera().fy))) < 0.1
    assert run.after["rms_m"] < 0.01  # the ground mapping is right all the same


def test_calibration_yaml_camera_file_and_report(camera_error) -> None:
    run, _, paths, rebuilt = camera_error
    assert paths["camera_info.camera"].name == "camera.yaml"
    mapping = yaml.safe_load(paths["calibration"].read_text())
    assert set(mapping["intrinsics"]) == {"camera"} and "intrinsics_standard_errors" in mapping
    assert not any("/" in n for n in mapping["offsets_deg"])
    assert mapping["model"]["added"] and any(
        a == ["camera/fx", "camera/fy"] for a in mapping["model"]["added"]
    )
    # ipmcal report: the same problem on the refined cameras, the same numbers
    assert rebuilt.problem.camera == run.problem.camera
    # (the offsets through calibration.yaml's degrees: equal to the last bits)
    for key in ("before", "after"):
        assert getattr(rebuilt, key) == pytest.approx(getattr(run, key), rel=1e-12)
    assert rebuilt.offsets == pytest.approx(run.offsets, abs=1e-12)
    assert rebuilt.intrinsics[0].model == run.intrinsics[0].model
    np.testing.assert_array_equal(rebuilt.problem.inlier, run.problem.inlier)


def test_a_clean_session_adds_no_intrinsics_and_no_position() -> None:
    sim, truth = _session(seed=3)
    run = calibrate_dataset(sim.dataset)
    assert run.model_choice.added == () and run.intrinsics == ()
    assert tuple(run.offsets) == tuple(truth)
    decision = _decision(run, "focal length")
    assert not decision.added and decision.reason.startswith("not needed")
    assert "camera position" not in " ".join(d.candidate.label for d in run.model_choice.decisions)
    assert "radial" not in " ".join(d.candidate.label for d in run.model_choice.decisions)


def test_the_camera_position_is_determined_and_found(monkeypatch) -> None:
    """The carpet determines a camera's position on its mount: x, y from where the ground
    points land, z from their scale (with the focal length fixed). Offered on request
    only (pipeline.OFFER_POSITION)."""
    monkeypatch.setattr(pipeline, "OFFER_POSITION", True)
    true = {"camera_x": 0.010, "camera_y": -0.005, "camera_z": 0.010}
    sim, truth = _session(true, seed=5)
    run = calibrate_dataset(sim.dataset)
    assert [c.parameters for c in run.model_choice.added] == [tuple(true)]
    se = dict(zip(run.problem.offsets, run.selfcheck.uncertainty.standard_errors, strict=True))
    for name, value in true.items():
        assert abs(run.offsets[name] - value) < 3 * se[name] + 2e-4  # within 0.2 mm beyond
    five = [k for k in run.offsets if k not in true]
    assert max(abs(math.degrees(run.offsets[k] - truth[k])) for k in five) < 0.06


def test_every_camera_is_offered_its_candidates() -> None:
    robot = RobotModel.load(TWO_URDF, TWO_CONFIG)
    models = [default_camera(), default_camera()]
    offsets = tuple(n for n in robot.offsets if n != "bottom/camera_yaw")
    labels = [c.label for c in model_candidates(offsets, robot.camera_names, models,
                                                mounts=True, has_neck=True)]  # fmt: skip
    assert labels == [
        "the mount's yaw (top/camera_yaw)", "the mount's pitch (top/camera_pitch)",
        "the focal length (top/fx, top/fy)", "the principal point (top/cx, top/cy)",
        "the camera position (top/camera_x, top/camera_y, top/camera_z)",
        "the radial distortion (top/k1, top/k2)",
        "the mount's yaw (bottom/camera_yaw)",
        "the focal length (bottom/fx, bottom/fy)", "the principal point (bottom/cx, bottom/cy)",
        "the camera position (bottom/camera_x, bottom/camera_y, bottom/camera_z)",
        "the radial distortion (bottom/k1, bottom/k2)",
    ]  # fmt: skip
    candidates = model_candidates(robot.offsets, robot.camera_names, [None, models[1]],
                                  mounts=False, has_neck=True)  # fmt: skip
    assert [c.label.split(" (")[0] for c in candidates] == [
        "the focal length", "the principal point", "the camera position", "the radial distortion"
    ]  # fmt: skip
    radial = candidates[-1]
    assert intrinsic_candidate(radial) and not intrinsic_candidate(candidates[2])
    assert not radial.offered(robot.offsets) and radial.offered((*robot.offsets, *candidates[0].parameters))
    focal, principal, position = candidates[:3]
    assert focal.shown(np.array([0.015, 0.0]), np.array([0.001, 0.001])).startswith(
        "bottom/fx +1.5 +- 0.1 %"
    )
    assert principal.shown(np.array([6 / 480, 0.0]), np.array([0.0, 0.0])).startswith(
        "bottom/cx +6 +- 0 px"
    )
    assert position.shown(np.array([0.01, 0, 0]), np.zeros(3)).startswith("bottom/camera_x +10 +- 0 mm")


def test_the_second_cameras_focal_length_on_a_two_camera_robot() -> None:
    sim, truth = _session(
        seed=2, two=True, camera_error={"bottom": CameraError(fx_rel=0.015, fy_rel=0.015)}
    )
    run = calibrate_dataset(sim.dataset)
    added = [c.parameters for c in run.model_choice.added]
    assert ("bottom/fx", "bottom/fy") in added and ("top/fx", "top/fy") not in added
    [camera] = run.intrinsics
    assert camera.name == "bottom"
    assert abs(camera.model.fx - 1.015 * default_camera().fx) < 3 * camera.standard_errors["fx"]
    worst = max(abs(math.degrees(v - truth[k])) for k, v in run.offsets.items() if k in truth)
    assert worst < 0.1


def test_the_time_offset_again_after_the_intrinsics_joined() -> None:
    """A continuous session stamped 25 ms late, seen through f +1.5 %: the time offset is
    estimated with the paper's five, the focal length joins, then the time offset again
    on the refined cameras."""
    sim, _ = _session(seed=4, frame_interval=1 / 30, latency=0.025, camera_error=CAMERA_ERROR)
    run = calibrate_dataset(sim.dataset)
    assert ("camera/fx", "camera/fy") in [c.parameters for c in run.model_choice.added]
    latency = run.time_offset
    assert latency.estimated and abs(latency.value + 0.025) < 3 * latency.standard_error + 2e-4
    assert run.bound.dataset.camera == run.intrinsics[0].model
