"""The report's figures of a calibration run: which figures, of which detections.

:func:`build_figures` takes the arrays out of a
:class:`~calibrate.pipeline.CalibrationRun` and has :mod:`calibrate.output.figures`
draw them (paper Figs. 5-9, the residual arrows, the error against distance, the
coverage and, with a time offset, the residual against the sweep velocity);
:func:`camera_figures` does the same per camera of a run with several. Each
comes back as a :class:`FigureData`, not yet saved (:mod:`calibrate.output.report`
saves them and links them from report.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from calibrate.assess.validation import (
    DISTANCE_EDGES_M,
    MisplacedMarkers,
    misplaced_markers,
    robot_polar,
)
from calibrate.output.figures import (
    FAR_SPREADS,
    View,
    all_detections_figure,
    coverage_figure,
    error_vs_distance_figure,
    outlier_figure,
    positions_figure,
    residual_arrows_figure,
    residual_vs_velocity_figure,
    zoom_markers,
)
from calibrate.results import CalibrationRun

#: A removed detection this many final spreads from its marker's kept mean is a false detection.
FALSE_DETECTION_SPREADS = FAR_SPREADS


@dataclass(frozen=True)
class FigureData:
    """A drawn figure: file name, caption, the Figure and the plotted arrays per layer."""

    name: str
    file: str
    caption: str
    figure: Figure
    layers: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class OutlierExamples:
    """Marker ids for the paper's Figs. 6 (with false detections) and 7 (without); None if absent."""

    with_false: int | None
    without_false: int | None


def outlier_examples(run: CalibrationRun) -> OutlierExamples:
    """Pick the two example markers (rule in docs/report.md).

    A removed detection is a false detection when it lies more than
    ``FALSE_DETECTION_SPREADS`` final spreads from its marker's kept mean.
    Fig. 6: among markers with false detections, the fewest of them (ties:
    most detections). Fig. 7: among markers without false detections, one
    with removed detections (the lost tails) if any; ties: most detections.
    """
    p = run.problem
    out = p.outliers
    candidate = ~p.no_ground
    points = p.points_at_outlier_x[:, :2]
    best_with: tuple[int, int, int] | None = None
    best_without: tuple[bool, int, int] | None = None
    for marker_id, mean in out.means.items():
        sel = candidate & (p.marker_ids_all == marker_id)
        n = int(sel.sum())
        removed = sel & (out.removed_in_pass > 0)
        limit = FALSE_DETECTION_SPREADS * max(out.spreads[marker_id], 1e-9)
        far = int((np.linalg.norm(points[removed] - mean, axis=1) > limit).sum())
        if far and (best_with is None or (far, -n) < (best_with[0], -best_with[1])):
            best_with = (far, n, marker_id)
        key = (bool(removed.any()), n, marker_id)
        if not far and (best_without is None or key[:2] > best_without[:2]):
            best_without = key
    return OutlierExamples(
        with_false=None if best_with is None else best_with[2],
        without_false=None if best_without is None else best_without[2],
    )


# ----------------------------------------------------------------------------- the run's figures
def build_figures(
    run: CalibrationRun, misplaced: MisplacedMarkers, examples: OutlierExamples
) -> dict[str, FigureData]:
    """All report figures (not yet saved), in the report's order."""
    p = run.problem
    carpet = run.bound.dataset.carpet
    at_zero = p.ground_points(np.zeros(len(p.offsets)))
    at_x = p.ground_points(run.result.x)
    # Figs. 5, 8 and 9 share one view: around the inliers before calibration
    view = View.around(carpet, at_zero[0][at_zero[1], :2])
    figures = {
        "fig5": _all_detections(run, view),
        **_outlier_figures(run, examples),
        **_inlier_positions(run, view, at_zero, at_x),
        "arrows": _residual_arrows(run, misplaced),
        "distance": _error_vs_distance(run),
        "coverage": _coverage(run),
    }
    latency = latency_figure(run)
    if latency is not None:
        figures["latency"] = latency
    return figures


def _all_detections(run: CalibrationRun, view: View) -> FigureData:
    """Fig. 5: every detection at x = 0, false ones included."""
    p = run.problem
    carpet = run.bound.dataset.carpet
    points, valid = p.ground_points(np.zeros(len(p.offsets)), inliers_only=False)
    fig, layers = all_detections_figure(points[valid, :2], carpet.positions, carpet, view)
    return FigureData(
        "fig5", "fig5_before_calibration.png",
        "Fig. 5: every detection's calculated position at x = 0, false ones included: "
        "(a) as dots, (b) counted per cell. Clusters off their circles: the offsets to calibrate.",
        fig, layers,
    )  # fmt: skip


def _outlier_figures(run: CalibrationRun, examples: OutlierExamples) -> dict[str, FigureData]:
    """Figs. 6 and 7: one marker's outlier removal, with and without false detections
    (each left out when no marker fits)."""
    figures = {}
    if examples.with_false is not None:
        figures["fig6"] = _marker_figure(
            run, examples.with_false, "fig6", "fig6_outliers_false_detection.png",
            "Fig. 6: outlier removal for a marker with false detections: the far red points "
            "(a) are false detections, the red ones at the cluster's edge (b) its cut tails.",
        )  # fmt: skip
    if examples.without_false is not None:
        figures["fig7"] = _marker_figure(
            run, examples.without_false, "fig7", "fig7_outliers_no_false_detection.png",
            "Fig. 7: outlier removal for a marker without false detections: only the tails of "
            "its cluster go; (b) the core, where the mean lies.",
        )  # fmt: skip
    return figures


def _marker_figure(
    run: CalibrationRun, marker_id: int, name: str, file: str, caption: str
) -> FigureData:
    """One marker's detections where the outlier rule saw them, the removed ones red."""
    p = run.problem
    sel = ~p.no_ground & (p.marker_ids_all == marker_id)
    removed = (p.outliers.removed_in_pass > 0)[sel]
    where = "rule at x = 0" if not np.any(p.outlier_x) else "rule at the first solution"
    carpet = run.bound.dataset.carpet
    truth = carpet.positions[carpet.index_of([marker_id])[0]]
    fig, layers = outlier_figure(p.points_at_outlier_x[sel, :2], removed, truth, marker_id, where)
    layers["marker_id"] = marker_id
    return FigureData(name, file, caption, fig, layers)


def _inlier_positions(
    run: CalibrationRun,
    view: View,
    at_zero: tuple[np.ndarray, np.ndarray],
    at_x: tuple[np.ndarray, np.ndarray],
) -> dict[str, FigureData]:
    """Figs. 8 and 9: the inliers' ground points ``at_zero`` (x = 0) and ``at_x`` (the
    solution), each (N, 3) [m] with its (N,) valid mask, with the same close-ups."""
    p = run.problem
    carpet = run.bound.dataset.carpet
    marker_ids = p.marker_ids_all[p.inlier_index]
    distance_of = dict(
        zip(
            carpet.ids.tolist(),
            robot_polar(carpet.positions, run.bound.dataset.placement)[0].tolist(),
            strict=True,
        )
    )
    zoom = zoom_markers([marker_ids[at_zero[1]], marker_ids[at_x[1]]], distance_of)
    figures = {}
    for name, file, (points, valid), title, caption in (
        ("fig8", "fig8_after_outlier_removal.png", at_zero,
         "After outlier removal, before calibration (x = 0): the inliers",
         "Fig. 8: the inliers at x = 0; close-ups A-D in mm from the true position."),
        ("fig9", "fig9_after_calibration.png", at_x,
         "After calibration (x = x*): the inliers",
         "Fig. 9: the inliers at the calibrated offsets; close-ups A-D (same markers as Fig. 8) "
         "in mm from the true position: the remaining error."),
    ):  # fmt: skip
        fig, layers = positions_figure(
            points[valid, :2], marker_ids[valid], carpet.positions, carpet, view, zoom, title
        )
        figures[name] = FigureData(name, file, caption, fig, layers)
    return figures


def _residual_arrows(run: CalibrationRun, misplaced: MisplacedMarkers) -> FigureData:
    """Each tested marker's mean residual after calibration, misplaced ones red."""
    tested = misplaced.markers
    fig, layers = residual_arrows_figure(
        np.array([m.position for m in tested]).reshape(-1, 2),
        np.array([m.mean for m in tested]).reshape(-1, 2),
        np.array([m.flagged for m in tested], bool),
        run.bound.dataset.carpet,
    )
    layers["marker_ids"] = np.array([m.marker_id for m in tested], int)
    return FigureData(
        "arrows", "residual_arrows.png",
        "Mean residual p_hat - p of each marker after calibration, drawn from its true position "
        "and magnified (factor in the title, key arrow in mm); misplaced markers red.",
        fig, layers,
    )  # fmt: skip


def _error_vs_distance(run: CalibrationRun) -> FigureData:
    """Each inlier's ground error before and after vs its marker's distance from the feet."""
    p = run.problem
    distance, _ = robot_polar(p.targets, run.bound.dataset.placement)
    fig, layers = error_vs_distance_figure(
        distance,
        np.linalg.norm(p.ground_errors(np.zeros(len(p.offsets))), axis=1),
        np.linalg.norm(p.ground_errors(run.result.x), axis=1),
        DISTANCE_EDGES_M,
    )
    return FigureData(
        "distance", "error_vs_distance.png",
        "Ground error of each inlier detection vs its marker's distance from the feet, before "
        "(grey) and after (blue) calibration; lines: RMS per distance band.",
        fig, layers,
    )  # fmt: skip


def _coverage(run: CalibrationRun) -> FigureData:
    """Inlier detections per marker of the carpet."""
    p = run.problem
    carpet = run.bound.dataset.carpet
    counts = np.zeros(len(carpet.markers), int)
    np.add.at(counts, carpet.index_of(p.marker_ids_all[p.inlier]), 1)
    fig, layers = coverage_figure(carpet, counts)
    return FigureData(
        "coverage", "coverage.png",
        "Coverage of the carpet: inlier detections per marker; red x: never detected.",
        fig, layers,
    )  # fmt: skip


# ----------------------------------------------------------------------------- several cameras
def camera_view_run(run: CalibrationRun, camera: int) -> CalibrationRun:
    """``run`` seen through one camera: its frames' problem (same inliers, same x)."""
    view = run.problem.camera_view(camera)
    zero = np.zeros(len(view.offsets))
    return dataclasses.replace(
        run, bound=view.bound, problem=view, before=view.statistics(zero),
        after=view.statistics(run.result.x),
    )  # fmt: skip


def camera_figures(run: CalibrationRun) -> dict[str, dict[str, FigureData]]:
    """Camera name -> the report's figures of that camera's detections (files
    ``<camera>_<figure>.png``, captions led by the camera's name)."""
    result: dict[str, dict[str, FigureData]] = {}
    for index in run.problem.cameras_present():
        name = run.problem.camera_names[index]
        view = camera_view_run(run, index)
        misplaced = misplaced_markers(view.problem, view.result.x)
        figures = build_figures(view, misplaced, outlier_examples(view))
        result[name] = {
            key: dataclasses.replace(
                fig,
                name=f"{name} {fig.name}",
                file=f"{name}_{fig.file}",
                caption=f"Camera {name}: {fig.caption}",
            )  # fmt: skip
            for key, fig in figures.items()
            if key != "latency"  # one time offset for the robot: drawn once
        }
    return result


# ----------------------------------------------------------------------------- camera latency
def latency_figure(run: CalibrationRun) -> FigureData | None:
    """The residual-vs-velocity figure; None when no joint velocity is known, and
    without a joint stream unless the residuals correlate with the sweep direction."""
    latency = run.time_offset
    if latency is None or (latency.before is None and latency.after is None):
        return None
    if run.bound.dataset.joint_stream is None and latency.direction_message() is None:
        return None
    series = []
    if latency.before is latency.after or latency.before is None:
        series.append(("calibration", latency.after))
    else:
        series += [("before", latency.before), ("after", latency.after)]
    sweep = latency.after or latency.before
    fig, layers = residual_vs_velocity_figure(
        sweep.joint,  # type: ignore[union-attr]
        [(label, s.velocity, s.apparent) for label, s in series if s is not None],
    )
    source = sweep.source  # type: ignore[union-attr]
    caption = (
        "Each frame's apparent error of the sweep joint (the joint value that best explains "
        f"its residuals) vs the joint's velocity ({source}); a slope is a camera latency"
        + (
            ": before (grey) with the time offset at its start, after (blue) at the estimate."
            if latency.estimated
            else "."
        )
    )
    return FigureData("latency", "latency_residual_vs_velocity.png", caption, fig, layers)
