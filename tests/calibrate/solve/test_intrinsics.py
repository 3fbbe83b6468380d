"""Camera intrinsics as parameters of the point problem: names and units, the Jacobian
against central differences, the normal equations against the dense J^T W J, the
problem's derived views, and a session whose true intrinsics differ from the dataset's."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from calibrate.assess.uncertainty import reported_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.session.binding import bind
from calibrate.session.dataset import Dataset
from calibrate.simulation.assembly import simulated_dataset
from calibrate.simulation.projection import project_known_points, sightings_of, with_pixel_noise
from calibrate.simulation.recording import record_session
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.sightings import detections_of, merge_sightings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.intrinsics import INTRINSIC_PARAMETERS
from calibrate.solve.latency import time_offset_problem
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import solve
from calibrate.targets.carpet.layout import default_carpet
from calibrate.targets.carpet.simulator import carpet_points, simulate
from ipm.camera import CameraModel
from robot_description.model import RobotModel
from tests.conftest import EXAMPLES

TWO_CAMERAS = (
    str(EXAMPLES / "kidsize_two_cameras.urdf"),
    str(EXAMPLES / "kidsize_two_cameras.yaml"),
)
#: A wide-angle camera with equidistant (fisheye) distortion.
FISHEYE = CameraModel(
    640,
    480,
    [[300.0, 0.0, 322.0], [0.0, 302.0, 236.0], [0.0, 0.0, 1.0]],
    "equidistant",
    [-0.02, 0.004, -0.001, 0.0002],
)
FOUR = ("fx", "fy", "cx", "cy")


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def two_camera_robot() -> RobotModel:
    return RobotModel.load(*TWO_CAMERAS)


@cache
def problem_of(session: str, residual: str) -> CalibrationProblem:
    """A small session's problem (every detection with a ground point): ``one`` (the
    default plumb_bob camera), ``fisheye``, ``two`` (a plumb_bob and a fisheye camera)."""
    settings = SimulationSettings(n_frames=24, seed=4)
    if session == "two":
        robot = two_camera_robot()
        sim = simulate(
            robot, paper_truth(robot.offsets), settings,
            cameras={"top": default_camera(), "bottom": FISHEYE},
            robot_reference=TWO_CAMERAS[0], robot_config_reference=TWO_CAMERAS[1],
        )  # fmt: skip
    else:
        robot = kidsize()
        camera = FISHEYE if session == "fisheye" else default_camera()
        sim = simulate(robot, paper_truth(robot.offsets), settings, camera=camera)
    bound = bind(sim.dataset, robot)
    return CalibrationProblem.build(bound, rule=OutlierRule(passes=0), residual=residual)


def every_intrinsic(problem: CalibrationProblem) -> list[str]:
    labels = ["camera"] if len(problem.camera_names) == 1 else list(problem.camera_names)
    return [f"{c}/{k}" for c in labels for k in INTRINSIC_PARAMETERS]


def a_point(problem: CalibrationProblem, rng: np.random.Generator) -> np.ndarray:
    """Offsets of a few tenths of a degree and intrinsics of about a percent."""
    k = len(problem.offsets) - len(problem.intrinsics.names)
    return np.r_[np.radians(rng.uniform(-0.5, 0.5, k)), rng.uniform(-0.02, 0.02, k_i(problem))]


def k_i(problem: CalibrationProblem) -> int:
    return len(problem.intrinsics.names)


def central_differences(problem: CalibrationProblem, x: np.ndarray, step: float) -> np.ndarray:
    columns = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = step
        columns.append((problem.residuals(x + e) - problem.residuals(x - e)) / (2 * step))
    return np.column_stack(columns)


# -- names and units ----------------------------------------------------------------


def test_parameters_come_after_the_offsets_in_their_units() -> None:
    base = problem_of("one", "ground")
    problem = base.with_intrinsics(every_intrinsic(base))
    assert problem.offsets == (*base.offsets, *every_intrinsic(base))
    assert problem.outlier_x.shape == (len(problem.offsets),)
    np.testing.assert_array_equal(problem.outlier_x[len(base.offsets) :], 0.0)
    nominal = base.camera
    x = np.r_[np.zeros(len(base.offsets)), 0.015, -0.01, 0.0125, -0.01, 0.02, -0.03]
    values = problem.intrinsic_values(x)
    assert values == pytest.approx(
        {
            "camera/fx": nominal.fx * 1.015,
            "camera/fy": nominal.fy * 0.99,
            "camera/cx": nominal.cx + 0.0125 * nominal.fx,
            "camera/cy": nominal.cy - 0.01 * nominal.fy,
            "camera/k1": nominal.distortion[0] + 0.02,
            "camera/k2": nominal.distortion[1] - 0.03,
        },
        rel=1e-14,
    )
    refined = problem.refined_cameras(x)["camera"]
    assert (refined.fx, refined.cy, refined.distortion[0]) == (
        values["camera/fx"], values["camera/cy"], values["camera/k1"],
    )  # fmt: skip
    np.testing.assert_array_equal(refined.distortion[2:], nominal.distortion[2:])
    scales = problem.intrinsics.scales
    np.testing.assert_array_equal(
        scales, [nominal.fx, nominal.fy, nominal.fx, nominal.fy, 1.0, 1.0]
    )
    assert base.intrinsic_values(np.zeros(len(base.offsets))) == {}


def test_two_cameras_are_named_by_the_robots_camera_names() -> None:
    base = problem_of("two", "ground")
    problem = base.with_intrinsics(["bottom/cx", "top/fx"])
    assert problem.offsets[-2:] == ("bottom/cx", "top/fx")
    x = np.r_[np.zeros(len(base.offsets)), 0.01, 0.02]
    refined = problem.refined_cameras(x)
    assert set(refined) == {"top", "bottom"}
    assert refined["bottom"].cx == pytest.approx(FISHEYE.cx + 0.01 * FISHEYE.fx)
    assert refined["bottom"].distortion_model == "equidistant"
    assert refined["top"].fx == pytest.approx(default_camera().fx * 1.02)


@pytest.mark.parametrize(
    ("names", "message"),
    [
        (["fx"], r"intrinsic parameter 'fx': expected <camera>/<kind> \(camera/<fx\|fy"),
        (["camera/k3"], "intrinsic parameter 'camera/k3': expected"),
        (["top/fx"], "intrinsic parameter 'top/fx': expected"),
        (["camera/fx", "camera/fx"], "'camera/fx' is named twice"),
    ],
)
def test_bad_names_are_refused_in_one_line(names, message) -> None:
    with pytest.raises(CalibrationError, match=message) as error:
        problem_of("one", "ground").with_intrinsics(names)
    assert "\n" not in str(error.value)


def test_more_parameters_come_after_the_first_ones() -> None:
    base = problem_of("one", "ground")
    problem = base.with_intrinsics(["camera/cx"]).with_intrinsics(["camera/fx"])
    assert problem.offsets[-2:] == ("camera/cx", "camera/fx")
    with pytest.raises(CalibrationError, match="'camera/cx' is named twice"):
        problem.with_intrinsics(["camera/cx"])


# -- nothing changes at the dataset's intrinsics --------------------------------------


@pytest.mark.parametrize("session", ["one", "fisheye", "two"])
@pytest.mark.parametrize("residual", ["ground", "image"])
def test_at_the_nominal_intrinsics_the_residuals_are_the_problems_own(session, residual) -> None:
    base = problem_of(session, residual)
    problem = base.with_intrinsics(every_intrinsic(base))
    x = np.radians(np.linspace(-0.4, 0.3, len(base.offsets)))
    x_full = np.r_[x, np.zeros(k_i(problem))]
    np.testing.assert_array_equal(problem.residuals(x_full), base.residuals(x))
    np.testing.assert_array_equal(problem.cost(x_full), base.cost(x))
    # and the offsets' Jacobian columns are the problem's own
    np.testing.assert_allclose(
        problem.jacobian(x_full)[:, : len(x)], base.jacobian(x), rtol=0, atol=1e-12
    )


# -- the Jacobian and the normal equations ------------------------------------------


@pytest.mark.parametrize("session", ["one", "fisheye", "two"])
@pytest.mark.parametrize("residual", ["ground", "image"])
def test_jacobian_matches_central_differences(session, residual) -> None:
    base = problem_of(session, residual)
    problem = base.with_intrinsics(every_intrinsic(base))
    rng = np.random.default_rng(len(session) + len(residual))
    for x in (
        a_point(problem, rng),
        np.r_[a_point(problem, rng)[: len(base.offsets)], [0.0] * k_i(problem)],
    ):
        jacobian = problem.jacobian(x)
        numeric = central_differences(problem, x, 1e-6)
        scale = np.abs(numeric).max(axis=0)
        assert np.all(scale > 0), "every parameter moves the residuals"
        error = np.abs(jacobian - numeric).max(axis=0)
        assert np.all(error <= 1e-6 * scale), dict(zip(problem.offsets, error / scale, strict=True))


@pytest.mark.parametrize("session", ["one", "two"])
@pytest.mark.parametrize("residual", ["ground", "image"])
def test_normal_equations_equal_the_dense_jtwj(session, residual) -> None:
    base = problem_of(session, residual)
    problem = base.with_intrinsics(every_intrinsic(base))
    rng = np.random.default_rng(3)
    x = a_point(problem, rng)
    jacobian = problem.jacobian(x).reshape(-1, 2, len(x))
    residuals = problem.residuals(x).reshape(-1, 2)
    n = len(residuals)
    w, c = rng.uniform(0.1, 1.0, n), rng.uniform(-0.5, 0.5, n)
    along = np.einsum("nak,na->nk", jacobian, residuals)  # J_n^T r_n
    for weights, curvature in ((None, None), (w, None), (w, c)):
        jtj, jtr, r = problem.normal_equations(x, weights, curvature)
        ww = np.ones(n) if weights is None else weights
        expected = np.einsum("n,nak,nal->kl", ww, jacobian, jacobian)
        if curvature is not None:
            expected += np.einsum("n,nk,nl->kl", curvature, along, along)
        np.testing.assert_allclose(r, residuals, rtol=0, atol=1e-12)
        np.testing.assert_allclose(jtj, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())
        np.testing.assert_allclose(jtr, ww @ along, rtol=1e-10, atol=1e-12 * np.abs(jtr).max())


def test_a_miss_has_no_gradient_and_a_non_camera_misses() -> None:
    base = problem_of("one", "ground")
    problem = base.with_intrinsics(["camera/fx"])
    x = np.r_[np.zeros(len(base.offsets)), -1.5]  # fx < 0: no camera
    np.testing.assert_array_equal(problem.residuals(x), 10.0)
    assert not problem.ground_points(x)[1].any()
    np.testing.assert_array_equal(problem.jacobian(x), 0.0)
    with pytest.raises(
        CalibrationError, match="camera 'camera': the intrinsics at x are no camera"
    ):
        problem.refined_cameras(x)
    image = problem.with_residual("image")
    np.testing.assert_array_equal(image.residuals(x), 1e4)


# -- the problem's views ---------------------------------------------------------------


def test_views_keep_the_intrinsic_parameters() -> None:
    base = problem_of("two", "ground")
    problem = base.with_intrinsics(["top/fx", "bottom/cy", "bottom/k1"])
    x = a_point(problem, np.random.default_rng(8))
    k = len(base.offsets)
    residuals = problem.residuals(x).reshape(-1, 2)

    rows = np.arange(0, len(base.bound.dataset.frames), 2)
    subset = problem.frame_subset(rows)
    full_rows = np.isin(problem.pose_index, rows)
    assert subset.offsets == problem.offsets
    np.testing.assert_allclose(
        np.sort(subset.residuals(x)), np.sort(residuals[full_rows].ravel()), rtol=0, atol=1e-12
    )

    fewer = problem.excluding([0, 5])
    np.testing.assert_array_equal(
        fewer.residuals(x).reshape(-1, 2), np.delete(residuals, [0, 5], 0)
    )
    assert fewer.normal_equations(x)[0].shape == (len(x), len(x))

    view = problem.camera_view("bottom")
    assert np.all(view.camera_index == 1) and view.offsets == problem.offsets
    assert np.abs(view.jacobian(x)[:, k]).max() == 0.0  # top/fx: not this camera's

    at = problem.with_outliers_at(x, OutlierRule())
    assert at.outlier_x is not problem.outlier_x and 0 < at.n_removed < problem.n_detections
    np.testing.assert_array_equal(at.outlier_x, x)

    image = problem.with_residual("image")
    assert image.jacobian(x).shape == (2 * problem.n_detections, len(x))

    points, valid = problem.ground_points(x, inliers_only=False)
    assert points.shape == (len(problem.pose_index_all), 3) and valid.all()
    assert problem.cost(x) == pytest.approx(float(np.sum(problem.ground_errors(x) ** 2)))


def test_holding_an_intrinsic_or_an_offset() -> None:
    base = problem_of("one", "image")
    problem = base.with_intrinsics(["camera/fx", "camera/cx", "camera/k1"])
    x = a_point(problem, np.random.default_rng(2))
    k = len(base.offsets)
    held = problem.holding({"camera/cx": x[k + 1], base.offsets[0]: x[0]})
    assert held.offsets == (*base.offsets[1:], "camera/fx", "camera/k1")
    rest = np.delete(x, [0, k + 1])
    np.testing.assert_allclose(held.residuals(rest), problem.residuals(x), rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        held.jacobian(rest), np.delete(problem.jacobian(x), [0, k + 1], axis=1), rtol=1e-9,
        atol=1e-9,
    )  # fmt: skip
    assert held.intrinsic_values(rest)["camera/cx"] == pytest.approx(
        problem.intrinsic_values(x)["camera/cx"]
    )
    assert held.outlier_x.shape == (len(held.offsets),)
    # every intrinsic held: none left to estimate, the held ones still apply
    none_left = problem.holding(dict(zip(problem.offsets[k:], x[k:], strict=True)))
    assert none_left.offsets == base.offsets
    np.testing.assert_allclose(none_left.residuals(x[:k]), problem.residuals(x), atol=1e-9)
    assert none_left.normal_equations(x[:k])[0].shape == (k, k)


def test_rebuilt_on_the_same_data_is_the_same_problem() -> None:
    base = problem_of("one", "ground")
    problem = base.with_intrinsics(["camera/fy", "camera/cy"])
    x = a_point(problem, np.random.default_rng(5))
    again = problem.rebuilt(problem.bound)
    assert again.offsets == problem.offsets
    np.testing.assert_array_equal(again.residuals(x), problem.residuals(x))
    held = problem.holding({"camera/cy": 0.01}).rebuilt(problem.bound)
    assert held.offsets[-1] == "camera/fy"
    assert held.intrinsic_values(x[:-1])["camera/cy"] == pytest.approx(
        base.camera.cy + 0.01 * base.camera.fy
    )


def test_with_a_time_offset_the_intrinsics_come_after_it_in_either_order() -> None:
    robot = kidsize()
    settings = SimulationSettings(n_frames=40, latency=0.025, frame_interval=1 / 30, seed=5)
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    base = time_offset_problem(CalibrationProblem.build(bind(sim.dataset, robot, -0.02)))
    problem = base.with_intrinsics(["camera/fx", "camera/cy"])
    assert problem.offsets[-3:] == ("time_offset", "camera/fx", "camera/cy")
    x = np.r_[np.radians([0.5, -0.3, 0.2, 0.4, -0.1]), -0.021, 0.01, -0.005]
    numeric = central_differences(problem, x, 1e-7)
    scale = np.abs(numeric).max(axis=0)
    assert np.all(np.abs(problem.jacobian(x) - numeric).max(axis=0) <= 1e-6 * scale)
    # the time offset added after the intrinsics: the same parameters, the same problem
    after = time_offset_problem(
        CalibrationProblem.build(bind(sim.dataset, robot, -0.02)).with_intrinsics(
            ["camera/fx", "camera/cy"]
        )
    )
    assert after.offsets == problem.offsets
    np.testing.assert_array_equal(after.outlier_x, problem.outlier_x)
    np.testing.assert_array_equal(after.residuals(x), problem.residuals(x))
    np.testing.assert_array_equal(after.jacobian(x), problem.jacobian(x))


# -- a session whose true intrinsics differ from the dataset's --------------------------


def off_camera(nominal: CameraModel) -> CameraModel:
    """The true camera of the session: focal lengths +1.5 %, principal point +6 / -4 px."""
    matrix = nominal.camera_matrix.copy()
    matrix[0, 0] *= 1.015
    matrix[1, 1] *= 1.015
    matrix[0, 2] += 6.0
    matrix[1, 2] -= 4.0
    return CameraModel(
        nominal.width, nominal.height, matrix, nominal.distortion_model, nominal.distortion
    )


def session_seen_through(
    robot: RobotModel, true_camera: CameraModel, settings: SimulationSettings
) -> Dataset:
    """A carpet session whose markers are projected through ``true_camera`` while the
    dataset says the default camera."""
    rng = np.random.default_rng(settings.seed)
    carpet = default_carpet()
    points = carpet_points(carpet)
    recording = record_session(
        robot, paper_truth(robot.offsets), settings, rng, camera=default_camera()
    )
    parts = []
    for _, rows, poses in recording.camera_views():
        pixels, seen = project_known_points(points, true_camera, poses)
        sightings = sightings_of(points.ids, pixels[:, :, :1], seen)
        parts.append(with_pixel_noise(sightings, settings.noise_px, rng).in_rows(rows))
    seen = merge_sightings(parts)
    return simulated_dataset(
        recording,
        carpet=carpet,
        placement=settings.placement,
        detections=detections_of(seen, recording.frame_ids),
        metadata={"simulated": {"seed": settings.seed}},
        robot_reference="kidsize",
        robot_config_reference=None,
    )


def test_intrinsics_off_the_dataset_are_recovered_within_3_se() -> None:
    robot = kidsize()
    truth_camera = off_camera(default_camera())
    dataset = session_seen_through(robot, truth_camera, SimulationSettings(n_frames=300, seed=1))
    assert dataset.camera == default_camera()
    five = CalibrationProblem.build(bind(dataset, robot), rule=OutlierRule(passes=0))
    first = solve(five, "lm", loss="auto")
    problem = five.with_intrinsics([f"camera/{k}" for k in FOUR])
    result = solve(problem, "lm", x0=np.r_[first.x, np.zeros(4)], loss="auto")
    assert result.success
    uncertainty = reported_uncertainty(problem, result.x, loss=result.loss, scale=result.f_scale)
    se = uncertainty.standard_errors
    k = len(five.offsets)
    values = problem.intrinsic_values(result.x)
    true_values = [truth_camera.fx, truth_camera.fy, truth_camera.cx, truth_camera.cy]
    se_px = se[k:] * problem.intrinsics.scales
    errors_px = np.array([values[f"camera/{n}"] for n in FOUR]) - true_values
    assert np.all(np.abs(errors_px) <= 3 * se_px), (errors_px, se_px)
    assert np.all(se_px < [0.5, 1.0, 1.0, 1.0])  # measured 0.08, 0.28, 0.24, 0.40 px
    truth = np.array([paper_truth(robot.offsets)[n] for n in five.offsets])
    assert np.all(np.abs(result.x[:k] - truth) <= 3 * se[:k])
    # the five alone absorb the intrinsics' errors: the neck's zeros are far off
    neck_pitch = five.offsets.index("neck_pitch")
    assert abs(math.degrees(first.x[neck_pitch] - truth[neck_pitch])) > 0.3
    # the principal point is told from the neck zeros, though they are strongly correlated
    correlation = uncertainty.correlation
    index = {n: i for i, n in enumerate(problem.offsets)}
    assert abs(correlation[index["camera/cx"], index["neck_yaw"]]) > 0.8
    assert abs(correlation[index["camera/cy"], index["neck_pitch"]]) > 0.8
