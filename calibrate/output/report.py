"""The calibration report: ``report.md`` and its PNG figures like the paper's (Figs. 5-9).

:func:`write_report` takes a :class:`~calibrate.pipeline.CalibrationRun` and
goes in steps: :func:`report_analysis` (the self-check with the held-out
validation, the offsets' uncertainty and the misplaced-marker test; the errors
per band), :func:`~calibrate.output.report_figures.build_figures` (the figures,
saved into ``<out>/figures/``) and :func:`report_markdown` (``<out>/report.md``,
summary numbers first: one function per section, each returning its lines).
docs/report.md explains every number and figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from calibrate.assess.selfcheck import (
    HOLDOUT,
    HOLDOUT_FRACTION,
    SelfCheck,
    held_out_fit,
    self_check,
)
from calibrate.assess.uncertainty import Uncertainty
from calibrate.assess.validation import (
    SPLITS,
    Band,
    HeldOutValidation,
    MisplacedMarkers,
    error_by_bearing,
    error_by_distance,
)
from calibrate.exceptions import CalibrationError
from calibrate.output.report_figures import (
    FALSE_DETECTION_SPREADS,
    FigureData,
    OutlierExamples,
    build_figures,
    camera_figures,
    outlier_examples,
)
from calibrate.output.summary import intrinsics_lines, offset_labels, table_value
from calibrate.results import CalibrationRun
from calibrate.solve.latency import DIRECTION_MIN_RAD, DIRECTION_Z, TimeOffset
from robot_description.plumbing.files import atomic_path, atomic_write_text

#: Held-out RMS / training RMS up to which the fit counts as predicting unseen data.
GENERALISATION_LIMIT = 1.5
FIGURE_DIR = "figures"
REPORT_FILE = "report.md"


@dataclass(frozen=True)
class ReportAnalysis:
    """What the report computes from a run beyond the run's own numbers.

    ``selfcheck``: the self-check, with the offsets' uncertainty, the held-out
    validation (None: no held-out fit) and the misplaced-marker test it used;
    ``by_distance`` / ``by_bearing``: the inliers' errors per band before and
    after; ``examples``: the markers of Figs. 6 and 7.
    """

    selfcheck: SelfCheck
    by_distance: list[Band]
    by_bearing: list[Band]
    examples: OutlierExamples

    @property
    def uncertainty(self) -> Uncertainty:
        return self.selfcheck.uncertainty

    @property
    def validation(self) -> HeldOutValidation | None:
        return self.selfcheck.validation

    @property
    def misplaced(self) -> MisplacedMarkers:
        return self.selfcheck.misplaced


@dataclass(frozen=True)
class ReportOptions:
    """What report.md shows besides the run and its analysis.

    ``truth``: true offsets [rad] (simulations) for a comparison column;
    ``source``: where the calibration came from (a dataset path), named in the summary.
    """

    truth: dict[str, float] | None = None
    source: str | None = None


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


# ----------------------------------------------------------------------------- analysis
def report_analysis(
    run: CalibrationRun, holdout: str | None = HOLDOUT, fraction: float = HOLDOUT_FRACTION
) -> ReportAnalysis:
    """The self-check (held out by ``holdout`` / ``fraction``), the error bands and the
    example markers of ``run``."""
    if holdout is not None and holdout not in SPLITS:
        raise CalibrationError(f"report: holdout must be one of {SPLITS} or None, got {holdout!r}")
    check = _self_check(run, holdout, fraction)
    by_distance, by_bearing = _error_bands(run)
    # several cameras: the outlier rule groups by camera and marker, so Figs. 6 and 7
    # (one marker's cluster) are drawn per camera, with every other figure
    examples = OutlierExamples(None, None) if run.cameras else outlier_examples(run)
    return ReportAnalysis(check, by_distance, by_bearing, examples)


def _self_check(run: CalibrationRun, holdout: str | None, fraction: float) -> SelfCheck:
    """The run's own self-check when the held-out split is the default one (computed
    once), else one with this split's held-out fit (``holdout`` None: without)."""
    if (holdout, fraction) == (HOLDOUT, HOLDOUT_FRACTION):
        return run.selfcheck
    held = None if holdout is None else held_out_fit(run, holdout, fraction)
    return self_check(run, validation=held, holdout=None)


def _error_bands(run: CalibrationRun) -> tuple[list[Band], list[Band]]:
    """The inliers' errors before (x = 0) and after, per distance band and per bearing band."""
    p = run.problem
    placement = run.bound.dataset.placement
    before, after = p.ground_errors(np.zeros(len(p.offsets))), p.ground_errors(run.result.x)
    return (
        error_by_distance(p.targets, before, after, placement),
        error_by_bearing(p.targets, before, after, placement),
    )


# ----------------------------------------------------------------------------- markdown
def _cm(value: float) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def _deg(value: float, digits: int = 4) -> str:
    return "inf" if not math.isfinite(value) else f"{math.degrees(value):.{digits}f}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _sentence(text: str) -> str:
    """``text`` capitalised, with a full stop."""
    return f"{text[0].upper()}{text[1:]}."


def report_markdown(
    run: CalibrationRun,
    analysis: ReportAnalysis,
    figures: dict[str, FigureData],
    per_camera: dict[str, dict[str, FigureData]] | None = None,
    options: ReportOptions = ReportOptions(),
) -> str:
    """The text of report.md: the summary numbers first, then the details and the figures;
    a run with several cameras ends with the Cameras section and each camera's figures
    ``per_camera``. Each section's lines end with a blank one."""
    sections = (
        _summary(run, analysis, options.source),
        _offsets_section(run, analysis.uncertainty, options.truth),
        _warnings_section(analysis.uncertainty),
        _misplaced_section(analysis.misplaced),
        *_band_sections(analysis),
        _held_out_section(run, analysis.validation),
        latency_markdown(run),
        _figures_section(run, figures),
        cameras_markdown(run, per_camera or {}) if run.cameras else [],
    )
    return "\n".join(line for section in sections for line in section)


def _summary(run: CalibrationRun, analysis: ReportAnalysis, source: str | None) -> list[str]:
    """The title, the numbers before and after, the fit, the checks and what more data would give."""
    return [
        "# Calibration report",
        "",
        *_summary_table(run, analysis.validation),
        "",
        *_fit_lines(run),
        "",
        "Checks:",
        "",
        *(f"- [{'x' if ok else ' '}] {text}" for ok, text in _checks(run, analysis)),
        "",
        _sentence(analysis.uncertainty.frames_needed().message),
        *(["", f"Source: {source}"] if source else []),
        "",
        f"Written {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}.",
        "",
    ]


def _summary_table(run: CalibrationRun, validation: HeldOutValidation | None) -> list[str]:
    """J, its reduction and the errors before (x = 0) and after; the held-out RMS."""
    b, a = run.before, run.after
    rows = [
        ["J [m^2]", f"{b['J']:.4f}", f"{a['J']:.4f}"],
        ["J reduction", "", f"{run.reduction_percent:.2f} %"],
        ["J / detection [m^2]", f"{b['J_per_detection']:.6f}", f"{a['J_per_detection']:.6f}"],
        ["RMS error [cm]", _cm(b["rms_m"]), _cm(a["rms_m"])],
        ["mean error [cm]", _cm(b["mean_error_m"]), _cm(a["mean_error_m"])],
    ]
    if validation is not None:
        rows.append(
            [
                f"held-out {validation.split} RMS [cm] ({validation.after.count} detections)",
                _cm(validation.before.rms_m),
                _cm(validation.after.rms_m),
            ]
        )
    return _table(["", "before (x = 0)", "after"], rows)


def _fit_lines(run: CalibrationRun) -> list[str]:
    """The detections used, the solver and the residual; the notes on the input."""
    p, r = run.problem, run.result
    lines = [
        f"Detections: {run.detections_text}. Method {r.method}, {r.iterations} iterations, "
        f"residual {p.residual_kind}."
    ]
    if p.bound.notes:
        lines += ["", "Input notes:", "", *(f"- {note}" for note in p.bound.notes)]
    return lines


def _checks(run: CalibrationRun, analysis: ReportAnalysis) -> list[tuple[bool, str]]:
    """(passed, text) of each check: generalisation, plausibility, observability,
    misplaced markers and the self-check."""
    checks = []
    validation = analysis.validation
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
    warnings = analysis.uncertainty.warnings
    checks.append(
        (not warnings, "every offset determined by the data" if not warnings
         else f"{len(warnings)} observability warning(s), see below")
    )  # fmt: skip
    flagged = analysis.misplaced.flagged
    checks.append(
        (not flagged, "no misplaced markers" if not flagged
         else f"misplaced marker(s): {', '.join(str(m.marker_id) for m in flagged)}")
    )  # fmt: skip
    adequacy = analysis.selfcheck.adequacy
    if adequacy is not None:  # structure left in the residuals names what the model lacks
        checks.append((adequacy.adequate, adequacy.message.removeprefix("WARNING: ")))
    checks.append((analysis.selfcheck.passed, analysis.selfcheck.message))
    return checks


def _offsets_section(
    run: CalibrationRun, uncertainty: Uncertainty, truth: dict[str, float] | None
) -> list[str]:
    """The offsets with their standard errors (and ``truth``), how the set was chosen,
    how the standard errors were estimated, their correlation and the conditioning."""
    offsets = run.problem.offsets
    return [
        "## Offsets",
        "",
        *_offsets_table(run, uncertainty, truth),
        *_intrinsics_lines(run),
        *_chosen_offsets(run),
        *_model_choice(run),
        "",
        _standard_errors_line(uncertainty),
        "",
        "Correlation of the estimates:",
        "",
        *_table(
            [""] + list(offsets),
            [
                [n] + [f"{v:+.2f}" for v in uncertainty.correlation[i]]
                for i, n in enumerate(offsets)
            ],
        ),
        "",
        "Singular values of the column-normalised Jacobian: "
        + ", ".join(f"{s:.3f}" for s in uncertainty.singular_values)
        + f" (condition {uncertainty.condition:.3g}).",
        "",
    ]


def _offsets_table(
    run: CalibrationRun, uncertainty: Uncertainty, truth: dict[str, float] | None
) -> list[str]:
    """Each offset's value, standard error, degrees of freedom and naive standard error
    [deg; mm for a camera position]; with ``truth`` [rad, m], the true value and the
    error in standard errors."""
    x, se = run.result.x, uncertainty.standard_errors
    labels, _, unit = offset_labels(list(run.problem.offsets))
    header = ["offset", f"value{unit}", f"standard error{unit}", "dof", f"naive s.e.{unit}"]
    if truth:
        header += [f"true{unit}", "error / s.e."]
    rows = []
    for i, name in enumerate(run.problem.offsets):

        def shown(value: float, name: str = name) -> str:
            return f"{table_value(name, value):.4f}"

        row = [
            labels[name],
            shown(x[i]),
            shown(se[i]),
            _dof(uncertainty, i),
            shown(uncertainty.naive_standard_errors[i]),
        ]
        if truth:
            t = truth.get(name)
            row += (
                ["-", "-"]
                if t is None
                else [shown(t), f"{(x[i] - t) / se[i]:+.2f}" if se[i] > 0 else "-"]
            )
        rows.append(row)
    return _table(header, rows)


def _intrinsics_lines(run: CalibrationRun) -> list[str]:
    """The refined intrinsics (camera.yaml beside calibrated.urdf); the offsets above
    and their standard errors are those at these intrinsics."""
    lines = intrinsics_lines(run)
    if not lines:
        return []
    return [
        "",
        "Intrinsics refined on this data (the offsets above are at these intrinsics; "
        "standard errors from the fit with them):",
        "",
        *(f"- {line.removeprefix('refined intrinsics of ')}" for line in lines),
    ]


def _dof(uncertainty: Uncertainty, i: int) -> str:
    dof = uncertainty.degrees_of_freedom
    if dof is None or uncertainty.estimator != "frames" or not math.isfinite(dof[i]):
        return "-"
    return f"{dof[i]:.0f}"


def _model_choice(run: CalibrationRun) -> list[str]:
    """The candidates beyond the robot's offset set: which the data showed, which not, why."""
    choice = run.model_choice
    if choice is None or not choice.decisions:
        return []
    return [
        "",
        "The model, chosen on this data (a candidate is added when the data determines it "
        f"and needs it: Wald p < {choice.level:g}; docs/calibration.md):",
        "",
        *(f"- {line.removeprefix('model: ')}" for line in choice.lines()),
    ]


def _chosen_offsets(run: CalibrationRun) -> list[str]:
    """A robot without a neck: why each offset of the set was chosen on this data."""
    prefix = "offsets: "
    chosen = [
        n[len(prefix) :] for n in run.problem.bound.robot.config.notes if n.startswith(prefix)
    ]
    if not chosen:
        return []
    return [
        "",
        "Offset set chosen on this data (docs/robot-config.md):",
        "",
        *(f"- {note}" for note in chosen),
    ]


def _standard_errors_line(uncertainty: Uncertainty) -> str:
    """How the standard errors were estimated: the estimator, the fit's loss, the clusters."""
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
    return (
        f"Standard errors: {estimator}; {fit}; over {uncertainty.n_frames} "
        f"{'time blocks' if uncertainty.block_seconds > 0 else 'frames'}, "
        f"{uncertainty.n_residuals} residuals "
        f"(residual s.d. {math.sqrt(uncertainty.residual_variance):.4g} {unit})."
    )


def _warnings_section(uncertainty: Uncertainty) -> list[str]:
    """The observability warnings with their advice."""
    if uncertainty.warnings:
        items = [f"- **{w.message}.** Advice: {w.advice}." for w in uncertainty.warnings]
    else:
        items = ["None: the data tell every offset apart."]
    return ["## Warnings", "", *items, ""]


def _misplaced_section(misplaced: MisplacedMarkers) -> list[str]:
    """The markers whose mean residual stands out from their neighbours', and the test."""
    flagged = misplaced.flagged
    lines = ["## Misplaced markers", ""]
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
    return lines + [
        "",
        f"Test: the mean residual of each marker with >= {misplaced.min_detections} detections, minus "
        f"the median of its {misplaced.neighbours} nearest neighbours' means, flagged when >= "
        f"{100 * misplaced.min_offset_m:g} cm and >= {misplaced.z_limit:g} standard errors "
        f"({len(misplaced.markers)} markers tested, {len(misplaced.untested)} with too few detections).",
        "",
    ]


def _band_sections(analysis: ReportAnalysis) -> list[list[str]]:
    """The errors per distance band and per bearing band (and the held-out ones)."""
    validation = analysis.validation
    held_header = ["held-out n", "held-out RMS before", "held-out RMS after"] if validation else []
    sections = []
    for title, bands, held in (
        (
            "Error by distance from the feet centre",
            analysis.by_distance,
            validation.by_distance if validation else None,
        ),
        (
            "Error by bearing (+ left)",
            analysis.by_bearing,
            validation.by_bearing if validation else None,
        ),
    ):
        sections.append(
            [
                f"## {title}",
                "",
                "All inlier detections (and the held-out ones); errors [cm].",
                "",
                *_table(
                    ["band", "detections", "RMS before", "RMS after", "95 % after"] + held_header,
                    _band_rows(bands, held),
                ),
                "",
            ]
        )
    return sections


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


def _held_out_section(run: CalibrationRun, validation: HeldOutValidation | None) -> list[str]:
    """The fit without the held-out share against the full fit, and the errors of both."""
    if validation is None:
        return []
    return [
        "## Held-out validation",
        "",
        f"Split by {validation.split}: {len(validation.held_out)} {validation.split} held out "
        f"({validation.n_total} detections, {validation.n_removed} removed as outliers or "
        "missing the ground); fitted without them:",
        "",
        *_table(
            ["offset", "fit without held-out [deg]", "full fit [deg]"],
            [
                [n, _deg(validation.x_train[i]), _deg(run.result.x[i])]
                for i, n in enumerate(run.problem.offsets)
            ],
        ),
        "",
        f"Training RMS {_cm(validation.train.rms_m)} cm; held-out RMS {_cm(validation.after.rms_m)} cm "
        f"after, {_cm(validation.before.rms_m)} cm before; held-out 95 % {_cm(validation.after.p95_m)} cm.",
        "",
    ]


def _figures_section(run: CalibrationRun, figures: dict[str, FigureData]) -> list[str]:
    """The figures with their captions, and why Fig. 6 or 7 is left out."""
    lines = ["## Figures", ""]
    if run.cameras:  # several cameras: one marker's cluster is per camera
        lines += [
            "Figs. 6 and 7 (one marker's outlier removal) are drawn per camera: see Cameras.",
            "",
        ]
    elif "fig6" not in figures:
        lines += [
            "Fig. 6 is left out: no marker has a removed detection farther than "
            f"{FALSE_DETECTION_SPREADS:g} spreads from its cluster (no false detections).",
            "",
        ]
    if "fig7" not in figures and not run.cameras:
        lines += ["Fig. 7 is left out: every marker has false detections.", ""]
    return lines + _figure_links(figures)


def _figure_links(figures: dict[str, FigureData]) -> list[str]:
    """Each figure's image link and caption."""
    lines = []
    for fig in figures.values():
        lines += [f"![{fig.name}]({FIGURE_DIR}/{fig.file})", "", fig.caption, ""]
    return lines


# ----------------------------------------------------------------------------- several cameras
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
        *_cameras_table(run),
        "",
        *_cameras_offsets_table(run),
        "",
    ]
    for r in run.cameras:
        lines += [f"{r.name}: {note}" for note in r.notes]
    for name, figs in figures.items():
        lines += ["", f"### Camera {name}", ""]
        if "fig6" not in figs:
            lines += [f"Fig. 6 is left out for {name}: no false detections found.", ""]
        lines += _figure_links(figs)
    return lines


def _cameras_table(run: CalibrationRun) -> list[str]:
    """Each camera's frames, detections used and RMS before and after at the joint solution."""
    return _table(
        ["camera", "frames", "detections used", "RMS before", "RMS after"],
        [
            [r.name, str(r.frames), f"{r.detections_used} of {r.detections_total}",
             _cm(r.before["rms_m"]), _cm(r.after["rms_m"])]
            for r in run.cameras
        ],
    )  # fmt: skip


def _cameras_offsets_table(run: CalibrationRun) -> list[str]:
    """Each offset [deg] of the joint solve and of each camera calibrated alone, with the
    standard errors ("-" where a camera alone has no such offset)."""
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
    return _table(header, rows)


# ----------------------------------------------------------------------------- camera latency
def latency_markdown(run: CalibrationRun) -> list[str]:
    """The report's "Camera latency" section (none without a time offset)."""
    latency = run.time_offset
    if latency is None:
        return []
    return [
        "## Camera latency",
        "",
        _sentence(latency.message),
        *_latency_changes(run, latency),
        *([] if run.readout is None else ["", _sentence(run.readout.message)]),
        "",
        _sweep_direction_line(latency),
        "",
    ]


def _latency_changes(run: CalibrationRun, latency: TimeOffset) -> list[str]:
    """An estimated time offset: the offsets [deg] at its start value and what estimating it changed."""
    if not latency.estimated or latency.offsets_at_start is None:
        return []
    start = latency.offsets_at_start
    return [
        "",
        f"Offsets with the time offset fixed at {1000 * latency.start:+.1f} ms, and what "
        "estimating it changed:",
        "",
        *_table(
            ["offset", f"at {1000 * latency.start:+.1f} ms [deg]", "final [deg]", "change [deg]"],
            [
                [name, _deg(start[name]), _deg(value), f"{math.degrees(value - start[name]):+.4f}"]
                for name, value in run.result.offsets.items()
                if name in start
            ],
        ),
    ]


def _sweep_direction_line(latency: TimeOffset) -> str:
    """Whether the residuals depend on the sweep direction (a latency left in the data)."""
    warning = latency.direction_message()
    check = latency.direction_after
    if warning:
        return f"**{warning}.**"
    if check is not None:
        return (
            f"The residuals do not depend on the sweep direction: frames turning '{check.joint}' "
            f"one way and the other differ by {math.degrees(check.difference):+.4f} deg "
            f"({check.z:.1f} s.e.; flagged above {DIRECTION_Z:g} s.e. and "
            f"{math.degrees(DIRECTION_MIN_RAD):g} deg)."
        )
    return "Too few frames sweep in both directions to test the residuals for latency."


# ----------------------------------------------------------------------------- writing
def write_report(
    run: CalibrationRun,
    out_dir: str | Path,
    *,
    holdout: str | None = HOLDOUT,
    fraction: float = HOLDOUT_FRACTION,
    truth: dict[str, float] | None = None,
    source: str | None = None,
    dpi: int = 100,
) -> Report:
    """Analyse ``run``, draw the figures into ``out_dir/figures`` and write ``out_dir/report.md``.

    ``holdout``: ``"markers"``, ``"poses"`` or None (no held-out fit);
    ``truth``: optional true offsets [rad] (simulations) for a comparison column.
    """
    out = Path(out_dir)
    analysis = report_analysis(run, holdout, fraction)
    figures = build_figures(run, analysis.misplaced, analysis.examples)
    per_camera = camera_figures(run) if run.cameras else {}
    _save_figures(
        [*figures.values(), *(f for c in per_camera.values() for f in c.values())], out, dpi
    )
    text = report_markdown(run, analysis, figures, per_camera, ReportOptions(truth, source))
    markdown = out / REPORT_FILE
    atomic_write_text(markdown, text)
    return Report(
        directory=out,
        markdown=markdown,
        text=text,
        figures={**figures, **{f"{c}/{k}": f for c, d in per_camera.items() for k, f in d.items()}},
        uncertainty=analysis.uncertainty,
        validation=analysis.validation,
        misplaced=analysis.misplaced,
        by_distance=analysis.by_distance,
        by_bearing=analysis.by_bearing,
        examples=analysis.examples,
        selfcheck=analysis.selfcheck,
    )


def _save_figures(figures: list[FigureData], out: Path, dpi: int) -> None:
    """Each figure as ``out/figures/<file>`` (PNG at ``dpi``), written atomically."""
    for fig in figures:
        with atomic_path(out / FIGURE_DIR / fig.file) as tmp:
            fig.figure.savefig(tmp, dpi=dpi, format="png")
