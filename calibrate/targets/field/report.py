"""The field run's report: report.md and the line points before and after on the field
drawing (as the paper's Figs. 5 and 9 do for the carpet).

Uses the carpet report's layout (:mod:`calibrate.output.report`: figures/ beside
report.md) and its figure conventions (:mod:`calibrate.output.figures`: Agg, x
forward up, y to the left).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from calibrate.output.report import FIGURE_DIR, REPORT_FILE
from calibrate.targets.field.model import FieldModel
from calibrate.targets.field.problem import FieldProblem
from calibrate.targets.field.run import FieldRun, advice, summary_table
from robot_description.plumbing.files import atomic_path, atomic_write_text

FIELD_FIGURE = "field_points.png"
#: At most this many points are drawn per panel.
MAX_DRAWN = 6000
#: Margin of the view around the central 98 % of the points at the solution [m].
VIEW_MARGIN_M = 0.7
#: One colour per camera of a robot with several.
CAMERA_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")

#: A view of the field frame [m]: x_min, x_max (towards the goal), y_min, y_max (left).
FieldView = tuple[float, float, float, float]


# ----------------------------------------------------------------------------- figure
def draw_field(ax: Axes, field: FieldModel, view: FieldView) -> None:
    """The field's lines on ``ax`` (plot x = field y, inverted; plot y = field x)."""
    for (ax_, ay), (bx, by) in field.segments:
        ax.plot([ay, by], [ax_, bx], color="0.35", lw=1.2, zorder=1)
    angle = np.linspace(0.0, 2 * math.pi, 200)
    for cx, cy, r in field.circles:
        ax.plot(cy + r * np.sin(angle), cx + r * np.cos(angle), color="0.35", lw=1.2, zorder=1)
    x0, x1, y0, y1 = view
    ax.set_xlim(y1, y0)
    ax.set_ylim(x0, x1)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m] (left)")
    ax.set_ylabel("x [m] (towards the goal)")


def field_figure(run: FieldRun, seed: int = 0) -> Figure:
    """Two panels: every used line point's ground point at x = 0 and at the solution
    (with several cameras, each camera's points in its own colour)."""
    p = run.problem
    before, valid_before = p.ground_points(p.parameters({}, (0.0, 0.0, 0.0)))
    after, valid_after = p.ground_points(run.x)
    shown = _drawn_rows(len(after), seed)
    view = _view_around(after[valid_after])
    fig = Figure(figsize=_figure_size(view))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.86, wspace=0.25)
    camera, names = _point_cameras(p)
    panels = (
        (before, valid_before, "before (x = 0)", run.before),
        (after, valid_after, "after (the solution)", run.after),
    )
    for i, (points, valid, title, stats) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        draw_field(ax, run.session.field, view)
        _draw_points(ax, points, shown[valid[shown]], camera, names)
        px, py, _ = run.placement
        ax.plot([py], [px], marker="+", color="black", ms=10, zorder=3)
        ax.set_title(
            f"{title}: median distance {100 * stats['median_error_m']:.1f} cm", fontsize=10
        )
    fig.suptitle(
        f"{len(after)} line points on the {run.session.field.name} field "
        f"({len(shown)} drawn); + = the feet centre",
        fontsize=11,
    )
    return fig


def _drawn_rows(n: int, seed: int) -> np.ndarray:
    """The rows of the ``n`` points drawn: all of them, or ``MAX_DRAWN`` picked at random."""
    shown = np.arange(n)
    if n > MAX_DRAWN:
        shown = np.sort(np.random.default_rng(seed).choice(shown, MAX_DRAWN, replace=False))
    return shown


def _view_around(points: np.ndarray) -> FieldView:
    """The central 98 % of ``points`` (N, >= 2) [m] in the field frame, plus a margin."""
    lo = np.percentile(points, 1, axis=0) - VIEW_MARGIN_M
    hi = np.percentile(points, 99, axis=0) + VIEW_MARGIN_M
    return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


def _figure_size(view: FieldView) -> tuple[float, float]:
    """Width, height [in] of the two panels: the height from the view's aspect, so that no
    empty bands lie above and below."""
    aspect = (view[1] - view[0]) / max(view[3] - view[2], 1e-6)
    return (11.0, min(9.0, max(3.5, 5.0 * aspect + 1.2)))


def _point_cameras(p: FieldProblem) -> tuple[np.ndarray, list[str]]:
    """Each used point's camera name (N,) and the cameras that saw any, in the robot's order."""
    camera_names = p.bound.robot.camera_names
    camera = np.array(camera_names, dtype=object)[p.bound.camera_index[p.pose_index]]
    seen = set(camera.tolist())
    return camera, [n for n in camera_names if n in seen]


def _draw_points(
    ax: Axes, points: np.ndarray, rows: np.ndarray, camera: np.ndarray, names: list[str]
) -> None:
    """The ground points (N, 3) [m] of ``rows`` as dots; several cameras: one colour and a
    legend entry each."""
    for name, colour in zip(names, CAMERA_COLOURS, strict=False):
        mine = rows[camera[rows] == name] if len(names) > 1 else rows
        ax.scatter(
            points[mine, 1], points[mine, 0], s=1.5, color=colour, alpha=0.5, lw=0,
            zorder=2, label=name,
        )  # fmt: skip
    if len(names) > 1:
        ax.legend(loc="upper right", fontsize=8, markerscale=6, title="camera")


# ----------------------------------------------------------------------------- report.md
def write_field_report(
    run: FieldRun,
    out_dir: str | Path,
    *,
    truth: dict[str, float] | None = None,
    placement_truth: tuple[float, float, float] | None = None,
    source: str | None = None,
    dpi: int = 100,
) -> Path:
    """Draw figures/field_points.png and write report.md into ``out_dir``; the report's path.

    ``truth`` [rad] and ``placement_truth`` (dx, dy [m], dyaw [rad]): a simulation's
    true offsets and placement error; ``source``: the dataset, named in the report.
    """
    out = Path(out_dir)
    with atomic_path(out / FIGURE_DIR / FIELD_FIGURE) as tmp:
        field_figure(run).savefig(tmp, dpi=dpi, format="png")
    lines = [
        *_summary(run, truth, placement_truth, source),
        *_points_section(),
        *_selfcheck_section(run),
        *_observability_section(run),
        *_notes_section(run),
    ]
    markdown = out / REPORT_FILE
    atomic_write_text(markdown, "\n".join(lines) + "\n")
    return markdown


def _summary(
    run: FieldRun,
    truth: dict[str, float] | None,
    placement_truth: tuple[float, float, float] | None,
    source: str | None,
) -> list[str]:
    """The title, the dataset and the field, the run's numbers and the standard errors."""
    field, u = run.session.field, run.uncertainty
    return [
        f"# Field calibration report ({field.name})",
        "",
        *([f"Dataset: `{source}`", ""] if source else []),
        f"Field: {field.name} ({field.source}).",
        "",
        "```",
        summary_table(run, truth, placement_truth),
        "```",
        "",
        f"Standard errors: frame-clustered sandwich over {u.n_frames} frames "
        f"({run.loss} loss, scale {100 * (run.f_scale or 0):.2f} cm).",
    ]


def _points_section() -> list[str]:
    """The figure of the line points before and after."""
    return [
        "",
        "## Line points before and after",
        "",
        f"![line points]({FIGURE_DIR}/{FIELD_FIGURE})",
        "",
        "Each used line point's ground point at x = 0 (left) and at the solution (right) "
        "on the field drawing.",
    ]


def _selfcheck_section(run: FieldRun) -> list[str]:
    check = run.selfcheck
    return ["", "## Self-check", "", f"- [{'x' if check.passed else ' '}] {check.message}"]


def _observability_section(run: FieldRun) -> list[str]:
    """The observability warnings with the field's advice (none: no section)."""
    warnings = run.uncertainty.warnings
    if not warnings:
        return []
    return ["", "## Observability", "", *(f"- {w.message}; {advice(w)}" for w in warnings)]


def _notes_section(run: FieldRun) -> list[str]:
    if not run.notes:
        return []
    return ["", "## Notes", "", *(f"- {n}" for n in run.notes)]
