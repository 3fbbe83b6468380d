"""A field calibration: the staged solve (:mod:`calibrate.targets.field.solve`), its
assessments (self-check, per-camera results), the record, calibration.yaml and the summary."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from calibrate.assess.cameras import CameraResult
from calibrate.assess.uncertainty import OffsetWarning, covariance_deg2
from calibrate.output.summary import joint_and_alone_lines
from calibrate.results import utc_now, write_results
from calibrate.targets.field.cameras import field_camera_results
from calibrate.targets.field.problem import PLACE_NAMES
from calibrate.targets.field.selfcheck import FieldSelfCheck, field_self_check
from calibrate.targets.field.session import FieldSession
from calibrate.targets.field.solve import FieldFit, FieldSettings, solve_field
from robot_description.offsets import offsets_mapping
from robot_description.plumbing.values import yaml_number


@dataclass(frozen=True, kw_only=True)
class FieldRun(FieldFit):
    """A field calibration: the fit and its assessments (computed before anything is
    written): ``selfcheck`` (robust vs linear vs held-out fit) and ``cameras`` (per
    camera its numbers and its fit alone; empty for one camera)."""

    selfcheck: FieldSelfCheck
    cameras: list[CameraResult] = field(default_factory=list)
    #: when the calibration ran (UTC, ISO 8601; ``ipmcal compare`` orders by it)
    calibrated_at: str = field(default_factory=utc_now)

    def to_mapping(self, dataset_path: str | None = None) -> dict[str, Any]:
        """calibration.yaml: the offsets file keys, then the field results."""
        se = self.standard_errors
        nominal = self.session.dataset.placement
        extra: dict[str, Any] = {
            # what `ipmcal compare` needs, as the carpet's calibration.yaml has it (a held
            # offset was not estimated: no uncertainty from this data)
            "standard_errors_deg": {
                n: yaml_number(math.degrees(se[n])) if n in se else 0.0
                for n in self.offsets
            },
            # the offsets' covariance (not the placement's), for compare's joint test
            "covariance_deg2": covariance_deg2(
                self.problem.offsets, self.uncertainty.covariance, set(self.offsets)
            ),
            "robot": self.bound.robot.tree.name,
            "calibrated_at": self.calibrated_at,
            "target": "field",
            "field": self.session.field.name,
            "estimated": list(self.problem.offsets),
            "fixed_offsets_deg": {k: math.degrees(v) for k, v in self.fixed.items()},
            "standard_errors": {
                n: (math.degrees(v) if n not in ("place_x", "place_y") else v)
                for n, v in se.items()
            },
            "standard_errors_units": "deg; place_x, place_y in m",
            "placement_nominal": {
                "x": nominal.x,
                "y": nominal.y,
                "yaw_deg": math.degrees(nominal.yaw),
            },
            "placement_estimated": {
                "x": self.placement[0],
                "y": self.placement[1],
                "yaw_deg": math.degrees(self.placement[2]),
            },
            "placement_error": {
                "place_x": self.values.get("place_x", 0.0),
                "place_y": self.values.get("place_y", 0.0),
                "place_yaw_deg": math.degrees(self.values.get("place_yaw", 0.0)),
            },
            "line_points_total": len(self.session.points),
            "line_points_used": self.problem.n_detections,
            "rms_before_m": self.before["rms_m"],
            "rms_m": self.after["rms_m"],
            "median_distance_m": self.after["median_error_m"],
            "loss": self.loss,
            "loss_scale_m": self.f_scale,
            "stages": self.stages,
            "seconds": self.seconds,
            "observability_warnings": [w.message for w in self.uncertainty.warnings],
            "notes": list(self.notes),
            "time_offset_s": self.time_offset_s,
            "time_offset_estimated": False,
            "plausible": not self.implausible,
            "self_check": self.selfcheck.to_mapping(),
            "robot_config": self.bound.robot.config.to_mapping(),
        }
        if self.cameras:  # several cameras: each camera's numbers and its fit alone
            extra["cameras"] = {r.name: r.to_mapping() for r in self.cameras}
        if dataset_path is not None:
            extra["dataset"] = dataset_path
        return _plain(offsets_mapping(self.offsets, **extra))




def _plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as plain Python (for YAML and JSON)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def calibrate_field(session: FieldSession, settings: FieldSettings | None = None) -> FieldRun:
    """Calibrate the offsets (and the placement) on a field session: the staged solve
    (:func:`calibrate.targets.field.solve.solve_field`; ``settings``: how), then the
    self-check and the per-camera results."""
    fit = solve_field(session, settings)
    fields = {f: getattr(fit, f) for f in fit.__dataclass_fields__}
    return FieldRun(
        **fields, selfcheck=field_self_check(fit), cameras=field_camera_results(fit)
    )


def advice(warning: OffsetWarning) -> str:
    """The advice of an observability warning, for a pair with a placement parameter
    the field's (the carpet's advice is about neck poses)."""
    if any(n.startswith("place_") for n in warning.offsets):
        return (
            "hold the offset at a carpet calibration's value (--fix-offsets FILE) or do not "
            "estimate the placement parameter (--placement xy / none)"
        )
    return warning.advice


def summary_table(
    run: FieldRun, truth: dict[str, float] | None = None, placement_truth: tuple | None = None
) -> str:
    """The field run's numbers as plain text (``truth`` [rad]; ``placement_truth``
    (dx, dy [m], dyaw [rad]) of the placement error, for simulations)."""
    p, se = run.problem, run.standard_errors
    w = max(14, 2 + max(len(n) for n in (*p.offsets, *run.fixed)))  # bottom/camera_pitch
    lines = [
        f"field {run.session.field.name}: {p.n_detections} line points used of "
        f"{len(run.session.points)} ({run.seconds:.1f} s, {len(run.stages)} stages)",
        f"distance to the nearest line: median {100 * run.before['median_error_m']:.2f} cm "
        f"before, {100 * run.after['median_error_m']:.2f} cm after (RMS "
        f"{100 * run.after['rms_m']:.2f} cm)",
        "",
        f"{'parameter':<{w}}{'found':>12}{'s.e.':>10}"
        + (f"{'true':>12}{'error':>10}" if truth else ""),
    ]
    true_values = dict(truth or {})
    if placement_truth is not None:
        true_values.update(zip(PLACE_NAMES, placement_truth, strict=True))
    for name in p.offsets:
        value, s = run.values[name], se[name]
        metric = name in ("place_x", "place_y")
        shown = (lambda v: f"{100 * v:.2f} cm") if metric else (lambda v: f"{math.degrees(v):.4f}")
        row = f"{name:<{w}}{shown(value):>12}{shown(s):>10}"
        if truth is not None and name in true_values:
            row += f"{shown(true_values[name]):>12}{shown(value - true_values[name]):>10}"
        lines.append(row)
    for name, value in run.fixed.items():
        lines.append(f"{name:<{w}}{math.degrees(value):>12.4f}  (held, not estimated)")
    px, py, pyaw = run.placement
    lines.append(f"placement: x {px:.3f} m, y {py:.3f} m, yaw {math.degrees(pyaw):.2f} deg")
    lines += [n for n in run.bound.robot.config.notes if n.startswith("offsets: ")]
    k = len(p.robot_offsets)  # several cameras: each camera's share and its fit alone
    lines += joint_and_alone_lines(
        run.cameras, p.robot_offsets, run.x[:k], run.uncertainty.standard_errors[:k],
        ("median_error_m", "median distance"),
    )  # fmt: skip
    lines += [n if n.startswith("WARNING: ") else f"NOTE: {n}" for n in run.notes]
    lines += [f"WARNING: {w.message}; {advice(w)}" for w in run.uncertainty.warnings]
    lines += ["", run.selfcheck.message]  # does the fit agree with itself
    if run.implausible:
        lines.append(
            f"IMPLAUSIBLE: {', '.join(run.implausible)} beyond {run.plausibility_limit_deg:g} deg"
        )
    return "\n".join(lines)


def write_field_results(
    run: FieldRun,
    out_dir: str | Path,
    *,
    dataset_path: str | None = None,
    accept_implausible: bool = False,
    shown_dir: str | Path | None = None,
) -> dict[str, Path]:
    """calibration.yaml (offsets file + field results) and calibrated.urdf (when plausible):
    :func:`calibrate.pipeline.write_results`, whose rules (the stale URDF removed first, the
    implausible refusal after calibration.yaml, ``shown_dir`` named in it) a field run
    follows as a carpet run."""
    return write_results(
        run,  # type: ignore[arg-type]  # a FieldRun has what write_results reads
        out_dir,
        accept_implausible=accept_implausible,
        dataset_path=dataset_path,
        shown_dir=shown_dir,
    )
