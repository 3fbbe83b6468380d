"""The calibration report: ``report.md`` plus PNG figures like the paper's (Figs. 5-9).

:func:`write_report` takes a :class:`~calibrate.pipeline.CalibrationRun`, computes
the held-out validation, the offsets' uncertainty and the misplaced-marker
test, draws the figures into ``<out>/figures/`` and writes ``<out>/report.md``
(summary numbers first). The figures are drawn by :mod:`calibrate.output.figures`
from the arrays this module takes out of the run; docs/report.md explains
every number and figure.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from calibrate.assess.selfcheck import HOLDOUT, HOLDOUT_FRACTION, SelfCheck, self_check
from calibrate.assess.uncertainty import Uncertainty
from calibrate.assess.validation import (
    DISTANCE_EDGES_M,
    SPLITS,
    Band,
    HeldOutValidation,
    MisplacedMarkers,
    error_by_bearing,
    error_by_distance,
    held_out_validation,
    misplaced_markers,
    robot_polar,
)
from calibrate.exceptions import CalibrationError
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
from calibrate.solve.latency import DIRECTION_MIN_RAD, DIRECTION_Z
from robot_description.plumbing.files import atomic_path, atomic_write_text

#: A removed detection this many final spreads from its marker's kept mean is a false detection.
FALSE_DETECTION_SPREADS = FAR_SPREADS
#: Held-out RMS / training RMS up to which the fit counts as predicting unseen data.
GENERALISATION_LIMIT = 1.5
FIGURE_DIR = "figures"
REPORT_FILE = "report.md"


@dataclass(frozen=True)
class FigureData:
    """A drawn figure: file name, caption, the Figure and the plotted arrays per layer."""

    name: str
    file: str
    caption: str
    figure: Figure
    layers: dict[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------- analysis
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


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` computed and wrote."""

    directory: Path
    markdown: Path
    text: str
    figures: dict[str, FigureData]
    uncertainty: Uncertainty
    validation: HeldOutValidation | None
    misplaced: MisplacedMarkers
    by_distance: list[Band]
    by_bearing: list[Band]
    examples: OutlierExamples
    selfcheck: SelfCheck | None = None


def _marker_figure(
    run: CalibrationRun, marker_id: int, name: str, file: str, caption: str
) -> FigureData:
    p = run.problem
    sel = ~p.no_ground & (p.marker_ids_all == marker_id)
    removed = (p.outliers.removed_in_pass > 0)[sel]
    where = "rule at x = 0" if not np.any(p.outlier_x) else "rule at the first solution"
    carpet = run.bound.dataset.carpet
    truth = carpet.positions[carpet.index_of([marker_id])[0]]
    fig, layers = outlier_figure(p.points_at_outlier_x[sel, :2], removed, truth, marker_id, where)
    layers["marker_id"] = marker_id
    return FigureData(name, file, caption, fig, layers)


def build_figures(
    run: CalibrationRun, misplaced: MisplacedMarkers, examples: OutlierExamples
) -> dict[str, FigureData]:
    """All report figures (not yet saved)."""
    p = run.problem
    carpet = run.bound.dataset.carpet
    placement = run.bound.dataset.placement
    truth = carpet.positions
    zero = np.zeros(len(p.offsets))
    x = run.result.x
    figures: dict[str, FigureData] = {}

    all0, valid0 = p.ground_points(zero, inliers_only=False)
    inl0, v0 = p.ground_points(zero)
    inlx, vx = p.ground_points(x)
    view = View.around(carpet, inl0[v0, :2])  # Figs. 5, 8, 9 alike: the inliers before calibration
    fig, layers = all_detections_figure(all0[valid0, :2], truth, carpet, view)
    figures["fig5"] = FigureData(
        "fig5", "fig5_before_calibration.png",
        "Fig. 5: every detection's calculated position at x = 0, false ones included: "
        "(a) as dots, (b) counted per cell. Clusters off their circles: the offsets to calibrate.",
        fig, layers,
    )  # fmt: skip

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

    marker_ids = p.marker_ids_all[p.inlier_index]
    distance_of = dict(
        zip(carpet.ids.tolist(), robot_polar(truth, placement)[0].tolist(), strict=True)
    )
    zoom = zoom_markers([marker_ids[v0], marker_ids[vx]], distance_of)
    for name, file, pts, valid, title, caption in (
        ("fig8", "fig8_after_outlier_removal.png", inl0, v0,
         "After outlier removal, before calibration (x = 0): the inliers",
         "Fig. 8: the inliers at x = 0; close-ups A-D in mm from the true position."),
        ("fig9", "fig9_after_calibration.png", inlx, vx,
         "After calibration (x = x*): the inliers",
         "Fig. 9: the inliers at the calibrated offsets; close-ups A-D (same markers as Fig. 8) "
         "in mm from the true position: the remaining error."),
    ):  # fmt: skip
        fig, layers = positions_figure(
            pts[valid, :2], marker_ids[valid], truth, carpet, view, zoom, title
        )
        figures[name] = FigureData(name, file, caption, fig, layers)

    tested = misplaced.markers
    fig, layers = residual_arrows_figure(
        np.array([m.position for m in tested]).reshape(-1, 2),
        np.array([m.mean for m in tested]).reshape(-1, 2),
        np.array([m.flagged for m in tested], bool),
        carpet,
    )
    layers["marker_ids"] = np.array([m.marker_id for m in tested], int)
    figures["arrows"] = FigureData(
        "arrows", "residual_arrows.png",
        "Mean residual p_hat - p of each marker after calibration, drawn from its true position "
        "and magnified (factor in the title, key arrow in mm); misplaced markers red.",
        fig, layers,
    )  # fmt: skip

    distance, _ = robot_polar(p.targets, placement)
    fig, layers = error_vs_distance_figure(
        distance,
        np.linalg.norm(p.ground_errors(zero), axis=1),
        np.linalg.norm(p.ground_errors(x), axis=1),
        DISTANCE_EDGES_M,
    )
    figures["distance"] = FigureData(
        "distance", "error_vs_distance.png",
        "Ground error of each inlier detection vs its marker's distance from the feet, before "
        "(grey) and after (blue) calibration; lines: RMS per distance band.",
        fig, layers,
    )  # fmt: skip

    counts = np.zeros(len(carpet.markers), int)
    rows = carpet.index_of(p.marker_ids_all[p.inlier])
    np.add.at(counts, rows, 1)
    fig, layers = coverage_figure(carpet, counts)
    figures["coverage"] = FigureData(
        "coverage", "coverage.png",
        "Coverage of the carpet: inlier detections per marker; red x: never detected.",
        fig, layers,
    )  # fmt: skip
    latency = latency_figure(run)
    if latency is not None:
        figures["latency"] = latency
    return figures


# ----------------------------------------------------------------------------- markdown
def _cm(value: float) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def _deg(value: float, digits: int = 4) -> str:
    return "inf" if not math.isfinite(value) else f"{math.degrees(value):.{digits}f}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _band_rows(bands: list[Band], held: list[Band] | None) -> list[list[str]]:
    rows = []
    for i, b in enumerate(bands):
        row = [
            b.label,
            str(b.after.count),
            _cm(b.before.rms_m),
            _cm(b.after.rms_m),
            _cm(b.after.p95_m),
        ]
        if held is not None:
            h = held[i] if i < len(held) else None
            row += (
                [str(h.after.count), _cm(h.before.rms_m), _cm(h.after.rms_m)]
                if h
                else ["0", "-", "-"]
            )
        rows.append(row)
    return rows


def _dof(uncertainty: Uncertainty, i: int) -> str:
    dof = uncertainty.degrees_of_freedom
    if dof is None or uncertainty.estimator != "frames" or not math.isfinite(dof[i]):
        return "-"
    return f"{dof[i]:.0f}"


def report_markdown(
    run: CalibrationRun,
    uncertainty: Uncertainty,
    validation: HeldOutValidation | None,
    misplaced: MisplacedMarkers,
    by_distance: list[Band],
    by_bearing: list[Band],
    figures: dict[str, FigureData],
    *,
    truth: dict[str, float] | None = None,
    source: str | None = None,
    selfcheck: SelfCheck | None = None,
) -> str:
    """The text of report.md: the summary numbers first, then the details and the figures."""
    b, a, p, r = run.before, run.after, run.problem, run.result
    lines = ["# Calibration report", ""]
    lines += _table(
        ["", "before (x = 0)", "after"],
        [
            ["J [m^2]", f"{b['J']:.4f}", f"{a['J']:.4f}"],
            ["J reduction", "", f"{run.reduction_percent:.2f} %"],
            ["J / detection [m^2]", f"{b['J_per_detection']:.6f}", f"{a['J_per_detection']:.6f}"],
            ["RMS error [cm]", _cm(b["rms_m"]), _cm(a["rms_m"])],
            ["mean error [cm]", _cm(b["mean_error_m"]), _cm(a["mean_error_m"])],
        ]
        + (
            [
                [
                    f"held-out {validation.split} RMS [cm] ({validation.after.count} detections)",
                    _cm(validation.before.rms_m),
                    _cm(validation.after.rms_m),
                ]
            ]
            if validation is not None
            else []
        ),
    )
    lines += [
        "",
        f"Detections: {run.detections_text}. Method {r.method}, {r.iterations} iterations, "
        f"residual {p.residual_kind}.",
        *(["", "Input notes:", ""] + [f"- {note}" for note in p.bound.notes] if p.bound.notes else []),
        "",
        "Checks:",
        "",
    ]
    checks = []
    if validation is not None:
        ratio = validation.generalisation_ratio
        checks.append(
            (
                ratio <= GENERALISATION_LIMIT,
                f"held-out RMS / training RMS = {ratio:.2f} (<= {GENERALISATION_LIMIT:g}: the fit "
                "predicts detections it has not seen)",
            )
        )
    checks.append(
        (not run.implausible, f"offsets plausible (all within {run.plausibility_limit_deg:g} deg)"
         if not run.implausible else f"implausible offsets: {', '.join(run.implausible)}")
    )  # fmt: skip
    checks.append(
        (not uncertainty.warnings, "every offset determined by the data" if not uncertainty.warnings
         else f"{len(uncertainty.warnings)} observability warning(s), see below")
    )  # fmt: skip
    flagged = misplaced.flagged
    checks.append(
        (not flagged, "no misplaced markers" if not flagged
         else f"misplaced marker(s): {', '.join(str(m.marker_id) for m in flagged)}")
    )  # fmt: skip
    if selfcheck is not None:
        checks.append((selfcheck.passed, selfcheck.message))
    lines += [f"- [{'x' if ok else ' '}] {text}" for ok, text in checks]
    needed = uncertainty.frames_needed().message
    lines += ["", f"{needed[0].upper()}{needed[1:]}."]
    if source:
        lines += ["", f"Source: {source}"]
    lines += ["", f"Written {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}.", ""]

    lines += ["## Offsets", ""]
    se = uncertainty.standard_errors
    header = ["offset", "value [deg]", "standard error [deg]", "dof", "naive s.e. [deg]"]
    if truth:
        header += ["true [deg]", "error / s.e."]
    rows = []
    for i, name in enumerate(p.offsets):
        row = [
            name,
            _deg(r.x[i]),
            _deg(se[i]),
            _dof(uncertainty, i),
            _deg(uncertainty.naive_standard_errors[i]),
        ]
        if truth:
            t = truth.get(name)
            row += (
                ["-", "-"]
                if t is None
                else [_deg(t), f"{(r.x[i] - t) / se[i]:+.2f}" if se[i] > 0 else "-"]
            )
        rows.append(row)
    lines += _table(header, rows)
    chosen = [
        n[len("offsets: ") :] for n in p.bound.robot.config.notes if n.startswith("offsets: ")
    ]
    if chosen:  # a robot without a neck: the set was chosen on this data
        lines += ["", "Offset set chosen on this data (docs/robot-config.md):", ""]
        lines += [f"- {note}" for note in chosen]
    unit = "m" if uncertainty.residual_kind == "ground" else "px"
    fit = (
        "least squares"
        if uncertainty.loss == "linear"
        else f"{uncertainty.loss} loss, scale {uncertainty.scale:.4g} {unit} (the fit's IRLS "
        "weights in the sandwich), over every detection with a ground point, as the fit"
    )
    clusters = (
        f"time blocks of {uncertainty.block_seconds:g} s (the EKF's orientation errors are "
        "correlated over seconds)"
        if uncertainty.block_seconds > 0
        else "robot states (frames)"
    )
    estimator = (
        f"sandwich clustered by {clusters} (CR3, leave one cluster out), each s.e. widened "
        "so that +-3 s.e. is the 99.73 % interval of a t distribution with the dof shown"
        if uncertainty.estimator == "frames"
        else "naive"
    )
    lines += [
        "",
        f"Standard errors: {estimator}; {fit}; over {uncertainty.n_frames} "
        f"{'time blocks' if uncertainty.block_seconds > 0 else 'frames'}, "
        f"{uncertainty.n_residuals} residuals "
        f"(residual s.d. {math.sqrt(uncertainty.residual_variance):.4g} {unit}).",
        "",
        "Correlation of the estimates:",
        "",
    ]
    corr = uncertainty.correlation
    lines += _table(
        [""] + list(p.offsets),
        [[n] + [f"{v:+.2f}" for v in corr[i]] for i, n in enumerate(p.offsets)],
    )
    lines += [
        "",
        "Singular values of the column-normalised Jacobian: "
        + ", ".join(f"{s:.3f}" for s in uncertainty.singular_values)
        + f" (condition {uncertainty.condition:.3g}).",
        "",
        "## Warnings",
        "",
    ]
    if uncertainty.warnings:
        for w in uncertainty.warnings:
            lines += [f"- **{w.message}.** Advice: {w.advice}."]
    else:
        lines += ["None: the data tell every offset apart."]
    lines += ["", "## Misplaced markers", ""]
    if flagged:
        lines += _table(
            ["marker", "layout x, y [m]", "detected at x, y [m]", "off by [cm]", "z", "detections"],
            [
                [
                    str(m.marker_id),
                    f"{m.position[0]:.3f}, {m.position[1]:.3f}",
                    f"{m.apparent_position[0]:.3f}, {m.apparent_position[1]:.3f}",
                    f"{100 * float(np.linalg.norm(m.offset)):.1f}",
                    f"{m.z:.0f}",
                    str(m.n),
                ]
                for m in flagged
            ],
        )
        lines += ["", "Check the print and the placement of these markers (or fix carpet.yaml)."]
    else:
        lines += ["None."]
    lines += [
        "",
        f"Test: the mean residual of each marker with >= {misplaced.min_detections} detections, minus "
        f"the median of its {misplaced.neighbours} nearest neighbours' means, flagged when >= "
        f"{100 * misplaced.min_offset_m:g} cm and >= {misplaced.z_limit:g} standard errors "
        f"({len(misplaced.markers)} markers tested, {len(misplaced.untested)} with too few detections).",
        "",
    ]
    held_header = ["held-out n", "held-out RMS before", "held-out RMS after"] if validation else []
    for title, bands, held in (
        (
            "Error by distance from the feet centre",
            by_distance,
            validation.by_distance if validation else None,
        ),
        ("Error by bearing (+ left)", by_bearing, validation.by_bearing if validation else None),
    ):
        lines += [
            f"## {title}",
            "",
            "All inlier detections (and the held-out ones); errors [cm].",
            "",
        ]
        lines += _table(
            ["band", "detections", "RMS before", "RMS after", "95 % after"] + held_header,
            _band_rows(bands, held),
        )
        lines.append("")
    if validation is not None:
        lines += [
            "## Held-out validation",
            "",
            f"Split by {validation.split}: {len(validation.held_out)} {validation.split} held out "
            f"({validation.n_total} detections, {validation.n_removed} removed as outliers or "
            "missing the ground); fitted without them:",
            "",
        ]
        lines += _table(
            ["offset", "fit without held-out [deg]", "full fit [deg]"],
            [[n, _deg(validation.x_train[i]), _deg(r.x[i])] for i, n in enumerate(p.offsets)],
        )
        lines += [
            "",
            f"Training RMS {_cm(validation.train.rms_m)} cm; held-out RMS {_cm(validation.after.rms_m)} cm "
            f"after, {_cm(validation.before.rms_m)} cm before; held-out 95 % {_cm(validation.after.p95_m)} cm.",
            "",
        ]
    lines += latency_markdown(run)
    lines += ["## Figures", ""]
    if run.cameras:  # several cameras: one marker's cluster is per camera
        lines += ["Figs. 6 and 7 (one marker's outlier removal) are drawn per camera: see Cameras.", ""]
    elif "fig6" not in figures:
        lines += [
            "Fig. 6 is left out: no marker has a removed detection farther than "
            f"{FALSE_DETECTION_SPREADS:g} spreads from its cluster (no false detections).",
            "",
        ]
    if "fig7" not in figures and not run.cameras:
        lines += ["Fig. 7 is left out: every marker has false detections.", ""]
    for fig in figures.values():
        lines += [f"![{fig.name}]({FIGURE_DIR}/{fig.file})", "", fig.caption, ""]
    return "\n".join(lines)


def write_report(
    run: CalibrationRun,
    out_dir: str | Path,
    *,
    holdout: str | None = "markers",
    fraction: float = 0.2,
    truth: dict[str, float] | None = None,
    source: str | None = None,
    dpi: int = 100,
) -> Report:
    """Analyse ``run``, draw the figures into ``out_dir/figures`` and write ``out_dir/report.md``.

    ``holdout``: ``"markers"``, ``"poses"`` or None (no held-out fit);
    ``truth``: optional true offsets [rad] (simulations) for a comparison column.
    """
    if holdout is not None and holdout not in SPLITS:
        raise CalibrationError(f"report: holdout must be one of {SPLITS} or None, got {holdout!r}")
    out = Path(out_dir)
    p, x = run.problem, run.result.x
    # the run's own self-check when the held-out split is the default one (computed once)
    if (holdout, fraction) == (HOLDOUT, HOLDOUT_FRACTION):
        check = run.selfcheck
    else:
        held = (
            None
            if holdout is None
            else held_out_validation(
                p,
                split=holdout,
                fraction=fraction,
                method="lm",
                loss=run.loss,
                fit_rule=run.fitted.rule,
            )
        )
        check = self_check(run, validation=held, holdout=None)
    uncertainty, validation, misplaced = check.uncertainty, check.validation, check.misplaced
    placement = run.bound.dataset.placement
    zero = np.zeros(len(p.offsets))
    before, after = p.ground_errors(zero), p.ground_errors(x)
    by_distance = error_by_distance(p.targets, before, after, placement)
    by_bearing = error_by_bearing(p.targets, before, after, placement)
    several = bool(run.cameras)
    # several cameras: the outlier rule groups by camera and marker, so Figs. 6 and 7
    # (one marker's cluster) are drawn per camera, with every other figure
    examples = OutlierExamples(None, None) if several else outlier_examples(run)
    figures = build_figures(run, misplaced, examples)
    per_camera = camera_figures(run) if several else {}
    for fig in [*figures.values(), *(f for c in per_camera.values() for f in c.values())]:
        with atomic_path(out / FIGURE_DIR / fig.file) as tmp:
            fig.figure.savefig(tmp, dpi=dpi, format="png")
    text = report_markdown(
        run, uncertainty, validation, misplaced, by_distance, by_bearing, figures,
        truth=truth, source=source, selfcheck=check,
    )  # fmt: skip
    if several:
        text += "\n" + "\n".join(cameras_markdown(run, per_camera))
        figures = {**figures, **{f"{c}/{k}": f for c, d in per_camera.items() for k, f in d.items()}}
    markdown = out / REPORT_FILE
    atomic_write_text(markdown, text)
    return Report(
        directory=out,
        markdown=markdown,
        text=text,
        figures=figures,
        uncertainty=uncertainty,
        validation=validation,
        misplaced=misplaced,
        by_distance=by_distance,
        by_bearing=by_bearing,
        examples=examples,
        selfcheck=check,
    )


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
                fig, name=f"{name} {fig.name}", file=f"{name}_{fig.file}",
                caption=f"Camera {name}: {fig.caption}",
            )  # fmt: skip
            for key, fig in figures.items()
            if key != "latency"  # one time offset for the robot: drawn once
        }
    return result


def cameras_markdown(run: CalibrationRun, figures: dict[str, dict[str, FigureData]]) -> list[str]:
    """report.md's section on several cameras: each camera's numbers at the joint
    solution, its calibration alone, and its figures."""
    lines = [
        "## Cameras",
        "",
        "One solve fits every camera: torso and joint offsets are shared, each camera has "
        "its own mount offsets (`<camera>/camera_roll`, ...). Per camera at the joint "
        "solution (RMS [cm]), and each camera calibrated alone on its own inliers (the shared "
        "offsets and its mount offsets; calibrate/assess/cameras.py):",
        "",
    ]
    lines += _table(
        ["camera", "frames", "detections used", "RMS before", "RMS after"],
        [
            [r.name, str(r.frames), f"{r.detections_used} of {r.detections_total}",
             _cm(r.before["rms_m"]), _cm(r.after["rms_m"])]
            for r in run.cameras
        ],
    )  # fmt: skip
    se = run.selfcheck.uncertainty.standard_errors
    header = ["offset", "joint [deg]", "s.e."]
    for r in run.cameras:
        header += [f"{r.name} alone", "s.e."]
    rows = []
    for i, offset in enumerate(run.problem.offsets):
        row = [offset, _deg(run.result.x[i]), _deg(se[i])]
        for r in run.cameras:
            if r.alone_x is not None and offset in r.alone_offsets:
                k = r.alone_offsets.index(offset)
                row += [_deg(r.alone_x[k]), _deg(r.alone_standard_errors[k])]  # type: ignore[index]
            else:
                row += ["-", ""]
        rows.append(row)
    lines += ["", *_table(header, rows), ""]
    for r in run.cameras:
        lines += [f"{r.name}: {note}" for note in r.notes]
    for name, figs in figures.items():
        lines += ["", f"### Camera {name}", ""]
        if "fig6" not in figs:
            lines += [f"Fig. 6 is left out for {name}: no false detections found.", ""]
        for fig in figs.values():
            lines += [f"![{fig.name}]({FIGURE_DIR}/{fig.file})", "", fig.caption, ""]
    return lines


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


def latency_markdown(run: CalibrationRun) -> list[str]:
    """The report's "Camera latency" section."""
    latency = run.time_offset
    if latency is None:
        return []
    lines = ["## Camera latency", "", f"{latency.message[0].upper()}{latency.message[1:]}."]
    if latency.estimated and latency.offsets_at_start is not None:
        lines += [
            "",
            f"Offsets with the time offset fixed at {1000 * latency.start:+.1f} ms, and what "
            "estimating it changed:",
            "",
        ]
        lines += _table(
            ["offset", f"at {1000 * latency.start:+.1f} ms [deg]", "final [deg]", "change [deg]"],
            [
                [
                    name,
                    _deg(latency.offsets_at_start[name]),
                    _deg(value),
                    f"{math.degrees(value - latency.offsets_at_start[name]):+.4f}",
                ]
                for name, value in run.result.offsets.items()
                if name in latency.offsets_at_start
            ],
        )
    warning = latency.direction_message()
    check = latency.direction_after
    if warning:
        lines += ["", f"**{warning}.**"]
    elif check is not None:
        lines += [
            "",
            f"The residuals do not depend on the sweep direction: frames turning '{check.joint}' "
            f"one way and the other differ by {math.degrees(check.difference):+.4f} deg "
            f"({check.z:.1f} s.e.; flagged above {DIRECTION_Z:g} s.e. and "
            f"{math.degrees(DIRECTION_MIN_RAD):g} deg).",
        ]
    else:
        lines += ["", "Too few frames sweep in both directions to test the residuals for latency."]
    return lines + [""]
