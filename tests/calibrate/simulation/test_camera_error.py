"""Sessions whose true intrinsics differ from the dataset's (``--camera-error``), and
truths with offsets beyond the robot's offset set: the parser, the projection through
the true camera (against OpenCV), truth.yaml's ``intrinsics:``, the true poses."""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibrate.cli.program import main
from calibrate.exceptions import CalibrationError
from calibrate.session.binding import robot_for_dataset
from calibrate.session.reader import load_dataset
from calibrate.simulation.camera_error import (
    CameraError,
    parse_camera_error,
    true_camera,
    true_cameras,
)
from calibrate.simulation.recording import true_model, truth_of_selection
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.truth import (
    INTRINSICS_KEY,
    read_true_intrinsics,
    read_truth,
    read_truth_mapping,
    true_intrinsics,
)
from calibrate.simulation.writer import write_simulation
from calibrate.targets.carpet.layout import default_carpet
from calibrate.targets.carpet.simulator import simulate
from calibrate.targets.field.model import load_field, nearest_line_distance
from calibrate.targets.field.simulate import (
    FieldSimulationOptions,
    simulate_field,
    write_field_simulation,
)
from ipm.camera import CameraModel
from ipm.ground import pixels_to_ground
from robot_description.model import RobotModel
from robot_description.plumbing.errors import IpmcalError
from tests.conftest import EXAMPLES

#: The issue's checkerboard-like error: focal length +1.5 %, principal point +6/-4 px.
CHECKERBOARD = CameraError(fx_rel=0.015, fy_rel=0.015, cx=6.0, cy=-4.0)
TWO_CAMERAS = (
    str(EXAMPLES / "kidsize_two_cameras.urdf"),
    str(EXAMPLES / "kidsize_two_cameras.yaml"),
)


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


# -- the parser ------------------------------------------------------------------------------


def test_the_parser_reads_every_key_and_unit() -> None:
    error = parse_camera_error("fx=1.5%,fy=1.5%,cx=6,cy=-4,k1=0.01,k2=-0.005")
    assert error == CameraError(fx_rel=0.015, fy_rel=0.015, cx=6.0, cy=-4.0, k1=0.01, k2=-0.005)
    assert parse_camera_error(["fx=7px, cy=2px"]) == CameraError(fx_px=7.0, cy=2.0)
    assert parse_camera_error("k2=0.001") == CameraError(k2=0.001)
    assert parse_camera_error(None) is None
    per_camera = parse_camera_error(["top:fx=1%,cx=6", "bottom:k1=0.01"])
    assert per_camera == {"top": CameraError(fx_rel=0.01, cx=6.0), "bottom": CameraError(k1=0.01)}
    for error in (CHECKERBOARD, CameraError(fx_px=-3.5, fy_rel=-0.02, k1=0.01)):
        assert parse_camera_error(error.text()) == error  # the text form reads back
    assert CameraError().is_zero and CameraError().text() == "none"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("fx=1.5", "fx=1.5 needs a unit: 1.5% (of the nominal focal length) or 1.5px"),
        ("fx=1.5%,fx=2%", "fx given more than once"),
        ("fz=1%", "'fz=1%' is not key=value with a key of fx, fy, cx, cy, k1, k2"),
        ("cx", "'cx' is not key=value"),
        ("cx=6%", "cx is in pixels (6 or 6px)"),
        ("k1=0.1px", "k1 is a plain number (no unit), got 0.1px"),
        ("cy=nan", "cy='nan' is not a finite number"),
        ("fx=abc%", "fx='abc%' is not a finite number"),
        ("fx=60%", "fx must be within +-50 %, got 60 %"),
        ("k2=3", "k2 must be within +-1, got 3"),
        ("", "expected key=value,... with keys"),
        (":fx=1%", "empty camera name before ':'"),
    ],
)
def test_the_parser_refuses_bad_specs_in_one_line(spec: str, message: str) -> None:
    with pytest.raises(CalibrationError, match="--camera-error") as caught:
        parse_camera_error(spec)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_the_parser_refuses_mixed_and_repeated_cameras() -> None:
    with pytest.raises(CalibrationError, match="must be the only one"):
        parse_camera_error(["fx=1%", "top:fx=2%"])
    with pytest.raises(CalibrationError, match="camera 'top' given more than once"):
        parse_camera_error(["top:fx=1%", "top:cx=2"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--camera-error", "fx=2"], "needs a unit"),
        (
            ["--camera-error", "top:fx=2%"],
            "--camera-error top: not a camera of this session (camera)",
        ),
        (
            ["--camera-error", "cx=400"],
            "the true principal point (719.5, 239.5) px would be outside",
        ),
        (
            ["--camera-error", "left:fx=1%", "--robot", TWO_CAMERAS[0], "--config", TWO_CAMERAS[1]],
            "--camera-error left: not a camera of this session (top, bottom)",
        ),
    ],
)
def test_the_command_refuses_a_bad_camera_error_in_one_line_exit_2(
    tmp_path: Path, capsys, args: list[str], message: str
) -> None:
    assert main(["simulate", "--out", str(tmp_path / "ds"), "--frames", "5", *args]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
    assert message in captured.err
    assert not (tmp_path / "ds").exists()


# -- the true camera ---------------------------------------------------------------------------


def test_the_true_camera_carries_the_error_and_no_error_is_the_same_camera() -> None:
    nominal = default_camera()
    assert true_camera(nominal, None) is nominal and true_camera(nominal, CameraError()) is nominal
    true = true_camera(
        nominal, CameraError(fx_rel=0.015, fy_px=-2.0, cx=6, cy=-4, k1=0.01, k2=-0.005)
    )
    assert true.fx == pytest.approx(480.0 * 1.015) and true.fy == pytest.approx(478.0)
    assert (true.cx, true.cy) == (325.5, 235.5)
    np.testing.assert_allclose(true.distortion, [-0.24, 0.075, 0.0005, -0.0003, -0.01])
    assert (true.width, true.height, true.distortion_model) == (640, 480, "plumb_bob")
    # a camera without coefficients gets k1, k2 (plumb_bob: five coefficients)
    pinhole = CameraModel(640, 480, nominal.camera_matrix, "plumb_bob", np.zeros(0))
    np.testing.assert_allclose(
        true_camera(pinhole, CameraError(k1=0.01)).distortion, [0.01, 0, 0, 0, 0]
    )
    named = true_cameras({"top": nominal, "bottom": nominal}, {"top": CHECKERBOARD})
    assert named["bottom"] is nominal and named["top"].cx == 325.5


def _opencv_pixels(camera: CameraModel, R_world_camera, t_world_camera, ground: np.ndarray):  # noqa: ANN001, ANN202
    """(N, 2) OpenCV's projection of the ground points (N, 2) from the poses (N, 3, 3), (N, 3)."""
    points = np.column_stack([ground, np.zeros(len(ground))])
    in_camera = np.einsum("nji,nj->ni", R_world_camera, points - t_world_camera)
    pixels, _ = cv2.projectPoints(
        in_camera.reshape(-1, 1, 3),
        np.zeros(3),
        np.zeros(3),
        camera.camera_matrix,
        camera.distortion,
    )
    return pixels.reshape(-1, 2)


def _detection_poses(sim):  # noqa: ANN001, ANN202
    dataset = sim.dataset
    rows = dataset.detection_frame_index()
    return sim.true_poses.R_world_camera[rows], sim.true_poses.t_world_camera[rows]


def test_a_session_projects_through_the_true_camera() -> None:
    """Each detection's pixel is OpenCV's projection of its marker through the true camera
    within the pixel noise; through the dataset's (nominal) camera it is pixels off."""
    settings = SimulationSettings(n_frames=40, seed=3, noise_px=0.5, camera_error=CHECKERBOARD)
    sim = simulate(kidsize(), {}, settings)
    dataset = sim.dataset
    assert dataset.camera == default_camera()  # the dataset has the nominal camera
    assert sim.true_cameras is not None and sim.true_cameras["camera"].fx == pytest.approx(487.2)
    carpet = default_carpet()
    ground = carpet.positions[carpet.index_of(dataset.detections.marker_ids)]
    R, t = _detection_poses(sim)
    through_true = _opencv_pixels(sim.true_cameras["camera"], R, t, ground)
    through_nominal = _opencv_pixels(dataset.camera, R, t, ground)
    miss = np.linalg.norm(dataset.detections.pixels - through_true, axis=1)
    assert len(miss) > 1000
    assert np.sqrt(np.mean(miss**2)) == pytest.approx(0.5 * math.sqrt(2), rel=0.1)
    assert miss.max() < 6 * 0.5
    nominal_miss = np.linalg.norm(dataset.detections.pixels - through_nominal, axis=1)
    assert np.median(nominal_miss) > 5.0  # the error is real: pixels, not noise


def test_per_camera_errors_reach_only_their_camera() -> None:
    robot = RobotModel.load(*TWO_CAMERAS)
    cameras = {name: default_camera() for name in robot.camera_names}
    settings = SimulationSettings(
        n_frames=20, seed=1, noise_px=0.0, camera_error={"bottom": CHECKERBOARD}
    )
    sim = simulate(robot, {}, settings, cameras=cameras, robot_reference=TWO_CAMERAS[0],
                   robot_config_reference=TWO_CAMERAS[1])  # fmt: skip
    dataset = sim.dataset
    assert sim.true_cameras["top"] is cameras["top"] and sim.true_cameras["bottom"].cx == 325.5
    carpet = default_carpet()
    ground = carpet.positions[carpet.index_of(dataset.detections.marker_ids)]
    R, t = _detection_poses(sim)
    names = dataset.detection_cameras()
    for name in ("top", "bottom"):
        mine = names == name
        expected = _opencv_pixels(sim.true_cameras[name], R[mine], t[mine], ground[mine])
        assert mine.sum() > 100
        np.testing.assert_allclose(dataset.detections.pixels[mine], expected, atol=1e-6)


def test_a_rendered_session_is_rendered_through_the_true_camera() -> None:
    """The ArUco detector finds the markers where the true camera puts them (its own
    error: a few tenths of a pixel), not where the nominal one would."""
    settings = SimulationSettings(n_frames=3, seed=2, render=True, camera_error=CHECKERBOARD)
    sim = simulate(kidsize(), {}, settings)
    carpet = default_carpet()
    detections = sim.dataset.detections
    ground = carpet.positions[carpet.index_of(detections.marker_ids)]
    R, t = _detection_poses(sim)
    true_miss = np.linalg.norm(
        detections.pixels - _opencv_pixels(sim.true_cameras["camera"], R, t, ground), axis=1
    )
    nominal_miss = np.linalg.norm(
        detections.pixels - _opencv_pixels(default_camera(), R, t, ground), axis=1
    )
    assert len(detections) > 50
    assert np.median(true_miss) < 0.5 and np.median(nominal_miss) > 5.0


def test_without_a_camera_error_the_session_is_the_same() -> None:
    base = SimulationSettings(n_frames=30, seed=4, false_positive_rate=0.1, false_kind="mix")
    plain = simulate(kidsize(), {}, base)
    zero = simulate(kidsize(), {}, dataclasses.replace(base, camera_error=CameraError()))
    assert plain.true_cameras is None
    np.testing.assert_array_equal(plain.dataset.detections.pixels, zero.dataset.detections.pixels)
    np.testing.assert_array_equal(
        plain.dataset.detections.marker_ids, zero.dataset.detections.marker_ids
    )


# -- truth.yaml ------------------------------------------------------------------------------


def test_truth_yaml_round_trips_the_true_intrinsics(tmp_path: Path) -> None:
    error = CameraError(fx_rel=0.015, fy_px=-2.5, cx=6.0, cy=-4.0, k1=0.01, k2=-0.005)
    sim = simulate(kidsize(), {}, SimulationSettings(n_frames=10, seed=5, camera_error=error))
    write_simulation(sim, tmp_path / "ds")
    read = read_true_intrinsics(tmp_path / "ds")
    assert read == sim.true_cameras and read["camera"] == true_camera(default_camera(), error)
    assert load_dataset(tmp_path / "ds").camera == default_camera()  # the nominal one
    # the offsets read as before beside it
    assert read_truth(tmp_path / "ds") == pytest.approx(sim.truth)
    # a session without a camera error writes none (and reads back None)
    write_simulation(simulate(kidsize(), {}, SimulationSettings(n_frames=5)), tmp_path / "plain")
    assert INTRINSICS_KEY not in read_truth_mapping(tmp_path / "plain")
    assert read_true_intrinsics(tmp_path / "plain") is None


def test_truth_yaml_intrinsics_of_several_cameras_by_the_command_line(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    args = ["simulate", "--out", str(out), "--frames", "8", "--robot", TWO_CAMERAS[0],
            "--config", TWO_CAMERAS[1], "--camera-error", "top:fx=1%,cx=6",
            "--camera-error", "bottom:k1=0.01"]  # fmt: skip
    assert main(args) == 0
    read = read_true_intrinsics(out)
    assert set(read) == {"top", "bottom"}
    assert read["top"] == true_camera(default_camera(), CameraError(fx_rel=0.01, cx=6.0))
    assert read["bottom"] == true_camera(default_camera(), CameraError(k1=0.01))


def test_a_bad_intrinsics_entry_is_one_line_naming_it() -> None:
    with pytest.raises(
        IpmcalError, match=r"truth.yaml: intrinsics.top: missing key 'width'"
    ) as caught:
        true_intrinsics({"intrinsics": {"top": {"height": 480}}})
    assert "\n" not in str(caught.value)
    with pytest.raises(IpmcalError, match="must map camera names to intrinsics"):
        true_intrinsics({"intrinsics": [1, 2]})
    assert true_intrinsics({"offsets_deg": {}}) is None


# -- the field -------------------------------------------------------------------------------


def test_the_field_is_projected_through_the_true_camera(tmp_path: Path) -> None:
    """Noise-free line points mapped to the ground with the true camera (and true poses)
    lie on the field's lines; with the nominal camera they do not."""
    field = load_field("kidsize")
    settings = SimulationSettings(n_frames=8, seed=1, noise_px=0.0, camera_error=CHECKERBOARD)
    sim = simulate_field(kidsize(), {}, field, settings, FieldSimulationOptions(features=False))
    rows = sim.dataset.frames.row_of(sim.points.frame_ids)
    poses = sim.true_poses

    def distance(camera: CameraModel) -> np.ndarray:
        ground, valid = pixels_to_ground(
            camera, poses.R_world_camera, poses.t_world_camera, sim.points.pixels, rows
        )
        return nearest_line_distance(field, ground[valid, :2])

    assert len(rows) > 300
    assert np.max(distance(sim.true_cameras["camera"])) < 1e-6
    assert np.median(distance(sim.dataset.camera)) > 0.01
    write_field_simulation(sim, tmp_path / "field")
    assert read_true_intrinsics(tmp_path / "field") == sim.true_cameras


# -- truths beyond the robot's offset set ------------------------------------------------------


def test_a_truth_offset_beyond_the_robot_set_enters_the_true_poses() -> None:
    """kidsize's set is the paper's five; a truth with camera_yaw 0.4 deg turns every true
    camera pose about the camera's own up axis (optical -y) by 0.4 deg, and the dataset
    still calibrates the five."""
    robot = kidsize()
    assert "camera_yaw" not in robot.offsets
    settings = SimulationSettings(n_frames=12, seed=6)
    plain = simulate(robot, {"neck_yaw": 0.01}, settings)
    yawed = simulate(robot, {"neck_yaw": 0.01, "camera_yaw": math.radians(0.4)}, settings)
    assert yawed.truth["camera_yaw"] == pytest.approx(math.radians(0.4))
    relative = np.swapaxes(plain.true_poses.R_world_camera, 1, 2) @ yawed.true_poses.R_world_camera
    rotvec = Rotation.from_matrix(relative).as_rotvec()
    np.testing.assert_allclose(rotvec, np.tile([0.0, -math.radians(0.4), 0.0], (12, 1)), atol=1e-12)
    np.testing.assert_allclose(
        plain.true_poses.t_world_camera, yawed.true_poses.t_world_camera, atol=1e-12
    )
    # what the dataset's calibration estimates: the robot config's offsets
    assert robot_for_dataset(yawed.dataset).offsets == robot.offsets


def test_true_model_appends_extra_names_and_takes_aliases_as_the_models() -> None:
    robot = kidsize()
    same, truth = true_model(robot, {"torso_roll": 0.1})
    assert same is robot and truth == {"torso_roll": 0.1}
    extended, truth = true_model(robot, {"camera_roll": 0.2, "camera_yaw": 0.3})
    assert extended.offsets == (*robot.offsets, "camera_yaw")
    assert truth == {"neck_roll": 0.2, "camera_yaw": 0.3}  # camera_roll is neck_roll


def test_truth_of_a_chosen_set_keeps_what_is_not_a_candidate() -> None:
    candidates = ("torso_roll", "torso_pitch", "camera_roll", "camera_pitch", "camera_yaw")
    chosen = ("torso_roll", "torso_pitch", "camera_roll", "camera_yaw")
    truth = {"torso_roll": 0.1, "camera_pitch": 0.2, "joint:waist_yaw_joint": 0.3}
    kept = truth_of_selection(truth, candidates, chosen)
    assert kept == {"torso_roll": 0.1, "joint:waist_yaw_joint": 0.3}
