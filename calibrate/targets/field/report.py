"""The field run's report: report.md and the line points before and after on the field
drawing (as the paper's Figs. 5 and 9 do for the carpet).

Uses the carpet report's figure conventions (:mod:`calibrate.output.report`: Agg, fixed
margins, x forward up, y to the left).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from calibrate.output.report import FIGURE_DIR, REPORT_FILE
from calibrate.targets.field.model import FieldModel
from calibrate.targets.field.run import FieldRun, advice, summary_table
from robot_description.plumbing.files import atomic_path, atomic_write_text

FIELD_FIGURE = "field_points.png"
#: At most this many points are drawn per panel.
MAX_DRAWN = 6000


def draw_field(ax, field: FieldModel, view: tuple[float, float, float, float]) -> None:  # noqa: ANN001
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


def field_figure(run: FieldRun, seed: int = 0):  # noqa: ANN201 - a matplotlib Figure
    """Two panels: every used line point's ground point at x = 0 and at the solution
    (with several cameras, each camera's points in its own colour)."""
    p = run.problem
    zero = p.parameters({}, (0.0, 0.0, 0.0))
    before, valid_before = p.ground_points(zero)
    after, valid_after = p.ground_points(run.x)
    rng = np.random.default_rng(seed)
    shown = np.arange(len(after))
    if len(shown) > MAX_DRAWN:
        shown = np.sort(rng.choice(shown, MAX_DRAWN, replace=False))
    lo = np.percentile(after[valid_after], 1, axis=0) - 0.7
    hi = np.percentile(after[valid_after], 99, axis=0) + 0.7
    view = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    from matplotlib.figure import Figure  # calibrate.output.report has chosen the Agg backend

    # panel size from the view's aspect: no empty bands above and below
    aspect = (view[1] - view[0]) / max(view[3] - view[2], 1e-6)
    fig = Figure(figsize=(11.0, min(9.0, max(3.5, 5.0 * aspect + 1.2))))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.86, wspace=0.25)
    stats = (run.before, run.after)
    # each used point's camera (several cameras: drawn in its own colour)
    camera = np.array(p.bound.robot.camera_names, dtype=object)[p.bound.camera_index[p.pose_index]]
    names = [n for n in p.bound.robot.camera_names if n in set(camera.tolist())]
    colours = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")
    for i, (points, valid, title) in enumerate(
        ((before, valid_before, "before (x = 0)"), (after, valid_after, "after (the solution)"))
    ):
        ax = fig.add_subplot(1, 2, i + 1)
        draw_field(ax, run.session.field, view)
        rows = shown[valid[shown]]
        for name, colour in zip(names, colours, strict=False):  # several cameras: one colour each
            mine = rows[camera[rows] == name] if len(names) > 1 else rows
            ax.scatter(
                points[mine, 1], points[mine, 0], s=1.5, color=colour, alpha=0.5, lw=0,
                zorder=2, label=name,
            )  # fmt: skip
        if len(names) > 1:
            ax.legend(loc="upper right", fontsize=8, markerscale=6, title="camera")
        px, py, _ = run.placement
        ax.plot([py], [px], marker="+", color="black", ms=10, zorder=3)
        ax.set_title(
            f"{title}: median distance {100 * stats[i]['median_error_m']:.1f} cm", fontsize=10
        )
    fig.suptitle(
        f"{len(after)} line points on the {run.session.field.name} field "
        f"({len(shown)} drawn); + = the feet centre",
        fontsize=11,
    )
    return fig


def write_field_report(
    run: FieldRun,
    out_dir: str | Path,
    *,
    truth: dict[str, float] | None = None,
    placement_truth: tuple[float, float, float] | None = None,
    source: str | None = None,
    dpi: int = 100,
) -> Path:
    """Draw figures/field_points.png and write report.md into ``out_dir``; the report's path."""
    out = Path(out_dir)
    figure = field_figure(run)
    with atomic_path(out / FIGURE_DIR / FIELD_FIGURE) as tmp:
        figure.savefig(tmp, dpi=dpi, format="png")
    u = run.uncertainty
    lines = [
        f"# Field calibration report ({run.session.field.name})",
        "",
        *([f"Dataset: `{source}`", ""] if source else []),
        f"Field: {run.session.field.name} ({run.session.field.source}).",
        "",
        "```",
        summary_table(run, truth, placement_truth),
        "```",
        "",
        f"Standard errors: frame-clustered sandwich over {u.n_frames} frames "
        f"({run.loss} loss, scale {100 * (run.f_scale or 0):.2f} cm).",
        "",
        "## Line points before and after",
        "",
        f"![line points]({FIGURE_DIR}/{FIELD_FIGURE})",
        "",
        "Each used line point's ground point at x = 0 (left) and at the solution (right) "
        "on the field drawing.",
    ]
    check = run.selfcheck
    lines += ["", "## Self-check", "", f"- [{'x' if check.passed else ' '}] {check.message}"]
    if u.warnings:
        lines += ["", "## Observability", ""]
        lines += [f"- {w.message}; {advice(w)}" for w in u.warnings]
    if run.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in run.notes]
    markdown = out / REPORT_FILE
    atomic_write_text(markdown, "\n".join(lines) + "\n")
    return markdown
