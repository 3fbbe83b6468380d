"""Every report figure reads without its caption: nothing clipped, units, legends, a title.

One small calibration (120 frames, false detections so that Figs. 6 and 7
both exist) renders every figure of the report; each is drawn with the Agg
renderer and its texts measured with ``get_window_extent``.
"""

from __future__ import annotations

import re
from functools import cache

import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from calibrate.assess.selfcheck import self_check
from calibrate.output.report_figures import FigureData, build_figures, outlier_examples
from calibrate.pipeline import calibrate_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel
from tests.conftest import REPO

#: A unit in brackets ("[m]", "[mm]", "[count]") or in parentheses ("(mm)").
UNIT = re.compile(r"\[[^\]]+\]|\((?:mm|cm|m|px|deg|rad|s)\)")
#: A Markdown viewer shows about 1000 px at 100 %; the report saves at 100 dpi.
MAX_WIDTH_IN = 10.0
MIN_FONT_PT = 8.0


@cache
def figures() -> dict[str, FigureData]:
    robot = RobotModel.load("kidsize")
    settings = SimulationSettings(n_frames=120, seed=5, false_positive_rate=0.02)
    run = calibrate_dataset(simulate(robot, paper_truth(robot.offsets), settings).dataset)
    misplaced = self_check(run, holdout=None).misplaced
    return build_figures(run, misplaced, outlier_examples(run))


NAMES = ("fig5", "fig6", "fig7", "fig8", "fig9", "arrows", "distance", "coverage")


@pytest.fixture(scope="module", params=NAMES)
def drawn(request: pytest.FixtureRequest) -> tuple[str, Figure]:
    data = figures()[request.param]
    FigureCanvasAgg(data.figure)
    data.figure.canvas.draw()  # runs the constrained layout, as savefig does
    return request.param, data.figure


def _tick_labels(ax: Axes) -> list[Text]:
    """The tick labels the axes draws: visible, with text, at a tick inside the view."""
    labels = []
    for axis in (ax.xaxis, ax.yaxis):
        lo, hi = sorted(axis.get_view_interval())
        span = hi - lo
        for tick in axis.get_major_ticks() + axis.get_minor_ticks():
            if not (tick.get_visible() and lo - 1e-9 * span <= tick.get_loc() <= hi + 1e-9 * span):
                continue
            labels += [t for t in (tick.label1, tick.label2) if t.get_visible() and t.get_text()]
    return labels


def _texts(fig: Figure) -> list[Text]:
    """Every text drawn: titles, axis labels, tick labels, legends, annotations."""
    ticks = {id(t) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)
             for tick in axis.get_major_ticks() + axis.get_minor_ticks()
             for t in (tick.label1, tick.label2)}  # fmt: skip
    others = [
        t
        for t in fig.findobj(Text)
        if id(t) not in ticks and t.get_visible() and t.get_text().strip()
    ]
    return others + [t for ax in fig.axes for t in _tick_labels(ax)]


def test_no_text_is_clipped(drawn: tuple[str, Figure]) -> None:
    name, fig = drawn
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    clipped = []
    for text in _texts(fig):
        box: Bbox = text.get_window_extent(renderer)
        inside = (
            box.x0 >= page.x0 - 0.5
            and box.y0 >= page.y0 - 0.5
            and box.x1 <= page.x1 + 0.5
            and box.y1 <= page.y1 + 0.5
        )
        if not inside:
            clipped.append((text.get_text(), box.bounds))
    assert not clipped, f"{name}: clipped {clipped} (figure {page.bounds})"


def test_every_axis_has_a_label_with_units(drawn: tuple[str, Figure]) -> None:
    name, fig = drawn
    for i, ax in enumerate(fig.axes):
        ticks = _tick_labels(ax)
        for axis in (ax.xaxis, ax.yaxis):
            if not any(t in ticks for t in axis.get_ticklabels(which="both")):
                continue  # an axis without numbers (a colorbar's short side) needs no label
            label = axis.get_label_text()
            assert UNIT.search(label), f"{name}, axes {i}: axis label {label!r} has no unit"


def _series(fig: Figure) -> set[str]:
    """Labels of the plotted series (scatter, quiver, lines, meshes), without counts."""
    labels = set()
    for ax in fig.axes:
        for artist in [*ax.collections, *ax.lines, *ax.patches]:
            label = artist.get_label()
            if label and not label.startswith("_"):
                labels.add(label)
    return labels


def test_a_legend_names_every_series_and_the_figure_has_a_title(
    drawn: tuple[str, Figure],
) -> None:
    name, fig = drawn
    assert fig.get_suptitle().strip(), f"{name}: no title"
    series = _series(fig)
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends)
    entries = [t.get_text() for legend in legends for t in legend.get_texts()]
    if len(series) > 1:
        missing = [s for s in series if not any(s in entry for entry in entries)]
        assert not missing, f"{name}: series {missing} not in a legend ({entries})"


def test_readable_at_100_percent(drawn: tuple[str, Figure]) -> None:
    name, fig = drawn
    width, _ = fig.get_size_inches()
    assert width <= MAX_WIDTH_IN, f"{name}: {width} in wide"
    small = {t.get_text() for t in _texts(fig) if t.get_fontsize() < MIN_FONT_PT}
    assert not small, f"{name}: text below {MIN_FONT_PT:g} pt: {sorted(small)[:5]}"


def test_every_report_figure_is_checked() -> None:
    assert set(figures()) == set(NAMES)
    data = figures()
    # Fig. 9: true positions drawn on top of the detections, as open markers
    ax = data["fig9"].figure.axes[0]
    true = next(c for c in ax.collections if c.get_label().startswith("true"))
    assert true.get_facecolor().size == 0 or true.get_facecolor()[0][3] == 0
    assert all(true.get_zorder() > c.get_zorder() for c in ax.collections if c is not true)


def test_docs_show_every_figure_small() -> None:
    """docs/report.md shows each report figure (committed PNGs, each under 150 KB)."""
    docs = REPO / "docs"
    text = (docs / "report.md").read_text()
    for data in figures().values():
        png = docs / "figures" / data.file
        assert f"](figures/{data.file})" in text, data.file
        assert png.is_file() and png.stat().st_size < 150_000, png
