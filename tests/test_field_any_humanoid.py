"""Field calibration of robots beyond the bundled three: a robot without a neck whose
offset set is chosen on the data (Unitree G1, ``offsets: auto``) and several cameras
(the two-camera kidsize variant, Romeo's stereo pair), on small projected sessions."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from calibrate.field.model import load_field
from calibrate.field.run import calibrate_field
from calibrate.field.session import FieldSession
from calibrate.field.simulate import simulate_field
from calibrate.simulate import SimulationSettings, default_camera, paper_truth
from robot_description.model import RobotModel
from tests.conftest import EXAMPLES, THIRD_PARTY

G1_URDF, G1_CONFIG = THIRD_PARTY["g1"]
TWO_URDF, TWO_CONFIG = EXAMPLES / "kidsize_two_cameras.urdf", EXAMPLES / "kidsize_two_cameras.yaml"
needs_g1 = pytest.mark.skipif(
    not G1_URDF.is_file(), reason=f"third-party URDF not found at {G1_URDF} (../shared/urdf)"
)


def _errors_deg(run, truth: dict[str, float]) -> dict[str, float]:  # noqa: ANN001
    return {n: math.degrees(v - truth.get(n, 0.0)) for n, v in run.offsets.items()}


@needs_g1
def test_g1_offsets_auto_chosen_on_the_field_session_and_recovered() -> None:
    robot = RobotModel.load(G1_URDF, G1_CONFIG)
    assert robot.config.offsets_auto
    field = load_field("kidsize")
    simulation = simulate_field(
        robot, paper_truth(robot.offsets), field, SimulationSettings(n_frames=60, seed=1)
    )
    # the set was chosen on the field session (the carpet's probe saw no carpet there)
    chosen = tuple(simulation.truth)
    assert {"torso_roll", "torso_pitch"} <= set(chosen) < set(robot.offsets)
    session = FieldSession(simulation.dataset, field, simulation.points)
    run = calibrate_field(session, robot=G1_URDF, config=G1_CONFIG)
    # calibration chooses the same set on the same session, and says why it left one out
    assert tuple(run.offsets) == chosen
    notes = [n for n in run.bound.robot.config.notes if n.startswith("offsets: ")]
    assert any("left out" in n for n in notes) and any("kept" in n for n in notes)
    errors, se = _errors_deg(run, simulation.truth), run.standard_errors
    for name, error in errors.items():
        assert abs(error) < max(4 * math.degrees(se[name]), 0.01), (name, error)
        assert abs(error) < 0.06, (name, error)
    dx, dy, dyaw = simulation.placement_error
    assert run.values["place_x"] == pytest.approx(dx, abs=0.003)
    assert run.values["place_y"] == pytest.approx(dy, abs=0.003)
    # no neck yaw: the camera's yaw (pitched 48 deg down) and place_yaw are told apart
    assert math.degrees(run.values["place_yaw"] - dyaw) == pytest.approx(0.0, abs=0.05)


def test_two_cameras_on_the_field_calibrate_jointly(tmp_path: Path) -> None:
    robot = RobotModel.load(TWO_URDF, TWO_CONFIG)
    field = load_field("kidsize")
    simulation = simulate_field(
        robot,
        paper_truth(robot.offsets),
        field,
        SimulationSettings(n_frames=40, seed=2),
        placement_error=(0.012, -0.008, 0.0),  # neck_yaw then takes no placement yaw
        cameras={"top": default_camera(), "bottom": default_camera()},
        robot_reference=str(TWO_URDF),
        robot_config_reference=str(TWO_CONFIG),
    )
    dataset = simulation.dataset
    assert dataset.version == 2 and dataset.camera_names == ("top", "bottom")
    frame_cameras = dataset.frame_cameras()
    seen = frame_cameras[dataset.frames.row_of(simulation.points.frame_ids)]
    assert {"top", "bottom"} == set(seen)
    run = calibrate_field(FieldSession(dataset, field, simulation.points))
    assert set(run.offsets) == set(robot.offsets)  # both cameras' mounts, one joint solve
    errors, se = _errors_deg(run, simulation.truth), run.standard_errors
    for name, error in errors.items():
        assert abs(error) < max(4 * math.degrees(se[name]), 0.01), (name, error)
        assert abs(error) < 0.08, (name, error)
