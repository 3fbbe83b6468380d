"""Camera latency: the time offset's derivative, its estimate on a simulated session, the report."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from calibrate.output.report import latency_markdown
from calibrate.output.report_figures import latency_figure
from calibrate.pipeline import CalibrationSettings, calibrate_dataset
from calibrate.session.binding import bind
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.latency import time_offset_problem
from calibrate.solve.points import CalibrationProblem
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

LATENCY = 0.025


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load("kidsize")


@pytest.mark.parametrize("orientation", ["frames", "imu"])
def test_time_offset_jacobian_matches_finite_differences(robot, orientation: str) -> None:
    """d residual / d (offsets, time_offset), ground and image residuals, vs central differences
    (sway of 2 deg: with orientation 'imu' the EKF track's angular velocity matters)."""
    settings = SimulationSettings(
        n_frames=40, latency=LATENCY, orientation=orientation, sway_deg=2.0, seed=5
    )
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    problem = time_offset_problem(CalibrationProblem.build(bind(sim.dataset, robot, -0.0213)))
    x = np.r_[0.7 * np.array(list(sim.truth.values())), -0.0213]
    for residual in ("ground", "image"):
        view = problem.with_residual(residual)
        jacobian = view.jacobian(x)
        numeric = np.empty_like(jacobian)
        for k in range(len(x)):
            step = np.zeros(len(x))
            step[k] = 1e-7
            numeric[:, k] = (view.residuals(x + step) - view.residuals(x - step)) / 2e-7
        scale = np.abs(numeric).max(axis=0)
        assert np.all(np.abs(jacobian - numeric).max(axis=0) <= 1e-6 * scale), residual
    assert np.abs(jacobian[:, -1]).max() > 0  # the time offset moves the residuals


@pytest.fixture(scope="module")
def session(robot):  # noqa: ANN201
    """A continuous session: 10 s at 30 fps, back-and-forth sweep, stamps 25 ms late."""
    settings = SimulationSettings(n_frames=300, frame_interval=1 / 30, latency=LATENCY, seed=2)
    return simulate(robot, paper_truth(robot.offsets), settings)


@pytest.fixture(scope="module")
def estimated(session):  # noqa: ANN201
    return calibrate_dataset(session.dataset)


def test_latency_estimated_with_the_offsets(session, estimated) -> None:
    run = estimated
    latency = run.time_offset
    assert latency.estimated
    assert abs(run.bound.time_offset + LATENCY) < 0.002  # within 2 ms
    assert 0 < latency.standard_error < 0.002
    errors = [math.degrees(v - session.truth[k]) for k, v in run.result.offsets.items()]
    assert max(map(abs, errors)) < 0.02, errors
    assert latency.direction_before.correlated and not latency.direction_after.correlated
    assert abs(latency.direction_before.slope - LATENCY) < 0.003  # the apparent latency
    mapping = run.to_mapping()
    assert mapping["time_offset_s"] == run.bound.time_offset
    assert mapping["time_offset_se_s"] == latency.standard_error
    assert "estimated with the offsets" in "\n".join(latency_markdown(run))
    figure = latency_figure(run)
    assert abs(figure.layers["before_slope_s"] - LATENCY) < 0.003
    assert abs(figure.layers["after_slope_s"]) < 0.001
    # the report's figure style (tests/calibrate/output/test_figures.py): nothing clipped, units, legend, title
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from tests.calibrate.output import test_figures as style

    FigureCanvasAgg(figure.figure)
    figure.figure.canvas.draw()
    for check in (
        style.test_no_text_is_clipped,
        style.test_every_axis_has_a_label_with_units,
        style.test_a_legend_names_every_series_and_the_figure_has_a_title,
        style.test_readable_at_100_percent,
    ):
        check(("latency", figure.figure))

    # ipmcal ipm with the calibration's time offset maps the detections better than without
    from calibrate.cli.commands.ipm_cmd import ground_table

    truth = session.dataset.marker_positions()
    rms = []
    for offset in (run.bound.time_offset, 0.0):
        points, valid = ground_table(session.dataset, run.result.offsets, time_offset=offset)
        rms.append(np.sqrt(np.mean(np.sum((points[valid, :2] - truth[valid]) ** 2, axis=1))))
    assert rms[0] < 0.5 * rms[1], rms

    # without estimating it, the latency moves the offsets and the check says so
    fixed = calibrate_dataset(session.dataset, CalibrationSettings(time_offset=0.0))
    assert not fixed.time_offset.estimated and fixed.bound.time_offset == 0.0
    # (the model choice may take a mount yaw for the skew; it is zero in the truth)
    errors = [math.degrees(v - session.truth.get(k, 0.0)) for k, v in fixed.result.offsets.items()]
    assert max(map(abs, errors)) > 0.1, errors
    assert "correlate with the sweep direction" in fixed.time_offset.direction_message()


def test_without_a_joint_stream_latency_is_not_estimated(robot) -> None:
    settings = SimulationSettings(n_frames=120, seed=1)
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    run = calibrate_dataset(sim.dataset)
    assert run.bound.time_offset == 0.0 and sim.dataset.joint_stream is None
    assert run.time_offset.message.startswith("latency could not be estimated")
    assert run.to_mapping()["time_offset_se_s"] is None
    text = "\n".join(latency_markdown(run))
    assert "Latency could not be estimated" in text
    assert run.time_offset.after.source == "frames.csv differences"


def test_cli_simulate_latency_and_time_offset_errors(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = str(tmp_path / "a")
    assert main(["simulate", "--out", out, "--frames", "30", "--latency", "0.02"]) == 0
    meta = yaml.safe_load((tmp_path / "a" / "dataset.yaml").read_text())
    assert meta["version"] == 2 and meta["simulated"]["latency_s"] == 0.02
    header = (tmp_path / "a" / "frames.csv").read_text().splitlines()[0]
    assert header == "frame,stamp,imu_qx,imu_qy,imu_qz,imu_qw"  # joints: in joints.csv
    assert (tmp_path / "a" / "joints.csv").read_text().startswith("stamp,")
    capsys.readouterr()
    assert main(["simulate", "--out", str(tmp_path / "b"), "--frames", "30", "--latency", "2"]) == 2
    error = capsys.readouterr().err
    assert "--latency must be within +-1 s" in error and "Traceback" not in error
    assert main(["simulate", "--out", str(tmp_path / "c"), "--frames", "30"]) == 0
    capsys.readouterr()
    args = ["calibrate", str(tmp_path / "c"), "--out", str(tmp_path / "d")]
    assert main([*args, "--time-offset", "-0.02"]) == 2
    error = capsys.readouterr().err
    assert "--time-offset: this dataset has no joint stream" in error and "Traceback" not in error


def test_two_cameras_and_a_joint_stream_compose(tmp_path: Path) -> None:
    """Dataset v2 with both additions: two cameras and joints.csv; the time-offset derivative
    through each frame's own camera."""
    from tests.calibrate.test_cameras import TRUTH_DEG, cameras, two_camera_model

    robot = two_camera_model()
    truth = {k: math.radians(v) for k, v in TRUTH_DEG.items()}
    settings = SimulationSettings(n_frames=30, latency=LATENCY, seed=3)
    sim = simulate(robot, truth, settings, cameras=cameras())
    write_dataset(sim.dataset, tmp_path)
    loaded = load_dataset(tmp_path)
    assert loaded.version == 2 and loaded.joint_stream is not None
    assert set(loaded.frame_cameras()) == {"top", "bottom"}
    problem = time_offset_problem(CalibrationProblem.build(bind(loaded, robot, -0.02)))
    x = np.r_[0.5 * np.array([truth[k] for k in robot.offsets]), -0.02]
    jacobian = problem.jacobian(x)
    step = np.zeros(len(x))
    step[-1] = 1e-7
    numeric = (problem.residuals(x + step) - problem.residuals(x - step)) / 2e-7
    assert np.abs(jacobian[:, -1] - numeric).max() <= 1e-6 * np.abs(numeric).max()


def test_a_bag_with_latency_gives_the_direct_numbers(robot, tmp_path: Path) -> None:
    """Simulated session (stamps 25 ms late, raw IMU) -> bag (JointState and Imu at their
    own rates, images at their stamps) -> from-bag (joints.csv) -> calibrate: the direct
    path's time offset and offsets. Images are blank PNGs: the simulation's detections
    are put in (detection from rendered images is tests/calibrate/session/rosbag/'s)."""
    from calibrate.session.rosbag.importer import BagImportSettings, import_bag
    from calibrate.session.writer import write_detections
    from calibrate.targets.carpet.layout import default_carpet
    from tests.calibrate.session.rosbag.bags import EPOCH_NS, NS, Recording, write_bag

    settings = SimulationSettings(
        n_frames=150, frame_interval=1 / 30, latency=LATENCY, orientation="imu", seed=4
    )
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    data = sim.dataset
    stream, imu = data.joint_stream, data.imu
    blank = np.zeros((data.camera.height, data.camera.width), np.uint8)

    def ns(seconds: np.ndarray) -> np.ndarray:
        return EPOCH_NS + np.round(np.asarray(seconds) * NS).astype(np.int64)

    recording = Recording(
        camera=data.camera,
        image_stamps=ns(data.frames.stamps),
        images=[blank] * len(data.frames),
        joint_names=list(stream.joints),
        joint_stamps=ns(stream.stamps),
        joint_values=np.column_stack(list(stream.joints.values())),
        imu_stamps=ns(imu.stamps),
        imu_gyro=imu.gyro,
        imu_accel=imu.accel,
        compressed=True,
    )
    bag = write_bag(tmp_path / "bag", recording, storage="mcap")
    done = import_bag(bag, tmp_path / "ds", default_carpet(), BagImportSettings(robot="kidsize"))
    assert done.orientation == "ekf" and done.joint_samples == len(stream)
    assert f"joints.csv: {len(stream)} joint states" in done.summary()
    write_detections(data.detections, tmp_path / "ds" / "detections.csv")
    from_bag = load_dataset(tmp_path / "ds")
    assert from_bag.version == 2 and len(from_bag.joint_stream) == len(stream)
    direct, via_bag = calibrate_dataset(data), calibrate_dataset(from_bag)
    assert via_bag.time_offset.estimated
    assert abs(via_bag.bound.time_offset - direct.bound.time_offset) < 1e-6  # (1e-10 s seen)
    assert abs(direct.bound.time_offset + LATENCY) < 0.002
    for name, value in direct.result.offsets.items():
        assert abs(math.degrees(via_bag.result.offsets[name] - value)) < 1e-4, name
    # without the stream the bag gives a version-1 dataset: nothing to estimate
    import_bag(
        bag,
        tmp_path / "v1",
        default_carpet(),
        BagImportSettings(robot="kidsize", joint_stream=False),
    )
    assert load_dataset(tmp_path / "v1", require_detections=False).joint_stream is None


def test_stop_and_go_with_a_stream_does_not_determine_the_latency(robot) -> None:
    """Joints held still +-40 ms around every image (a stop-and-go recording as a stream):
    any time offset within the stillness fits, so none is reported; the offsets are those
    of the fit at the start."""
    from dataclasses import replace

    from calibrate.session.joint_stream import JointStream

    sim = simulate(robot, paper_truth(robot.offsets), SimulationSettings(n_frames=120, seed=1))
    data = sim.dataset
    stamps = np.repeat(data.frames.stamps, 2) + np.tile([-0.04, 0.04], len(data.frames))
    rows = np.repeat(np.arange(len(data.frames)), 2)
    held = JointStream(stamps, {k: v[rows] for k, v in data.frames.joints.items()})
    grid = np.arange(stamps[0], stamps[-1], 0.005)
    run = calibrate_dataset(replace(data, joint_stream=JointStream(grid, held.at(grid))))
    assert not run.time_offset.estimated and run.bound.time_offset == 0.0
    assert run.time_offset.message.startswith("latency could not be estimated")
    assert "stop-and-go" in run.time_offset.message
    assert run.to_mapping()["time_offset_se_s"] is None
    plain = calibrate_dataset(data)
    np.testing.assert_allclose(run.result.x, plain.result.x, atol=1e-9)


def test_without_a_stream_the_report_names_a_latency_it_sees(session) -> None:
    """The 25 ms session as a version-1 dataset (the joints read at each image's stamp into
    frames.csv): nothing to estimate, but the residuals follow the sweep direction, and the
    summary, the report section and the figure say so (velocities from frames.csv)."""
    from dataclasses import replace

    from calibrate.output.summary import summary_table
    from calibrate.session.dataset import FrameTable

    data = session.dataset
    frames = data.frames
    joints = data.joint_stream.at(frames.stamps)  # what a v1 logger writes with each image
    table = FrameTable(frames.frame_ids, frames.stamps, joints, frames.imu_quaternions)
    run = calibrate_dataset(replace(data, frames=table, joint_stream=None))
    latency = run.time_offset
    assert not latency.estimated and latency.after.source == "frames.csv differences"
    assert latency.direction_after.correlated
    assert abs(latency.direction_after.slope - LATENCY) < 0.005
    warning = latency.direction_message()
    assert "correlate with the sweep direction" in warning and "joints.csv" in warning
    assert warning in summary_table(run)
    assert warning in "\n".join(latency_markdown(run))
    assert latency_figure(run) is not None  # drawn: the check flagged it


def test_ipmcal_report_rebuilds_the_time_offset(session, estimated, tmp_path: Path) -> None:
    """calibration.yaml -> load_calibration (``ipmcal report``): bound at the saved time
    offset, the same inliers, the same report section and sweep residuals."""
    from dataclasses import replace

    from calibrate.pipeline import rebuild_run
    from calibrate.results import write_results

    root = tmp_path / "data"
    write_dataset(session.dataset, root)
    run = replace(estimated, bound=replace(estimated.bound, dataset=load_dataset(root)))
    write_results(run, tmp_path / "cal", dataset_path=str(root))
    rebuilt, _ = rebuild_run(tmp_path / "cal")
    assert rebuilt.bound.time_offset == estimated.bound.time_offset
    assert rebuilt.problem.n_detections == estimated.problem.n_detections
    latency, original = rebuilt.time_offset, estimated.time_offset
    assert latency.estimated and latency.standard_error == original.standard_error
    assert latency_markdown(rebuilt) == latency_markdown(estimated)
    np.testing.assert_allclose(latency.after.apparent, original.after.apparent, atol=1e-9)
    # before: rebuilt with the final inliers (the run had those at the start time offset)
    before, first = latency.direction_before, original.direction_before
    assert abs(before.slope - first.slope) < 1e-4 and before.correlated and first.correlated


def test_latency_estimated_with_wrong_ids(robot) -> None:
    """15 % wrong-id detections (metres off): the check that the fit determines the time
    offset uses the fit's robust objective. With plain squares their residuals decided
    it, the estimate (-25.0 ms) was refused and the offsets absorbed the latency
    (0.78 deg off on this session)."""
    truth = paper_truth(robot.offsets)
    settings = SimulationSettings(
        n_frames=150, frame_interval=1 / 30, latency=LATENCY, seed=2,
        false_positive_rate=0.15, false_kind="wrong-id",
    )  # fmt: skip
    sim = simulate(robot, truth, settings, robot_reference="kidsize")
    run = calibrate_dataset(sim.dataset, CalibrationSettings(robot="kidsize"))
    assert run.time_offset.estimated, run.time_offset.message
    assert abs(run.bound.time_offset + LATENCY) < 0.002
    for name, value in zip(robot.offsets, run.result.x, strict=True):
        assert abs(math.degrees(value - truth[name])) < 0.05, name
