"""Field calibration of robots beyond the bundled three: a robot without a neck whose
offset set is chosen on the data (Unitree G1, ``offsets: auto``) and several cameras
(the two-camera kidsize variant, Romeo's stereo pair), on small projected sessions."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from calibrate.cli.program import main
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.truth import paper_truth
from calibrate.targets.field.model import load_field
from calibrate.targets.field.run import calibrate_field
from calibrate.targets.field.session import FieldSession, load_field_session
from calibrate.targets.field.simulate import FieldSimulationOptions, simulate_field
from calibrate.targets.field.solve import FieldSettings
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
    run = calibrate_field(session, FieldSettings(robot=G1_URDF, config=G1_CONFIG))
    # calibration chooses the same set on the same session, and says why it left one out
    assert tuple(run.offsets) == chosen
    notes = [n for n in run.bound.robot.config.notes if n.startswith("offsets: ")]
    assert any("left out" in n for n in notes) and any("kept" in n for n in notes)
    # ... and that its true value would go into the mapping, and how to hold it instead
    for name in set(robot.offsets) - set(chosen):
        assert any(n.startswith(f"{name} not estimated") and "--fix" in n for n in run.notes)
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
        FieldSimulationOptions(
            placement_error=(0.012, -0.008, 0.0),  # neck_yaw then takes no placement yaw
            cameras={"top": default_camera(), "bottom": default_camera()},
            robot_reference=str(TWO_URDF),
            robot_config_reference=str(TWO_CONFIG),
        ),
    )
    dataset = simulation.dataset
    assert dataset.version == 2 and dataset.camera_names == ("top", "bottom")
    frame_cameras = dataset.frame_cameras()
    seen = frame_cameras[dataset.frames.row_of(simulation.points.frame_ids)]
    assert {"top", "bottom"} == set(seen)
    run = calibrate_field(FieldSession(dataset, field, simulation.points))
    assert set(run.offsets) == set(robot.offsets)  # both cameras' mounts, one joint solve
    assert [r.name for r in run.cameras] == ["top", "bottom"]
    from calibrate.targets.field.report import field_figure

    legends = [ax.get_legend() for ax in field_figure(run).axes]
    assert all(
        {t.get_text() for t in legend.get_texts()} == {"top", "bottom"} for legend in legends
    )
    errors, se = _errors_deg(run, simulation.truth), run.standard_errors
    for name, error in errors.items():
        assert abs(error) < max(4 * math.degrees(se[name]), 0.01), (name, error)
        assert abs(error) < 0.08, (name, error)


def test_cli_two_camera_field_session_and_refusals(tmp_path: Path, capsys) -> None:
    data, out = tmp_path / "field", tmp_path / "calibration"
    robot = ["--robot", str(TWO_URDF), "--config", str(TWO_CONFIG)]
    assert main(["simulate", "--target", "field", *robot, "--cameras", "top,bottom",
                 "--frames", "30", "--seed", "3", "--placement-error", "0.01,0.01,0",
                 "--out", str(data)]) == 0  # fmt: skip
    session = load_field_session(data)
    assert session.dataset.camera_names == ("top", "bottom")
    assert main(["calibrate", str(data), "--out", str(out), "--no-report"]) == 0
    text = capsys.readouterr().out
    assert "per camera" in text and "bottom alone" in text
    result = yaml.safe_load((out / "calibration.yaml").read_text())
    assert set(result["cameras"]) == {"top", "bottom"}
    for name, camera in result["cameras"].items():
        assert camera["detections_used"] > 100 and camera["median_error_m"] < 0.01
        alone = camera["alone"]["offsets_deg"]
        assert f"{name}/camera_roll" in alone and "torso_roll" in alone
        other = "bottom" if name == "top" else "top"
        assert not any(n.startswith(other + "/") for n in alone)
    # camera-only mode: the bottom camera against the shared offsets found above
    bottom, later = tmp_path / "bottom", tmp_path / "later"
    assert main(["simulate", "--target", "field", *robot, "--cameras", "bottom",
                 "--frames", "30", "--seed", "4", "--out", str(bottom)]) == 0  # fmt: skip
    assert main(["calibrate", str(bottom), "--out", str(later), "--no-report", "--fix-from",
                 str(out / "calibration.yaml"), "--fix", "torso_roll,torso_pitch,neck_pitch,neck_yaw"
                 ]) == 0  # fmt: skip
    held = yaml.safe_load((later / "calibration.yaml").read_text())
    assert held["estimated"][:3] == [
        "bottom/camera_roll",
        "bottom/camera_pitch",
        "bottom/camera_yaw",
    ]
    assert held["fixed_offsets_deg"]["torso_roll"] == pytest.approx(
        result["offsets_deg"]["torso_roll"]
    )
    capsys.readouterr()
    # bad input: one line, exit 2
    for argv, message in (
        (["simulate", "--target", "field", *robot, "--cameras", "top,side", "--out",
          str(tmp_path / "x")], "--cameras top,side: give distinct cameras of the robot config"),
        (["calibrate", str(data), "--out", str(tmp_path / "y"), "--global-start"],
         "--global-start/--no-global-start apply to carpet datasets only"),
        (["calibrate", str(data), "--out", str(tmp_path / "y"), "--fix", "neck_tilt"],
         "--fix: unknown offset 'neck_tilt'"),
    ):  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err


def test_detect_reads_each_camera_images_folder(tmp_path: Path) -> None:
    from calibrate.targets.field.detect import detect_field_dataset

    data = tmp_path / "field"
    assert main(["simulate", "--target", "field", "--robot", str(TWO_URDF), "--config",
                 str(TWO_CONFIG), "--frames", "2", "--render", "--out", str(data)]) == 0  # fmt: skip
    assert sorted(p.name for p in (data / "images").iterdir()) == ["bottom", "top"]
    points, report = detect_field_dataset(data)
    assert report.images == 4
    session = load_field_session(data)
    cameras = session.dataset.frame_cameras()[session.point_frame_index()]
    assert set(cameras) == {"top", "bottom"} and len(points) == len(session.points)


@needs_g1
def test_g1_with_every_offset_true_needs_the_left_out_one_held() -> None:
    import dataclasses

    loaded = RobotModel.load(G1_URDF, G1_CONFIG)
    # a real G1 has all five offsets, camera_pitch too: the field cannot tell it from
    # torso_pitch, so the default leaves it out and torso_pitch carries it
    robot = RobotModel(dataclasses.replace(loaded.config, offsets_auto=False), loaded.offsets)
    field = load_field("kidsize")
    simulation = simulate_field(
        robot, paper_truth(robot.offsets), field, SimulationSettings(n_frames=60, seed=2)
    )
    session = FieldSession(simulation.dataset, field, simulation.points)
    default = calibrate_field(session, FieldSettings(robot=G1_URDF, config=G1_CONFIG))
    assert "camera_pitch" not in default.offsets
    assert abs(_errors_deg(default, simulation.truth)["torso_pitch"]) > 0.5
    assert any(n.startswith("camera_pitch not estimated") for n in default.notes)
    # held at its value (a carpet calibration's; here the truth), the rest come out right
    truth = simulation.truth
    held = calibrate_field(
        session, FieldSettings(robot=G1_URDF, config=G1_CONFIG, fixed={"camera_pitch": truth["camera_pitch"]})
    )
    assert held.offsets["camera_pitch"] == truth["camera_pitch"]
    assert not any(n.startswith("camera_pitch not estimated") for n in held.notes)
    errors = _errors_deg(held, truth)
    assert max(abs(e) for e in errors.values()) < 0.06, errors
