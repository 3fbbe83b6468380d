"""The plain-text summary of a calibration, as ``ipmcal calibrate`` prints it."""

from __future__ import annotations

import math

import numpy as np

from calibrate.assess.cameras import CameraResult
from calibrate.results import PLAUSIBILITY_M, CalibrationRun
from calibrate.solve.solvers import SolverResult
from robot_description.offsets import is_length

#: Width of the offset-name column.
NAME_WIDTH = 22


def table_value(name: str, value: float) -> float:
    """An offset (code units) as the tables show it: degrees, or millimetres for a length."""
    return 1000.0 * value if is_length(name) else math.degrees(value)


def offset_labels(names: tuple[str, ...] | list[str]) -> tuple[dict[str, str], int, str]:
    """The name column of an offsets table: {name: label}, its width, and the unit of the
    value headings. With angles only the labels are the names and the headings say
    ``[deg]``; with camera position offsets each label carries its unit (``camera_x
    [mm]``, ``torso_roll [deg]``) and the headings none."""
    if not any(is_length(n) for n in names):
        return {n: n for n in names}, NAME_WIDTH, " [deg]"
    labels = {n: f"{n} [{'mm' if is_length(n) else 'deg'}]" for n in names}
    return labels, max(NAME_WIDTH, max(len(t) for t in labels.values()) + 2), ""


def _loss_text(result: SolverResult, residual_kind: str) -> str:
    if result.loss == "linear" or result.f_scale is None:
        text = "least squares"
    else:
        scale = f"{result.f_scale:.3g} px"
        if residual_kind == "ground":
            scale = f"{100 * result.f_scale:.3g} cm"
        origin = "from the residuals" if result.scale_from_data else "given"
        text = f"{result.loss} loss, scale {scale} ({origin})"
    text += f", {residual_kind} residuals"
    if result.global_stage is not None:
        stage = result.global_stage
        text += f"; global stage: {len(stage.starts)} start(s) on {stage.frames} frames"
    return text


def summary_table(run: CalibrationRun, truth: dict[str, float] | None = None) -> str:
    """The paper's numbers and the offsets, as a plain-text table."""
    b, a, r = run.before, run.after, run.result
    p = run.problem
    lines = [
        f"method {r.method}: {r.iterations} iterations, {r.evaluations} evaluations, {r.seconds:.2f} s",
        f"estimator {run.estimator}: {_loss_text(r, p.residual_kind)}",
        *([run.residual_check.message] if run.residual_check is not None else []),
        f"detections: {run.detections_text}",
        *run.bound.notes,  # counted skips of the input (imu.csv samples, joint readings)
        "",
        f"{'':<22}{'before':>12}{'after':>12}",
        f"{'J [m^2]':<22}{b['J']:>12.3f}{a['J']:>12.3f}   ({run.reduction_percent:.2f} % reduction)",
        f"{'J / detection [m^2]':<22}{b['J_per_detection']:>12.6f}{a['J_per_detection']:>12.6f}",
        f"{'RMS error [cm]':<22}{100 * b['rms_m']:>12.2f}{100 * a['rms_m']:>12.2f}",
        f"{'mean error [cm]':<22}{100 * b['mean_error_m']:>12.2f}{100 * a['mean_error_m']:>12.2f}",
        "",
        *offset_rows(run, truth),
        *intrinsics_lines(run),
    ]
    if run.implausible:
        lengths = any(is_length(n) for n in run.implausible)
        lines.append(
            f"IMPLAUSIBLE: {', '.join(run.implausible)} beyond {run.plausibility_limit_deg:g} deg"
            + (f" ({1000 * PLAUSIBILITY_M:g} mm for a camera position)" if lengths else "")
        )
    if run.time_offset is not None:  # the camera's latency (calibrate/solve/latency.py)
        lines.append(run.time_offset.message)
        warning = run.time_offset.direction_message()
        if warning:
            lines.append(warning)
    if run.readout is not None:  # the rolling shutter (calibrate/assess/readout_choice.py)
        lines.append(run.readout.message)
    # the offset set chosen on this data (a robot without a neck): what was left out, and why
    lines += [note for note in run.bound.robot.config.notes if note.startswith("offsets: ")]
    if run.model_choice is not None:  # the candidates beyond the offset set, decided on the data
        lines += run.model_choice.lines()
    # how sure, and does the fit agree with itself (calibrate/assess/selfcheck.py)
    lines += ["", run.selfcheck.uncertainty.frames_needed().message, run.selfcheck.message]
    lines += camera_table(run.cameras, run)
    return "\n".join(lines)


def offset_rows(run: CalibrationRun, truth: dict[str, float] | None = None) -> list[str]:
    """The offsets table: each offset found (and true, and the error, with a truth) in
    degrees, camera position offsets in millimetres."""
    labels, width, unit = offset_labels(list(run.offsets))
    lines = [
        f"{'offset':<{width}}{'found' + unit:>12}"
        + (f"{'true' + unit:>12}{'error':>10}" if truth else "")
    ]
    for name, value in run.offsets.items():
        row = f"{labels[name]:<{width}}{table_value(name, value):>12.4f}"
        if truth and name in truth:
            row += f"{table_value(name, truth[name]):>12.4f}{table_value(name, value - truth[name]):>+10.4f}"
        if name in run.fixed:
            row += "   (fixed)"
        lines.append(row)
    return lines


def intrinsics_lines(run: CalibrationRun) -> list[str]:
    """The refined intrinsics, one line per camera: each refined parameter with its
    standard error (``run.intrinsics``; none refined: no lines)."""
    lines = []
    for camera in run.intrinsics:
        model = camera.model
        values = {
            "fx": model.fx, "fy": model.fy, "cx": model.cx, "cy": model.cy,
            **({"k1": float(model.distortion[0]), "k2": float(model.distortion[1])}
               if model.distortion.size >= 2 else {}),
        }  # fmt: skip
        parts = []
        for kind, se in camera.standard_errors.items():
            unit = " px" if kind in ("fx", "fy", "cx", "cy") else ""
            parts.append(f"{kind} {values[kind]:.6g} +- {se:.2g}{unit}")
        lines.append(f"refined intrinsics of {camera.name}: {', '.join(parts)}")
    return lines


def camera_table(results: list[CameraResult], run: CalibrationRun) -> list[str]:
    """Plain-text lines: per camera its numbers, and the joint vs alone offsets."""
    if not results:
        return []
    return joint_and_alone_lines(
        results, run.problem.offsets, run.result.x, run.selfcheck.uncertainty.standard_errors
    )


def joint_and_alone_lines(
    results: list[CameraResult],
    offsets: tuple[str, ...],
    x: np.ndarray,
    se: np.ndarray,
    statistic: tuple[str, str] = ("rms_m", "RMS"),
) -> list[str]:
    """:func:`camera_table`'s lines for the joint solution ``x`` (K,) [rad, m] of ``offsets``
    with standard errors ``se`` (K,) [rad, m] (a field run: calibrate/targets/field/cameras.py);
    ``statistic``: the before/after key of the results shown, and its heading."""
    if not results:
        return []
    joint = dict(zip(offsets, np.asarray(x).tolist(), strict=True))
    joint_se = dict(zip(offsets, np.asarray(se).tolist(), strict=True))
    key, label = statistic
    lines = ["", "per camera (at the joint solution; 'alone': that camera's data only)"]
    before, after = f"{label} before [cm]", f"{label} after [cm]"
    lines.append(
        f"{'camera':<10}{'frames':>8}{'used':>8}{before:>{len(before) + 2}}{after:>{len(after) + 2}}"
    )
    for r in results:
        lines.append(
            f"{r.name:<10}{r.frames:>8}{r.detections_used:>8}"
            f"{100 * r.before[key]:>{len(before) + 2}.2f}{100 * r.after[key]:>{len(after) + 2}.2f}"
        )
    labels, width, unit = offset_labels(offsets)
    lines += [
        "",
        f"{'offset':<{width}}{'joint' + unit:>12}{'s.e.':>8}"
        + "".join(f"{r.name + ' alone':>16}{'s.e.':>8}" for r in results),
    ]
    for name in offsets:
        row = (
            f"{labels[name]:<{width}}{table_value(name, joint[name]):>12.4f}"
            f"{table_value(name, joint_se[name]):>8.4f}"
        )
        for r in results:
            if r.alone_x is not None and name in r.alone_offsets:
                i = r.alone_offsets.index(name)
                row += (
                    f"{table_value(name, r.alone_x[i]):>16.4f}"
                    f"{table_value(name, r.alone_standard_errors[i]):>8.4f}"  # type: ignore[index]
                )
            else:
                row += f"{'-':>16}{'':>8}"
        lines.append(row)
    for r in results:
        lines += [f"{r.name}: {note}" for note in r.notes]
    return lines
