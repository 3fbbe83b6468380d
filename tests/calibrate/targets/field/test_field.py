"""Field calibration (calibrate/targets/field/): field models, line points, the problem, the solve,
rendering + line detection, the CLI. Small sessions only (docs/field.md has the full runs)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from calibrate.exceptions import DatasetError
from calibrate.session.binding import bind
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.field.model import (
    FieldError,
    FieldModel,
    field_from_mapping,
    load_field,
    nearest_line_distance,
)
from calibrate.targets.field.problem import FieldProblem
from calibrate.targets.field.run import calibrate_field
from calibrate.targets.field.session import FieldSession, load_field_session, read_line_points
from calibrate.targets.field.simulate import FieldSimulationOptions, simulate_field
from calibrate.targets.field.solve import FieldSettings
from ipm.camera import CameraModel
from ipm.ground import pixels_to_ground
from robot_description.model import RobotModel


@pytest.fixture(scope="module")
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@pytest.fixture(scope="module")
def field() -> FieldModel:
    return load_field("kidsize")


def _mapping(name: str = "kidsize") -> dict:
    return yaml.safe_load((Path("calibrate/targets/field/fields") / f"{name}.yaml").read_text())


# ----------------------------------------------------------------------------- field models
def test_bundled_fields_put_the_lines_where_the_rules_do() -> None:
    kid, adult, spl = (load_field(n) for n in ("kidsize", "adultsize", "spl"))
    # humanoid: measured to the outer edges -> centres half a line width inside
    assert kid.half_length == pytest.approx(4.5 - 0.025)
    assert kid.half_width == pytest.approx(3.0 - 0.025)
    assert kid.circles[0, 2] == pytest.approx(0.75 + 0.025)
    marks = kid.features[kid.feature_kinds == "mark"]
    assert sorted(marks[:, 0]) == pytest.approx([-3.0, 0.0, 3.0])  # 1.5 m from the goal line
    assert adult.half_length == pytest.approx(7.0 - 0.025)
    assert sorted(adult.features[adult.feature_kinds == "mark"][:, 0]) == pytest.approx(
        [-4.9, 0.0, 4.9]
    )
    # SPL: measured to the centres of the lines
    assert spl.half_length == pytest.approx(4.5) and spl.half_width == pytest.approx(3.0)
    assert sorted(spl.features[spl.feature_kinds == "mark"][:, 0]) == pytest.approx(
        [-3.2, 0.0, 3.2]
    )
    # 4 L corners of the field + 8 of the areas, 4 + 8 T on the goal lines, 2 on the centre line
    for f in (kid, adult, spl):
        kinds = list(f.feature_kinds)
        assert (kinds.count("L"), kinds.count("T"), kinds.count("X")) == (12, 10, 2)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m["dimensions"].pop("goal_area_width"), "dimensions: missing goal_area_width"),
        (lambda m: m["dimensions"].update(line_width=-0.05), "dimensions.line_width"),
        (lambda m: m["dimensions"].update(goal_area_width=6.0), "goal_area_width (6 m) must be"),
        (lambda m: m["dimensions"].update(paint="white"), "unknown key(s) paint"),
        (lambda m: m.update(measured_to="middle"), "measured_to: expected one of"),
        (lambda m: m.update(format="carpet"), "format: expected 'ipm-calibration-field'"),
    ],
)
def test_field_yaml_errors_name_the_key(edit, message: str) -> None:
    mapping = _mapping()
    edit(mapping)
    with pytest.raises(FieldError, match=re.escape(message)):
        field_from_mapping(mapping, "my_field.yaml")


def test_a_team_field_file_loads(tmp_path: Path) -> None:
    mapping = _mapping("spl")
    mapping["dimensions"]["field_length"] = 7.5  # a smaller lab field
    path = tmp_path / "lab.yaml"
    path.write_text(yaml.safe_dump(mapping))
    assert load_field(path).half_length == pytest.approx(3.75)
    with pytest.raises(FieldError, match="not a bundled field"):
        load_field(tmp_path / "missing.yaml")


def test_distances_match_densely_sampled_lines(field: FieldModel) -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform((-5, -3.5), (5, 3.5), (100, 2))
    samples = []  # every 2 mm: the sampled distance is at most 1 mm long
    for a, b in field.segments:
        n = int(np.linalg.norm(b - a) / 0.002) + 2
        samples.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    angle = np.linspace(0, 2 * np.pi, 2500)
    cx, cy, r = field.circles[0]
    samples.append(np.column_stack([cx + r * np.cos(angle), cy + r * np.sin(angle)]))
    dense = np.concatenate(samples)
    reference = np.min(np.linalg.norm(points[:, None] - dense[None], axis=2), axis=1)
    assert nearest_line_distance(field, points) == pytest.approx(reference, abs=1.1e-3)


# ----------------------------------------------------------------------------- the problem
@pytest.fixture(scope="module")
def small_session(kidsize: RobotModel, field: FieldModel):
    truth = paper_truth(kidsize.offsets)
    sim = simulate_field(kidsize, truth, field, SimulationSettings(n_frames=60, seed=5))
    return sim, FieldSession(sim.dataset, field, sim.points)


def test_jacobian_matches_finite_differences(kidsize, small_session) -> None:
    sim, session = small_session
    problem = FieldProblem(bind(sim.dataset, kidsize), session, gate=5.0)
    x = problem.parameters(
        dict(zip(kidsize.offsets, np.radians([2.0, -1.0, 0.5, 0.8, 1.0]), strict=True)),
        (0.02, -0.01, math.radians(1.0)),
    )
    jac = problem.jacobian(x)
    eps = 1e-7
    numeric = np.column_stack(
        [
            (problem.residuals(x + eps * e) - problem.residuals(x - eps * e)) / (2 * eps)
            for e in np.eye(len(x))
        ]
    )
    # a point whose nearest line changes inside +-eps has no derivative: compare the rest
    good = np.all(np.abs(jac - numeric) < 1e-4 * (1 + np.abs(jac)), axis=1)
    assert good.mean() > 0.999
    # normal equations = J^T J, J^T r
    jtj, jtr, residuals = problem.normal_equations(x)
    assert jtj == pytest.approx(jac.T @ jac, rel=1e-9)
    assert jtr == pytest.approx(jac.T @ residuals.ravel(), rel=1e-9, abs=1e-12)


def test_true_parameters_put_the_points_on_the_lines(kidsize, small_session) -> None:
    sim, session = small_session
    problem = FieldProblem(bind(sim.dataset, kidsize), session, gate=5.0)
    x_true = problem.parameters(sim.truth, sim.placement_error)
    at_truth = problem.statistics(x_true)
    assert at_truth["median_error_m"] < 0.01
    assert (
        problem.statistics(np.zeros_like(x_true))["median_error_m"] > 5 * at_truth["median_error_m"]
    )


def test_calibration_recovers_offsets_and_placement(kidsize, small_session) -> None:
    sim, session = small_session
    truth = sim.truth
    run = calibrate_field(session, FieldSettings(fixed={"neck_yaw": truth["neck_yaw"]}))
    assert "place_yaw" in run.problem.offsets
    for name in ("torso_roll", "torso_pitch", "neck_roll", "neck_pitch"):
        assert math.degrees(run.offsets[name] - truth[name]) == pytest.approx(0.0, abs=0.12)
    dx, dy, dyaw = sim.placement_error
    assert run.values["place_x"] == pytest.approx(dx, abs=0.01)
    assert run.values["place_y"] == pytest.approx(dy, abs=0.01)
    assert math.degrees(run.values["place_yaw"] - dyaw) == pytest.approx(0.0, abs=0.15)
    # by default the yaw offset is estimated and the placement's yaw taken as given
    default = calibrate_field(session)
    assert "place_yaw" not in default.problem.offsets
    assert any("place_yaw not estimated" in n and "neck_yaw" in n for n in default.notes)
    assert math.degrees(default.offsets["neck_yaw"] - truth["neck_yaw"]) == pytest.approx(
        math.degrees(dyaw), abs=0.15
    )


def test_lines_parallel_to_the_heading_get_the_observability_warning(kidsize) -> None:
    # a field of lines along x only: sliding along them (place_x) changes nothing
    stripes = FieldModel(
        name="stripes",
        source="test",
        dimensions={**load_field("kidsize").dimensions},
        measured_to="line_centres",
        segments=np.array([[(-6.0, y), (6.0, y)] for y in (-1.5, -0.5, 0.5, 1.5)]),
        circles=np.zeros((0, 3)),
        features=np.zeros((0, 2)),
        feature_kinds=np.zeros(0, dtype="<U4"),
        posts=np.zeros((0, 2)),
    )
    truth = paper_truth(kidsize.offsets)
    sim = simulate_field(
        kidsize, truth, stripes, SimulationSettings(n_frames=40, seed=2),
        FieldSimulationOptions(placement="centre", placement_error=(0.0, 0.0, 0.0)),
    )  # fmt: skip
    run = calibrate_field(FieldSession(sim.dataset, stripes, sim.points))
    (warning,) = [w for w in run.uncertainty.warnings if "place_x" in w.offsets]
    assert "no residual of this data changes with it" in warning.message


def test_placement_yaw_and_neck_yaw_are_named_as_inseparable(kidsize, small_session) -> None:
    """Estimating both (--estimate-placement xyz): the pair warning names them."""
    from calibrate.assess.uncertainty import offset_uncertainty

    sim, session = small_session
    problem = FieldProblem(bind(sim.dataset, kidsize), session, gate=0.25)
    x = problem.parameters(sim.truth, sim.placement_error)
    warnings = offset_uncertainty(problem, x, loss="cauchy", scale=0.01).warnings
    pairs = [set(w.offsets) for w in warnings if w.kind == "pair"]
    assert {"neck_yaw", "place_yaw"} in pairs


# ----------------------------------------------------------------------------- files
def test_line_points_file_errors_name_file_and_line(tmp_path: Path, small_session) -> None:
    sim, _ = small_session
    path = tmp_path / "line_points.csv"
    path.write_text("frame,u,v,kind\n0,10.5,20.0,line\n1,5,6,corner\n")
    with pytest.raises(DatasetError, match=r"line_points.csv:3: kind: expected one of"):
        read_line_points(path)
    path.write_text("frame,u,v,kind\n0,1000.0,20.0,line\n")
    with pytest.raises(DatasetError, match=r"line_points.csv:2: pixel \(1000, 20\) outside"):
        read_line_points(path, sim.dataset)
    path.write_text("frame,u,v,kind\n0,x,20.0,line\n")
    with pytest.raises(DatasetError, match=r"line_points.csv:2: u, v: expected numbers"):
        read_line_points(path)


# ----------------------------------------------------------------------------- render + detect
def test_rendered_line_points_lie_on_the_lines(kidsize, field) -> None:
    """Tiny rendered images (distractors, exposure): the detected points, mapped with the
    true camera poses, lie on the field lines (a few px of a 160x120 image)."""
    camera = CameraModel(
        width=320,
        height=240,
        camera_matrix=np.array([[240.0, 0.0, 159.5], [0.0, 240.0, 119.5], [0.0, 0.0, 1.0]]),
        distortion_model="plumb_bob",
        distortion=np.array([-0.25, 0.08, 0.0005, -0.0003, -0.01]),
    )
    truth = paper_truth(kidsize.offsets)
    sim = simulate_field(
        kidsize, truth, field, SimulationSettings(n_frames=6, seed=3, render=True),
        FieldSimulationOptions(camera=camera),
    )  # fmt: skip
    assert len(sim.images) == 6 and sim.images[0].shape == (240, 320, 3)
    points = sim.points
    assert len(points) > 200
    rows = sim.dataset.frames.row_of(points.frame_ids)
    ground, valid = pixels_to_ground(
        camera, sim.true_poses.R_world_camera, sim.true_poses.t_world_camera, points.pixels, rows
    )
    lines = points.kinds[valid] == "line"
    distance = nearest_line_distance(field, ground[valid, :2][lines])
    assert np.median(distance) < 0.01
    assert np.mean(distance < 0.05) > 0.9  # the ball, the posts' feet: a few


def test_crossings_are_found_where_the_lines_meet() -> None:
    """An L and a T seen from 0.5 m: their kinds, and positions within 1 cm on the ground."""
    from calibrate.simulation.settings import default_camera
    from calibrate.targets.carpet.render import look_pose
    from calibrate.targets.field.crossings import frame_crossings
    from ipm.ground import ground_to_pixels

    camera = default_camera()
    R, t = look_pose(0.5, math.radians(40.0), 0.0)
    lines = [((0.6, -0.3), (0.6, 0.3)), ((0.6, 0.3), (1.2, 0.3)), ((0.9, -0.3), (0.9, 0.3))]
    # an L at (0.6, 0.3); a T where (0.9, y) meets the x line (0.6..1.2, 0.3)
    samples = np.concatenate(
        [a + np.linspace(0, 1, 60)[:, None] * (np.subtract(b, a)) for a, b in lines]
    )
    world = np.column_stack([samples, np.zeros(len(samples))])
    pixels, valid = ground_to_pixels(camera, R[None], t[None], world, np.zeros(len(world), int))
    rng = np.random.default_rng(1)
    found, kinds = frame_crossings(
        pixels[valid] + rng.normal(0, 0.3, (valid.sum(), 2)), camera, rng
    )
    ground, _ = pixels_to_ground(camera, R[None], t[None], found, np.zeros(len(found), int))
    by_kind = {k: ground[kinds == k, :2] for k in set(kinds.tolist())}
    assert set(by_kind) == {"L", "T"}
    assert np.min(np.linalg.norm(by_kind["L"] - (0.6, 0.3), axis=1)) < 0.01
    assert np.min(np.linalg.norm(by_kind["T"] - (0.9, 0.3), axis=1)) < 0.01


def test_cli_simulate_detect_calibrate_a_field_dataset(tmp_path: Path, capsys) -> None:
    data, out = tmp_path / "field", tmp_path / "calibration"
    assert main(["simulate", "--target", "field", "--frames", "40", "--out", str(data),
                 "--placement-error", "0.05,-0.06,0.5"]) == 0  # fmt: skip
    session = load_field_session(data)
    assert session.dataset.metadata["target"] == "field" and len(session.points) > 1000
    assert not (data / "detections.csv").exists() and not (data / "carpet.yaml").exists()
    assert main(["calibrate", str(data), "--out", str(out), "--estimate-placement", "xy"]) == 0
    text = capsys.readouterr().out
    assert "place_x" in text and "line points used" in text
    result = yaml.safe_load((out / "calibration.yaml").read_text())
    assert result["target"] == "field" and result["estimated"][-2:] == ["place_x", "place_y"]
    # what ipmcal compare reads, as in a carpet calibration.yaml
    assert set(result["standard_errors_deg"]) == set(result["offsets_deg"])
    assert result["robot"] == "kidsize" and "calibrated_at" in result
    # (beyond +-pi cm: the solvers wrap parameters at +-pi units as angles)
    assert result["placement_error"]["place_x"] == pytest.approx(0.05, abs=0.01)
    assert result["placement_error"]["place_y"] == pytest.approx(-0.06, abs=0.01)
    assert (out / "calibrated.urdf").is_file() and (out / "figures" / "field_points.png").is_file()
    # carpet-only options are refused in one line, exit 2
    assert (
        main(["simulate", "--target", "field", "--false-frac", "0.1", "--out", str(tmp_path / "x")])
        == 2
    )
    assert "--false-frac: false marker detections are a carpet session's" in capsys.readouterr().err
    assert main(["calibrate", str(data), "--out", str(out), "--paper"]) == 2
    assert "apply to carpet datasets only" in capsys.readouterr().err
    assert main(["report", str(out)]) == 2  # not a traceback: the report is calibrate's
    assert "a field calibration" in capsys.readouterr().err
    # a bad target or a missing field: one line naming the key
    text = (data / "dataset.yaml").read_text()
    (data / "dataset.yaml").write_text(text.replace("target: field", "target: moon"))
    assert main(["calibrate", str(data), "--out", str(out)]) == 2
    assert (
        "dataset.yaml: target: expected one of carpet, field, got 'moon'" in capsys.readouterr().err
    )
    (data / "dataset.yaml").write_text(text.replace("field: field.yaml", "field: lab.yaml"))
    assert main(["calibrate", str(data), "--out", str(out)]) == 2
    assert "dataset.yaml: field: 'lab.yaml' is not a file beside" in capsys.readouterr().err
