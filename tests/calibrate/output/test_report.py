"""The report: figures show the right data, report.md opens with the numbers, ipmcal report."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import matplotlib.image
import numpy as np
import pytest
import yaml
from matplotlib.figure import Figure

from calibrate.cli.program import main
from calibrate.output.figures import View, draw_coverage
from calibrate.output.report import write_report
from calibrate.output.report_figures import FALSE_DETECTION_SPREADS, outlier_examples
from calibrate.pipeline import calibrate_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.layout import Carpet
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel
from robot_description.offsets import write_offsets

MOVED_ID = 37


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def simulation(false_positives: float, n_frames: int = 300):  # noqa: ANN201
    robot = kidsize()
    settings = SimulationSettings(n_frames=n_frames, seed=5, false_positive_rate=false_positives)
    return simulate(robot, paper_truth(robot.offsets), settings)


@cache
def moved_run():  # noqa: ANN201
    """False detections, and marker MOVED_ID 5 cm off in the layout (not in the simulation)."""
    dataset = simulation(0.01).dataset
    markers = tuple(
        dataclasses.replace(m, x=m.x + 0.05) if m.id == MOVED_ID else m
        for m in dataset.carpet.markers
    )
    carpet = Carpet(dataset.carpet.dictionary, dataset.carpet.size, markers)
    return calibrate_dataset(dataclasses.replace(dataset, carpet=carpet))


@pytest.fixture(scope="module")
def report(tmp_path_factory):  # noqa: ANN001, ANN201
    return write_report(moved_run(), tmp_path_factory.mktemp("report"))


def layer(fig: Figure, label: str, axes: int = 0):  # noqa: ANN201
    """The collection whose label starts with ``label`` on the figure's ``axes``-th Axes
    (legend labels add counts: "removed (3)")."""
    found = [c for c in fig.axes[axes].collections if c.get_label().startswith(label)]
    assert len(found) == 1, [c.get_label() for c in fig.axes[axes].collections]
    return found[0]


def plotted(fig: Figure, label: str, axes: int = 0) -> np.ndarray:
    """(N, 2) carpet (x, y) of a scatter layer (the figures plot (y, x))."""
    return np.asarray(layer(fig, label, axes).get_offsets())[:, ::-1]


def plotted_mm(fig: Figure, label: str, origin: np.ndarray, axes: int = 0) -> np.ndarray:
    """(N, 2) carpet (x, y) [m] of a close-up layer, plotted as (dy, dx) [mm] from ``origin``."""
    return plotted(fig, label, axes) / 1000.0 + origin


def test_report_opens_with_the_summary_numbers(report) -> None:
    run = moved_run()
    lines = report.text.splitlines()
    assert lines[0] == "# Calibration report"
    first_section = lines.index("## Offsets")
    summary = "\n".join(lines[:first_section])
    assert lines[2].startswith("|  | before (x = 0) | after |")
    assert f"| J [m^2] | {run.before['J']:.4f} | {run.after['J']:.4f} |" in lines[4]
    assert f"| RMS error [cm] | {100 * run.before['rms_m']:.2f} | {100 * run.after['rms_m']:.2f} |" in summary  # fmt: skip
    assert f"{run.reduction_percent:.2f} %" in summary
    v = report.validation
    assert f"| {100 * v.before.rms_m:.2f} | {100 * v.after.rms_m:.2f} |" in summary
    assert f"- [ ] misplaced marker(s): {MOVED_ID}" in summary
    assert report.markdown.read_text() == report.text
    # every figure is linked and exists as a PNG of the figure's size
    for fig in report.figures.values():
        assert f"](figures/{fig.file})" in report.text
        path = report.directory / "figures" / fig.file
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        height, width = matplotlib.image.imread(path).shape[:2]
        w_in, h_in = fig.figure.get_size_inches()
        assert (width, height) == (round(100 * w_in), round(100 * h_in))
    assert not list(report.directory.rglob(".*tmp*"))  # atomic writes leave nothing behind


def test_report_sections_in_order_each_after_a_blank_line(report) -> None:
    lines = report.text.splitlines()
    headers = [line for line in lines if line.startswith("## ")]
    latency = ["## Camera latency"] if moved_run().time_offset is not None else []
    assert headers == [
        "## Offsets",
        "## Warnings",
        "## Misplaced markers",
        "## Error by distance from the feet centre",
        "## Error by bearing (+ left)",
        "## Held-out validation",
        *latency,
        "## Figures",
    ]
    assert all(lines[lines.index(h) - 1] == "" and lines[lines.index(h) + 1] == "" for h in headers)
    assert report.text.endswith(".\n") and not report.text.endswith("\n\n")


def test_fig5_all_detections_before_calibration_at_two_alphas(report) -> None:
    p = moved_run().problem
    points, valid = p.ground_points(np.zeros(5), inliers_only=False)
    data = report.figures["fig5"]
    fig = data.figure
    assert layer(fig, "calculated").get_alpha() == 0.2
    np.testing.assert_allclose(plotted(fig, "calculated"), points[valid, :2])
    # (b): the same detections counted per cell over the view: all of those inside it
    view = View.around(p.bound.dataset.carpet, p.ground_points(np.zeros(5))[0][:, :2])
    inside = view.contains(points[valid, :2]).sum()
    assert abs(data.layers["b"]["counts"].sum() - inside) <= 0.01 * inside
    for axes in (0, 1):
        np.testing.assert_allclose(plotted(fig, "true", axes), p.bound.dataset.carpet.positions)
        true = layer(fig, "true", axes)
        # open black circles on top of the detections
        assert tuple(true.get_edgecolor()[0][:3]) == (0.0, 0.0, 0.0)
        assert true.get_facecolor().size == 0 or true.get_facecolor()[0][3] == 0
        assert true.get_zorder() > max(
            c.get_zorder() for c in fig.axes[axes].collections if c is not true
        )


def test_fig6_fig7_outlier_removal_of_one_marker(report) -> None:
    run = moved_run()
    p = run.problem
    examples = report.examples
    assert examples == outlier_examples(run)
    assert examples.with_false is not None and examples.without_false is not None
    for name in ("fig6", "fig7"):
        data = report.figures[name]
        marker = data.layers["marker_id"]
        sel = ~p.no_ground & (p.marker_ids_all == marker)
        removed = sel & (p.outliers.removed_in_pass > 0)
        fig = data.figure
        truth = p.bound.dataset.carpet.positions[p.bound.dataset.carpet.index_of([marker])[0]]
        red, blue = plotted_mm(fig, "removed", truth), plotted_mm(fig, "kept", truth)
        assert len(red) == removed.sum() and len(blue) == (sel & p.inlier).sum()
        np.testing.assert_allclose(red, p.points_at_outlier_x[removed, :2])
        np.testing.assert_allclose(
            plotted_mm(fig, "mean", truth)[0], p.points_at_outlier_x[sel, :2].mean(0)
        )
        np.testing.assert_allclose(plotted(fig, "true")[0], 0.0)  # mm from the true position
        # the removed detections on top of the kept ones, in both panels
        for axes in (0, 1):
            assert layer(fig, "removed", axes).get_zorder() > layer(fig, "kept", axes).get_zorder()
        # (b) really zooms: at most half of (a) wide
        spans = [np.ptp(fig.axes[i].get_xlim()) for i in (0, 1)]
        assert spans[1] <= 0.5 * spans[0], spans
        colours = {c: tuple(layer(fig, c).get_facecolor()[0][:3]) for c in ("removed", "mean")}
        assert colours["removed"][0] > 0.8 > colours["removed"][2]  # red
        assert colours["mean"] == pytest.approx((0.545, 0.271, 0.075), abs=0.01)  # saddle brown
        spread = p.outliers.spreads[marker]
        far = (
            np.linalg.norm(red - p.outliers.means[marker], axis=1)
            > FALSE_DETECTION_SPREADS * spread
        )
        if name == "fig6":
            # an injected false detection: far from the marker, not a tail of its cluster
            assert far.any() and np.linalg.norm(red - truth, axis=1).max() > 0.25
        else:
            assert len(red) and not far.any()


def test_fig8_fig9_inliers_before_and_after_calibration(report) -> None:
    run = moved_run()
    p = run.problem
    fig8, fig9 = report.figures["fig8"].figure, report.figures["fig9"].figure
    assert layer(fig8, "calculated").get_alpha() == 0.1 == layer(fig9, "calculated").get_alpha()
    # close-ups A-D: the same markers in both, each the detections of that marker in mm
    closeups = report.figures["fig9"].layers["closeups"]
    assert list(closeups) == list(report.figures["fig8"].layers["closeups"]) and len(closeups) == 4
    before, valid0 = p.ground_points(np.zeros(5))
    after, valid = p.ground_points(run.result.x)
    ids = p.marker_ids_all[p.inlier_index]
    for i, (marker, data) in enumerate(closeups.items()):
        mine = after[valid & (ids == marker), :2]
        np.testing.assert_allclose(plotted_mm(fig9, "calculated", data["true"], i + 1), mine)
    np.testing.assert_allclose(plotted(fig8, "calculated"), before[valid0, :2])
    np.testing.assert_allclose(plotted(fig9, "calculated"), after[valid, :2])
    error8 = np.linalg.norm(plotted(fig8, "calculated") - p.targets[valid0], axis=1)
    error9 = np.linalg.norm(plotted(fig9, "calculated") - p.targets[valid], axis=1)
    assert np.sqrt(np.mean(error9**2)) < 0.05 * np.sqrt(np.mean(error8**2))


def test_residual_arrows_show_the_misplaced_marker_red(report) -> None:
    data = report.figures["arrows"]
    fig = data.figure
    red = layer(fig, "misplaced")
    assert red.N == 1
    moved = report.misplaced.by_id(MOVED_ID)
    np.testing.assert_allclose(np.asarray(red.get_offsets())[0][::-1], moved.position)
    scale = data.layers["scale"]
    np.testing.assert_allclose([red.V[0], red.U[0]], scale * moved.mean)
    blue = layer(fig, "mean residual")
    assert blue.N == len(report.misplaced.markers) - 1
    # the longest arrow is drawn at most 0.25 m long
    assert scale * np.linalg.norm(data.layers["residuals"], axis=1).max() <= 0.25 + 1e-12


def test_error_vs_distance_matches_the_distance_table(report) -> None:
    run = moved_run()
    data = report.figures["distance"]
    n = run.problem.n_detections
    assert len(layer(data.figure, "after: one").get_offsets()) == n
    assert len(layer(data.figure, "before: one").get_offsets()) == n
    table_after = [b.after.rms_m for b in report.by_distance]
    table_before = [b.before.rms_m for b in report.by_distance]
    np.testing.assert_allclose(data.layers["rms_after"], table_after, equal_nan=True)
    np.testing.assert_allclose(data.layers["rms_before"], table_before, equal_nan=True)
    # the after-errors plotted are the distances of p_hat - p at the solution
    expected = np.linalg.norm(run.problem.ground_errors(run.result.x), axis=1)
    drawn_mm = np.asarray(layer(data.figure, "after: one").get_offsets())[:, 1]
    np.testing.assert_allclose(drawn_mm, np.maximum(1000 * expected, 0.1))


def test_coverage_counts_inlier_detections_per_marker(report) -> None:
    p = moved_run().problem
    data = report.figures["coverage"]
    assert data.layers["counts"].sum() == p.n_detections
    carpet = p.bound.dataset.carpet
    counts = np.arange(len(carpet.markers)) % 4  # every 4th never detected
    fig = Figure()
    layers = draw_coverage(fig.add_subplot(), carpet, counts)
    assert len(plotted(fig, "never detected")) == (counts == 0).sum() == len(layers["never"])
    detected = layer(fig, "detected")
    np.testing.assert_array_equal(detected.get_array(), counts[counts > 0])


def test_report_without_false_detections_or_held_out(tmp_path) -> None:
    run = calibrate_dataset(simulation(0.0, 150).dataset)
    assert outlier_examples(run).with_false is None
    result = write_report(run, tmp_path, holdout=None)
    assert "fig6" not in result.figures and "fig7" in result.figures
    assert "Fig. 6 is left out" in result.text
    assert result.validation is None and "held-out" not in result.text.split("## Offsets")[0]
    assert not (tmp_path / "figures" / "fig6_outliers_false_detection.png").exists()


def test_calibrate_writes_the_report_and_ipmcal_report_rebuilds_it(tmp_path, capsys) -> None:
    data, out, again = tmp_path / "data", tmp_path / "calib", tmp_path / "again"
    args = ["--frames", "200", "--seed", "4", "--false-positives", "0.05"]
    assert main(["simulate", "--robot", "kidsize", "--out", str(data), *args]) == 0
    assert main(["calibrate", str(data), "--out", str(out)]) == 0
    saved = yaml.safe_load((out / "calibration.yaml").read_text())
    text = (out / "report.md").read_text()
    assert f"| J [m^2] | {saved['J_before']:.4f} | {saved['J_after']:.4f} |" in text
    assert "| true [deg] | error / s.e. |" in text  # from the simulation's truth.yaml
    assert len(list((out / "figures").glob("*.png"))) == 8
    capsys.readouterr()
    assert main(["report", str(out), "--out", str(again)]) == 0
    assert "wrote" in capsys.readouterr().out

    def body(path) -> list[str]:  # noqa: ANN001
        skip = ("Written ", "Source: ")
        return [line for line in path.read_text().splitlines() if not line.startswith(skip)]

    assert body(again / "report.md") == body(out / "report.md")
    assert (again / "figures" / "fig9_after_calibration.png").is_file()
    # poses split on request
    assert main(["report", str(out), "--out", str(again), "--holdout", "poses"]) == 0
    assert "Split by poses" in (again / "report.md").read_text()
    plain = tmp_path / "plain"
    assert main(["calibrate", str(data), "--out", str(plain), "--no-report"]) == 0
    assert (plain / "calibration.yaml").is_file() and not (plain / "report.md").exists()


def test_ipmcal_report_errors_name_the_file_and_key(tmp_path, capsys) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert f"{tmp_path / 'calibration.yaml'}: not found" in capsys.readouterr().err
    data, out = tmp_path / "data", tmp_path / "calib"
    assert main(["simulate", "--robot", "kidsize", "--out", str(data), "--frames", "80"]) == 0
    assert main(["calibrate", str(data), "--out", str(out), "--no-report"]) == 0
    path = out / "calibration.yaml"
    good = yaml.safe_load(path.read_text())
    capsys.readouterr()
    assert main(["report", str(out), "--holdout-fraction", "0.9"]) == 2
    assert "fraction must be in (0, 0.5]" in capsys.readouterr().err
    for change, message in (
        (lambda m: m.pop("outlier_x_deg"), "missing key 'outlier_x_deg'"),
        (lambda m: m.update(detections_total=3), "the dataset changed since"),
        (lambda m: m.update(loss="l3"), "key 'loss' must be one of"),
        (lambda m: m["robot_config"].pop("camera_frame"), "key 'robot_config': missing key 'camera_frame'"),
    ):  # fmt: skip
        broken = yaml.safe_load(yaml.safe_dump(good))
        change(broken)
        path.write_text(yaml.safe_dump(broken, sort_keys=False))
        assert main(["report", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and message in err, err
        assert not (out / "report.md").exists()


def test_implausible_calibration_still_writes_the_report(tmp_path) -> None:
    truth, data, out = tmp_path / "truth.yaml", tmp_path / "data", tmp_path / "calib"
    write_offsets(truth, {"torso_roll": math.radians(20.0), "neck_yaw": math.radians(2.0)})
    sim = ["--frames", "120", "--truth", str(truth)]
    assert main(["simulate", "--robot", "kidsize", "--out", str(data), *sim]) == 0
    assert main(["calibrate", str(data), "--out", str(out)]) == 2
    assert not (out / "calibrated.urdf").exists()
    text = (out / "report.md").read_text()
    assert "- [ ] implausible offsets: torso_roll" in text.split("## Offsets")[0]
