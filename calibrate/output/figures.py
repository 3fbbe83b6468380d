"""The report's figures (paper Figs. 5-9 and three more), drawn from plain arrays.

Every figure function takes the data it plots (no calibration run), returns
``(Figure, layers)`` with ``layers`` the arrays it plotted, in carpet
coordinates (x forward, y left [m]) unless named otherwise, so tests check
what a figure shows and other callers (per-camera reports) reuse them.

Conventions, so a roboticist reads a figure without its caption:

- the carpet is seen from above, the robot at the bottom: horizontal axis y
  (left on the left), vertical axis x (forward);
- close-ups of one marker are in mm relative to its true position;
- true marker positions are open black circles drawn on top;
- every figure has a title (``suptitle``), units on every axis, a legend when
  it shows more than one series, and a constrained layout (nothing clipped);
- sizes fit a Markdown viewer at 100 % (at most 10 in wide at 100 dpi, text
  at least 8 pt).

Tests find layers by the start of their label: ``calculated``, ``true``,
``kept``, ``removed``, ``mean``, ``mean residual``, ``misplaced``,
``before: one detection``, ``after: one detection``, ``detected``,
``never detected``; the label may add a count, e.g. ``removed (33)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import matplotlib
import numpy as np

from calibrate.targets.carpet.layout import Carpet

matplotlib.use("Agg")  # before anything of matplotlib that could pick a GUI backend

from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator  # noqa: E402

BLUE, RED, BROWN, BLACK, GREY = "tab:blue", "tab:red", "saddlebrown", "black", "0.6"
#: Margin around the carpet in the position plots [m].
VIEW_MARGIN_M = 0.3
#: Side of a density cell in Fig. 5 (b) [m].
DENSITY_CELL_M = 0.04
#: Markers shown as close-ups in Figs. 8 and 9.
ZOOM_MARKERS = 4
#: Fewest detections a marker needs to get a close-up.
ZOOM_MIN_DETECTIONS = 5
LEGEND_FONT = 8
TITLE_FONT = 9
#: A removed detection this many spreads from the kept mean is far (a false detection).
FAR_SPREADS = 10.0
#: Half-width of the close-up of a cluster without far detections, in spreads.
CORE_SPREADS = 0.75
#: Floor of the log axis of the error plot [mm]: exact zeros are drawn there.
ERROR_FLOOR_MM = 0.1


# ----------------------------------------------------------------------------- helpers
def _yx(points: np.ndarray) -> np.ndarray:
    """(N, 2) carpet (x, y) -> plot coordinates (y, x)."""
    p = np.asarray(points, float).reshape(-1, 2)
    return np.column_stack([p[:, 1], p[:, 0]])


def _rel_mm(points: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(N, 2) carpet (x, y) [m] -> plot coordinates (dy, dx) [mm] relative to ``origin`` (2,)."""
    return _yx((np.asarray(points, float).reshape(-1, 2) - np.asarray(origin, float)) * 1000.0)


def new_figure(size: tuple[float, float]) -> Figure:
    """A Figure whose constrained layout keeps every label inside it."""
    fig = Figure(figsize=size, layout="constrained")
    fig.get_layout_engine().set(w_pad=0.06, h_pad=0.06)
    return fig


def _legend(ax: Axes, **kwargs: Any) -> None:
    """A legend whose markers are opaque (faint alpha dots would be unreadable in it)."""
    legend = ax.legend(fontsize=LEGEND_FONT, framealpha=0.9, **kwargs)
    for handle in legend.legend_handles:
        if handle is not None:
            handle.set_alpha(1.0)


def _figure_legend(
    fig: Figure, ax: Axes, prefix: str = "", loc: str = "outside lower center"
) -> None:
    """One legend below the panels for the series of ``ax`` (panels that share them)."""
    handles, labels = ax.get_legend_handles_labels()
    legend = fig.legend(
        handles, [prefix + t for t in labels], loc=loc, fontsize=LEGEND_FONT, ncols=len(labels)
    )
    for handle in legend.legend_handles:
        if handle is not None:
            handle.set_alpha(1.0)


def _true_markers(ax: Axes, points: np.ndarray, s: float = 30.0, label: str = "true") -> None:
    """True positions: open black circles on top of everything (clusters show through)."""
    ax.scatter(
        *np.asarray(points, float).reshape(-1, 2).T,
        s=s, facecolors="none", edgecolors=BLACK, linewidths=0.9, label=label, zorder=5,
    )  # fmt: skip


@dataclass(frozen=True)
class View:
    """A rectangle of the carpet frame [m]: x_min..x_max (forward), y_min..y_max (left)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @classmethod
    def around(cls, carpet: Carpet, points: np.ndarray | None = None) -> View:
        """The carpet + margin, grown to the central 99 % of ``points`` (N, 2), at most 1.5 m more."""
        half, m = carpet.width / 2, VIEW_MARGIN_M
        x0, x1, y0, y1 = -m, carpet.depth + m, -half - m, half + m
        if points is not None and len(points):
            lo = np.percentile(points, 0.5, axis=0)
            hi = np.percentile(points, 99.5, axis=0)
            x0, x1 = max(min(x0, lo[0]), x0 - 1.5), min(max(x1, hi[0]), x1 + 1.5)
            y0, y1 = max(min(y0, lo[1]), y0 - 1.5), min(max(y1, hi[1]), y1 + 1.5)
        return cls(float(x0), float(x1), float(y0), float(y1))

    def contains(self, points: np.ndarray) -> np.ndarray:
        x, y = points[:, 0], points[:, 1]
        return (x >= self.x_min) & (x <= self.x_max) & (y >= self.y_min) & (y <= self.y_max)


def _carpet_axes(ax: Axes, carpet: Carpet, view: View | None = None) -> None:
    view = view or View.around(carpet)
    half = carpet.width / 2
    ax.add_patch(
        Rectangle((-half, 0.0), carpet.width, carpet.depth, fill=False, edgecolor=GREY, lw=0.8)
    )
    ax.set_xlim(view.y_max, view.y_min)  # y to the left: inverted axis
    ax.set_ylim(view.x_min, view.x_max)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m] (left)")
    ax.set_ylabel("x [m] (forward)")


def _mm_axes(ax: Axes) -> None:
    ax.set_xlabel(r"$\Delta y$ [mm] (left)")
    ax.set_ylabel(r"$\Delta x$ [mm] (forward)")
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(5))
    ax.grid(True, alpha=0.3)


def _box_limits(ax: Axes, lo: np.ndarray, hi: np.ndarray, pad: float = 0.12) -> None:
    """Plot limits (dy, dx) [mm] spanning lo..hi, square, left on the left (inverted x)."""
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.5) * (1 + pad)
    ax.set_xlim(centre[0] + half, centre[0] - half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")


def _point_off_view(ax: Axes, point: np.ndarray, text: str) -> None:
    """An arrow at the view's edge pointing at ``point`` (dy, dx) [mm] outside the view."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    half = np.array([abs(x1 - x0) / 2, abs(y1 - y0) / 2])
    direction = np.asarray(point, float) - centre
    reach = float(np.min(half / np.maximum(np.abs(direction), 1e-12)))  # to the edge
    tip, tail = centre + 0.92 * reach * direction, centre + 0.55 * reach * direction
    ax.annotate(
        text, xy=tuple(tip), xytext=tuple(tail), fontsize=LEGEND_FONT, ha="center", va="center",
        arrowprops={"arrowstyle": "->", "color": BLACK}, zorder=6,
        bbox={"boxstyle": "round", "fc": "white", "ec": GREY, "alpha": 0.9},
    )  # fmt: skip


# ----------------------------------------------------------------------------- drawing
def draw_positions(
    ax: Axes,
    points: np.ndarray,
    truth: np.ndarray,
    carpet: Carpet,
    *,
    alpha: float,
    title: str,
    view: View | None = None,
) -> dict[str, Any]:
    """Calculated positions (N, 2) [m] as blue dots with ``alpha``, true ones (M, 2) open circles.

    ``view``: the area shown (default the carpet + ``VIEW_MARGIN_M``); points
    outside it are counted in the title.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    outside = int((~(view or View.around(carpet)).contains(points)).sum())
    ax.scatter(
        *_yx(points).T, s=4, c=BLUE, alpha=alpha, lw=0, rasterized=True,
        label=f"calculated ({len(points)})",
    )  # fmt: skip
    _true_markers(ax, _yx(truth), label="true marker position")
    _carpet_axes(ax, carpet, view)
    ax.set_title(
        title + (f"\n({outside} outside the view)" if outside else ""), fontsize=TITLE_FONT
    )
    _legend(ax, loc="upper right", markerscale=2)
    return {
        "calculated": points,
        "true": np.asarray(truth, float),
        "alpha": alpha,
        "outside": outside,
    }


def draw_density(
    ax: Axes,
    points: np.ndarray,
    truth: np.ndarray,
    carpet: Carpet,
    *,
    title: str,
    view: View,
    cell: float = DENSITY_CELL_M,
) -> dict[str, Any]:
    """Detections (N, 2) [m] per ``cell`` x ``cell`` square, log colour; true positions (M, 2) on top.

    Where the paper lowers the alpha to show where detections pile up, a count
    per cell shows it at any number of detections. Empty cells are white.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    y_edges = np.arange(view.y_min, view.y_max + cell, cell)
    x_edges = np.arange(view.x_min, view.x_max + cell, cell)
    counts, _, _ = np.histogram2d(points[:, 1], points[:, 0], bins=[y_edges, x_edges])
    shown = np.ma.masked_less(counts.T, 1)
    mesh = ax.pcolormesh(
        y_edges, x_edges, shown, cmap="viridis", norm=LogNorm(vmin=1, vmax=max(counts.max(), 2)),
        rasterized=True,
    )  # fmt: skip
    ax.figure.colorbar(
        mesh, ax=ax, shrink=0.8, label=f"detections per {100 * cell:g} cm cell [count]"
    )
    _true_markers(ax, _yx(truth), label="true marker position")
    _carpet_axes(ax, carpet, view)
    ax.set_title(title, fontsize=TITLE_FONT)
    _legend(ax, loc="upper right")
    return {"counts": counts, "y_edges": y_edges, "x_edges": x_edges}


def draw_outlier_example(
    ax: Axes,
    points: np.ndarray,
    removed: np.ndarray,
    truth: np.ndarray,
    title: str,
    *,
    box: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """One marker's detections (N, 2) [m] in mm from its true position ``truth`` (2,) [m].

    Removed (N,) red on top, kept blue, the mean of all a brown cross, the true
    position an open circle at 0. ``box``: the (dy, dx) [mm] corners lo, hi to
    show (default: everything); the true position, when outside, gets an arrow.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    removed = np.asarray(removed, bool)
    truth = np.asarray(truth, float).reshape(2)
    mean = points.mean(axis=0)
    rel = _rel_mm(points, truth)
    mean_rel = _rel_mm(mean, truth)[0]
    if box is None:
        everything = np.vstack([rel, mean_rel, [0.0, 0.0]])
        box = (everything.min(axis=0), everything.max(axis=0))
    lo, hi = box
    inside = np.all((rel >= lo) & (rel <= hi), axis=1)
    n_kept, n_removed = int((~removed).sum()), int(removed.sum())
    hidden = int((removed & ~inside).sum())
    ax.scatter(*rel[~removed].T, s=8, c=BLUE, alpha=0.5, lw=0, label=f"kept ({n_kept})", zorder=2)
    ax.scatter(
        *rel[removed].T, s=18, c=RED, edgecolors="white", linewidths=0.4, zorder=3,
        label=f"removed ({n_removed})",
    )  # fmt: skip
    ax.scatter(*mean_rel, s=70, c=BROWN, marker="X", edgecolors="white", lw=0.6, zorder=4,
               label="mean of all")  # fmt: skip
    _true_markers(ax, np.zeros((1, 2)), s=90, label="true position")
    _box_limits(ax, np.asarray(lo, float), np.asarray(hi, float))
    if not (np.all(lo <= 0) and np.all(hi >= 0)):
        distance = float(np.linalg.norm(mean - truth)) * 1000.0
        _point_off_view(ax, np.zeros(2), f"true position\n{distance:.0f} mm from the mean")
    _mm_axes(ax)
    hidden_text = f"\n({hidden} removed outside this view)" if hidden else ""
    ax.set_title(title + hidden_text, fontsize=TITLE_FONT)
    return {
        "kept": points[~removed],
        "removed": points[removed],
        "mean": mean,
        "true": truth,
        "box_mm": (np.asarray(lo, float), np.asarray(hi, float)),
    }


def _nice_length(largest: float) -> float:
    """The largest 1-2-5 number <= ``largest`` (> 0)."""
    exponent = math.floor(math.log10(largest))
    for step in (5.0, 2.0, 1.0):
        if step * 10.0**exponent <= largest:
            return step * 10.0**exponent
    return 10.0**exponent


def nice_scale(largest: float, target: float = 0.25) -> float:
    """A 1-2-5 factor that draws ``largest`` [m] as about ``target`` [m] (at most)."""
    return _nice_length(target / largest) if largest > 0 else 1.0


def draw_residual_arrows(
    ax: Axes,
    positions: np.ndarray,
    residuals: np.ndarray,
    flagged: np.ndarray,
    carpet: Carpet,
    title: str,
) -> dict[str, Any]:
    """Per-marker mean residual (M, 2) [m] as arrows from the layout positions (M, 2), scaled.

    ``flagged`` (M,) markers (misplaced) are drawn red, the others blue; a key
    arrow gives the length in mm.
    """
    positions = np.asarray(positions, float).reshape(-1, 2)
    residuals = np.asarray(residuals, float).reshape(-1, 2)
    flagged = np.asarray(flagged, bool)
    largest = float(np.linalg.norm(residuals, axis=1).max()) if len(residuals) else 0.0
    scale = nice_scale(largest)
    drawn = None
    for sel, colour, label in (
        (~flagged, BLUE, f"mean residual (×{scale:g})"),
        (flagged, RED, f"misplaced marker ({int(flagged.sum())})"),
    ):
        start, d = _yx(positions[sel]), _yx(residuals[sel]) * scale
        q = ax.quiver(
            start[:, 0], start[:, 1], d[:, 0], d[:, 1],
            angles="xy", scale_units="xy", scale=1.0, color=colour, width=0.004, label=label,
        )  # fmt: skip
        if drawn is None:
            drawn = q  # the key arrow's style
    ax.scatter(*_yx(positions).T, s=5, c=BLACK, label="true marker position", zorder=3)
    _carpet_axes(ax, carpet)
    if largest > 0 and drawn is not None:
        key = _nice_length(largest)
        ax.quiverkey(
            drawn, 0.12, 0.06, key * scale, f"{1000 * key:g} mm", labelpos="E",
            coordinates="axes", fontproperties={"size": LEGEND_FONT},
        )  # fmt: skip
    ax.set_title(
        f"{title} (arrows ×{scale:g}; longest {1000 * largest:.1f} mm)", fontsize=TITLE_FONT
    )
    _legend(ax, loc="upper right")
    return {"positions": positions, "residuals": residuals, "flagged": flagged, "scale": scale}


def band_rms(distance: np.ndarray, errors: np.ndarray, edges: tuple[float, ...]) -> np.ndarray:
    """(B,) RMS error per distance band [unit of errors] (NaN for empty bands)."""
    out = np.full(len(edges) - 1, np.nan)
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        sel = (distance >= lo) & (distance < hi)
        if sel.any():
            out[i] = float(np.sqrt(np.mean(errors[sel] ** 2)))
    return out


def draw_error_vs_distance(
    ax: Axes,
    distance: np.ndarray,
    error_before: np.ndarray,
    error_after: np.ndarray,
    edges: tuple[float, ...],
) -> dict[str, Any]:
    """Error [m] (N,) of each detection vs its marker's distance (N,) [m], before and after.

    Drawn in mm on a log axis; lines: RMS per distance band (``edges`` [m]; the
    open last band drawn to the farthest point). Layers in metres.
    """
    distance = np.asarray(distance, float)
    before, after = np.asarray(error_before, float), np.asarray(error_after, float)
    rms_before = band_rms(distance, before, edges)
    rms_after = band_rms(distance, after, edges)
    for errors, colour, label in ((before, GREY, "before"), (after, BLUE, "after")):
        ax.scatter(
            distance, np.maximum(1000 * errors, ERROR_FLOOR_MM), s=2, c=colour, alpha=0.3, lw=0,
            label=f"{label}: one detection", rasterized=True,
        )  # fmt: skip
    _band_lines(ax, distance, edges, rms_before, rms_after)
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel("distance of the marker from the feet centre [m]")
    ax.set_ylabel(r"ground error $|\hat{p} - p|$ [mm]")
    ax.grid(True, which="both", alpha=0.3)
    _legend(ax, loc="lower right", markerscale=4, ncols=2)
    return {
        "before": np.column_stack([distance, before]),
        "after": np.column_stack([distance, after]),
        "rms_before": rms_before,
        "rms_after": rms_after,
        "edges": np.asarray(edges, float),
    }


def _band_lines(
    ax: Axes,
    distance: np.ndarray,
    edges: tuple[float, ...],
    rms_before: np.ndarray,
    rms_after: np.ndarray,
) -> None:
    """The (B,) RMS per distance band [m], before and after, as horizontal lines in mm over
    each band (``edges`` [m]); the open last band ends past the farthest ``distance`` (N,)
    [m], and empty bands are not drawn."""
    far = max(float(distance.max()) if len(distance) else edges[-2], edges[-2]) + 0.1
    ends = np.array([min(e, far) for e in edges])
    filled = np.isfinite(rms_before)
    for rms, colour, label in ((rms_before, BLACK, "before"), (rms_after, RED, "after")):
        ax.hlines(
            1000 * rms[filled], ends[:-1][filled], ends[1:][filled], colors=colour, lw=2,
            label=f"{label}: RMS per band",
        )  # fmt: skip


def draw_coverage(ax: Axes, carpet: Carpet, counts: np.ndarray) -> dict[str, Any]:
    """Inlier detections per marker (M,) in layout order: colour = count; never seen = red x."""
    counts = np.asarray(counts)
    seen = counts > 0
    positions = carpet.positions
    scatter = ax.scatter(
        *_yx(positions[seen]).T, c=counts[seen], s=36, marker="s", cmap="viridis",
        label=f"detected ({int(seen.sum())})",
    )  # fmt: skip
    ax.scatter(
        *_yx(positions[~seen]).T, c=RED, s=30, marker="x",
        label=f"never detected ({int((~seen).sum())})",
    )  # fmt: skip
    ax.figure.colorbar(scatter, ax=ax, label="inlier detections per marker [count]", shrink=0.8)
    _carpet_axes(ax, carpet)
    ax.set_title(f"{int(seen.sum())} of {len(counts)} markers detected", fontsize=TITLE_FONT)
    _legend(ax, loc="upper right")
    return {"detected": positions[seen], "counts": counts[seen], "never": positions[~seen]}


def draw_marker_closeup(
    ax: Axes, points: np.ndarray, truth: np.ndarray, title: str
) -> dict[str, Any]:
    """One marker's calculated positions (N, 2) [m] in mm from its true position (2,) [m]."""
    points = np.asarray(points, float).reshape(-1, 2)
    truth = np.asarray(truth, float).reshape(2)
    rel = _rel_mm(points, truth)
    ax.scatter(*rel.T, s=6, c=BLUE, alpha=0.5, lw=0, label="calculated", rasterized=True)
    mean = rel.mean(axis=0) if len(rel) else np.full(2, np.nan)  # no detection: no mean
    ax.scatter(*mean, s=50, c=BROWN, marker="X", edgecolors="white", lw=0.5, zorder=4,
               label="mean")  # fmt: skip
    _true_markers(ax, np.zeros((1, 2)), s=70, label="true position")
    shown = rel if len(rel) else np.zeros((1, 2))
    core = np.vstack([np.percentile(shown, 1, axis=0), np.percentile(shown, 99, axis=0), [[0, 0]]])
    _box_limits(ax, core.min(axis=0), core.max(axis=0), pad=0.15)
    _mm_axes(ax)
    ax.xaxis.set_major_locator(MaxNLocator(4))
    ax.yaxis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=LEGEND_FONT)
    ax.xaxis.label.set_size(LEGEND_FONT)
    ax.yaxis.label.set_size(LEGEND_FONT)
    rms = float(np.sqrt(np.mean(np.sum(rel**2, axis=1)))) if len(points) else math.nan
    shown_rms = f"{rms:.0f}" if rms >= 100 else f"{rms:.3g}"
    ax.set_title(f"{title}\nRMS {shown_rms} mm from the truth", fontsize=LEGEND_FONT)
    return {"points": points, "true": truth, "rms_mm": rms}


# ----------------------------------------------------------------------------- figures
def all_detections_figure(
    points: np.ndarray, truth: np.ndarray, carpet: Carpet, view: View, *, alpha: float = 0.2
) -> tuple[Figure, dict[str, Any]]:
    """Paper Fig. 5: every calculated position (N, 2) [m] before calibration, and its density."""
    fig = new_figure((10, 3.9))
    axes = fig.subplots(1, 2)
    layers = {
        "a": draw_positions(
            axes[0], points, truth, carpet, alpha=alpha, view=view,
            title=f"(a) each detection a dot (alpha {alpha:g})",
        ),
        "b": draw_density(
            axes[1], points, truth, carpet, view=view,
            title="(b) where they pile up: detections per cell",
        ),
    }  # fmt: skip
    fig.suptitle("Before calibration (x = 0): calculated positions of all detections")
    return fig, layers


def outlier_figure(
    points: np.ndarray,
    removed: np.ndarray,
    truth: np.ndarray,
    marker_id: int,
    where: str,
) -> tuple[Figure, dict[str, Any]]:
    """Paper Figs. 6 / 7: one marker's detections (N, 2) [m], ``removed`` (N,) by the outlier rule.

    (a) all of them; (b) a real zoom: on the cluster and its cut tails when
    some removed detections are far (false, > ``FAR_SPREADS`` spreads from the
    kept mean), else on the cluster's core (+- ``CORE_SPREADS`` spreads).
    """
    points = np.asarray(points, float).reshape(-1, 2)
    removed = np.asarray(removed, bool)
    truth = np.asarray(truth, float).reshape(2)
    far, box, zoom = _cluster_zoom(points, removed, truth)
    fig = new_figure((10, 4.8))
    axes = fig.subplots(1, 2)
    n_far = int((removed & far).sum())
    layers = draw_outlier_example(
        axes[0], points, removed, truth,
        f"(a) all {len(points)} detections" + (f" ({n_far} far off: false)" if n_far else ""),
    )  # fmt: skip
    layers["zoom"] = draw_outlier_example(axes[1], points, removed, truth, zoom, box=box)
    layers["far"] = points[far]
    _figure_legend(fig, axes[0])
    fig.suptitle(
        f"Outlier removal for marker {marker_id}: {int(removed.sum())} of {len(points)} "
        f"detections removed ({where})"
    )
    return fig, layers


def _cluster_zoom(
    points: np.ndarray, removed: np.ndarray, truth: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], str]:
    """Where Fig. 6 / 7 (b) zooms for one marker's detections (N, 2) [m], ``removed`` (N,).

    Returns the (N,) far ones (> ``FAR_SPREADS`` spreads from the kept mean: false
    detections), the (dy, dx) [mm] corners lo, hi from ``truth`` (2,) [m] and the
    panel's title: the cluster and its cut tails when some are far, else the core
    (+- ``CORE_SPREADS`` spreads around the kept mean).
    """
    kept = points[~removed] if (~removed).any() else points
    centre = kept.mean(axis=0)
    spread = max(float(np.sqrt(np.mean(np.sum((kept - centre) ** 2, axis=1)))), 1e-4)
    far = np.linalg.norm(points - centre, axis=1) > FAR_SPREADS * spread
    if far.any():
        near = np.vstack([_rel_mm(points, truth)[~far], _rel_mm(points.mean(axis=0), truth)])
        box = (near.min(axis=0), near.max(axis=0))
        title = f"(b) zoom on the cluster ({int((removed & ~far).sum())} tail detections removed)"
    else:
        c = _rel_mm(centre, truth)[0]
        half = CORE_SPREADS * spread * 1000.0
        box = (c - half, c + half)
        title = f"(b) zoom on the core: ±{CORE_SPREADS:g} × the spread ({1000 * spread:.1f} mm)"
    return far, box, title


def zoom_markers(
    marker_ids: list[np.ndarray], distance: dict[int, float], k: int = ZOOM_MARKERS
) -> list[int]:
    """``k`` marker ids spread from near to far (``distance`` [m] per id) among those with
    at least ``ZOOM_MIN_DETECTIONS`` detections in each of the ``marker_ids`` arrays (N_i,)."""
    enough = None
    for array in marker_ids:
        ids, n = np.unique(np.asarray(array, int), return_counts=True)
        mine = set(ids[n >= ZOOM_MIN_DETECTIONS].tolist())
        enough = mine if enough is None else enough & mine
    ids = sorted((distance[int(i)], int(i)) for i in enough or ())
    if not ids:
        return []
    rows = sorted({round(r) for r in np.linspace(0, len(ids) - 1, min(k, len(ids)))})
    return [ids[r][1] for r in rows]


def positions_figure(
    points: np.ndarray,
    marker_ids: np.ndarray,
    truth: np.ndarray,
    carpet: Carpet,
    view: View,
    zoom: list[int],
    title: str,
) -> tuple[Figure, dict[str, Any]]:
    """Paper Figs. 8 / 9: calculated positions (N, 2) [m] of detections of ``marker_ids`` (N,),
    over the carpet, with close-ups in mm of the markers ``zoom`` (labelled A, B, ...)."""
    points = np.asarray(points, float).reshape(-1, 2)
    marker_ids = np.asarray(marker_ids, int)
    fig = new_figure((10, 4.6))
    grid = fig.add_gridspec(2, 3, width_ratios=(2.3, 1, 1))
    main = fig.add_subplot(grid[:, 0])
    layers = draw_positions(
        main, points, truth, carpet, alpha=0.1, view=view, title="calculated positions (alpha 0.1)"
    )
    closeups = {}
    positions = carpet.positions
    for i, marker_id in enumerate(zoom[:4]):
        letter = "ABCD"[i]
        where = positions[carpet.index_of([marker_id])[0]]
        ax = fig.add_subplot(grid[i // 2, 1 + i % 2])
        closeups[marker_id] = draw_marker_closeup(
            ax, points[marker_ids == marker_id], where, f"{letter}: marker {marker_id}"
        )
        main.annotate(
            letter, xy=(where[1], where[0]), xytext=(6, 6), textcoords="offset points",
            fontsize=TITLE_FONT, fontweight="bold", color=RED, zorder=6,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": RED, "lw": 0.6},
        )  # fmt: skip
    if closeups:
        _figure_legend(fig, fig.axes[1], prefix="close-ups: ", loc="outside lower right")
    layers["closeups"] = closeups
    fig.suptitle(title)
    return fig, layers


def residual_arrows_figure(
    positions: np.ndarray, residuals: np.ndarray, flagged: np.ndarray, carpet: Carpet
) -> tuple[Figure, dict[str, Any]]:
    """Mean residual (M, 2) [m] of each marker at its layout position (M, 2); ``flagged`` red."""
    fig = new_figure((8, 4.4))
    layers = draw_residual_arrows(
        fig.add_subplot(), positions, residuals, flagged, carpet, "from the true position"
    )
    fig.suptitle("After calibration: mean residual per marker")
    return fig, layers


def error_vs_distance_figure(
    distance: np.ndarray,
    error_before: np.ndarray,
    error_after: np.ndarray,
    edges: tuple[float, ...],
) -> tuple[Figure, dict[str, Any]]:
    """Ground error [m] (N,) of each detection vs distance (N,) [m], before and after calibration."""
    fig = new_figure((8, 5.0))
    layers = draw_error_vs_distance(fig.add_subplot(), distance, error_before, error_after, edges)
    fig.suptitle("Ground error vs distance, before and after calibration")
    return fig, layers


def coverage_figure(carpet: Carpet, counts: np.ndarray) -> tuple[Figure, dict[str, Any]]:
    """Inlier detections per marker (M,), layout order."""
    fig = new_figure((8, 4.4))
    layers = draw_coverage(fig.add_subplot(), carpet, counts)
    fig.suptitle("Coverage of the carpet: inlier detections per marker")
    return fig, layers


# ----------------------------------------------------------------------------- camera latency
def draw_residual_vs_velocity(
    ax: Axes, joint: str, series: list[tuple[str, np.ndarray, np.ndarray]]
) -> dict[str, Any]:
    """Each frame's apparent error of the sweep joint [rad] (F,) vs its velocity [rad/s] (F,),
    one scatter and one least-squares line through 0 per ``(label, velocity, apparent)``.

    A camera latency L makes the apparent error L * velocity: a line of slope L
    that changes sign with the sweep direction. Drawn in deg and deg/s; layers
    ``<label>`` (F, 2) in deg, deg/s and ``<label>_slope_s`` [s].
    """
    layers: dict[str, Any] = {}
    colours = {"before": (GREY, BLACK), "after": (BLUE, RED)}
    for label, velocity, apparent in series:
        dots, line = colours.get(label, (BLUE, RED))
        v, a = np.degrees(np.asarray(velocity, float)), np.degrees(np.asarray(apparent, float))
        slope = float(v @ a / (v @ v)) if v @ v > 0 else 0.0  # [deg / (deg/s)] = [s]
        ax.scatter(v, a, s=5, c=dots, alpha=0.5, lw=0, label=f"{label}: one frame", rasterized=True)
        ends = np.array([v.min(), v.max()]) if len(v) else np.zeros(2)
        ax.plot(ends, slope * ends, c=line, lw=2, label=f"{label}: slope {1000 * slope:+.1f} ms")
        layers[label] = np.column_stack([v, a])
        layers[f"{label}_slope_s"] = slope
    ax.axhline(0.0, c=BLACK, lw=0.5)
    ax.set_xlabel(f"{joint} velocity [deg/s]")
    ax.set_ylabel(f"apparent {joint} error of the frame [deg]")
    ax.grid(True, alpha=0.3)
    _legend(ax, loc="upper left", markerscale=3)
    return layers


def residual_vs_velocity_figure(
    joint: str, series: list[tuple[str, np.ndarray, np.ndarray]]
) -> tuple[Figure, dict[str, Any]]:
    """The residual against the sweep joint's velocity (camera latency), before and after."""
    fig = new_figure((8, 5.0))
    layers = draw_residual_vs_velocity(fig.add_subplot(), joint, series)
    fig.suptitle(f"Residual vs {joint} velocity: a slope is a camera latency")
    return fig, layers
