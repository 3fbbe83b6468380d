"""Per-camera results of a joint calibration of several cameras.

One solve fits every camera at once (shared torso and joint offsets, each
camera's own mount offsets). Per camera this module gives:

- its numbers at the joint solution: frames, detections used of the
  camera's (the outlier rule groups detections by camera and marker, so the
  camera's inliers are the joint problem's), ``J``, RMS and mean error
  before (x = 0) and after;
- the same calibration from that camera alone ("alone"): the shared offsets
  and its own mount offsets, on its own inliers, with the joint fit's loss
  and a scale from its own residuals, and their standard errors (computed
  as the joint fit's are reported: calibrate/assess/uncertainty.py,
  ``reported_uncertainty``). Its mount offsets that its data
  alone cannot tell apart from the neck offsets (the observability rule of
  :mod:`calibrate.solve.offset_selection`: for a second camera on the same head,
  its mount pitch and yaw) are held at 0, as a one-camera calibration leaves
  them out; the neck offsets of that fit then carry them. Other cameras'
  mount offsets do not act on it.

The standard errors of the shared offsets in the joint fit are smaller than
those of either camera alone: more data constrains them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.assess.uncertainty import reported_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.solve.fit import PointFit
from calibrate.solve.offset_selection import select_offsets
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import STEP_TOLERANCE, solve
from robot_description.offsets import is_mount, split_camera
from robot_description.plumbing.values import yaml_number


@dataclass(frozen=True)
class CameraResult:
    """One camera's share of a joint calibration (angles [rad])."""

    name: str
    frames: int
    detections_total: int
    detections_used: int
    before: dict[str, float]
    after: dict[str, float]
    #: this camera's own offsets in the joint set (``<name>/camera_roll`` ...)
    mount_offsets: tuple[str, ...]
    #: the calibration of this camera alone (None when its data cannot support one)
    alone_offsets: tuple[str, ...] = ()
    alone_x: np.ndarray | None = None
    alone_standard_errors: np.ndarray | None = None
    #: why the alone fit left offsets out, or why there is none
    notes: tuple[str, ...] = ()

    def to_mapping(self) -> dict[str, Any]:
        """The camera's section of calibration.yaml (degrees, metres)."""
        alone = None
        if self.alone_x is not None and self.alone_standard_errors is not None:
            alone = {
                "offsets_deg": {
                    n: float(math.degrees(v))
                    for n, v in zip(self.alone_offsets, self.alone_x, strict=True)
                },
                "standard_errors_deg": {
                    n: yaml_number(math.degrees(v))
                    for n, v in zip(self.alone_offsets, self.alone_standard_errors, strict=True)
                },
            }
        return {
            "frames": self.frames,
            "detections_total": self.detections_total,
            "detections_used": self.detections_used,
            "J_before": self.before["J"],
            "J_after": self.after["J"],
            "rms_before_m": self.before["rms_m"],
            "rms_m": self.after["rms_m"],
            "mean_error_before_m": self.before["mean_error_m"],
            "mean_error_m": self.after["mean_error_m"],
            **(  # a field run's: the median distance to the lines
                {
                    "median_error_before_m": self.before["median_error_m"],
                    "median_error_m": self.after["median_error_m"],
                }
                if "median_error_m" in self.after
                else {}
            ),
            "mount_offsets": list(self.mount_offsets),
            "alone": alone,
            "notes": list(self.notes),
        }


def camera_results(run: PointFit) -> list[CameraResult]:
    """The per-camera results of ``run`` (empty when its data has one camera)."""
    problem = run.problem
    present = problem.cameras_present()
    if len(present) < 2:
        return []
    return [_camera_result(run, problem, index) for index in present]


def _camera_result(run: PointFit, problem: CalibrationProblem, index: int) -> CameraResult:
    name = problem.camera_names[index]
    x = run.result.x
    values = dict(zip(problem.offsets, x.tolist(), strict=True))
    view = problem.camera_view(index)
    frames = int(np.count_nonzero(problem.bound.camera_index == index))
    view_x = np.array([values[n] for n in view.offsets])
    mounts = tuple(n for n in problem.offsets if split_camera(n)[0] == name)
    base = {
        "name": name,
        "frames": frames,
        "detections_total": len(view.inlier),
        "detections_used": view.n_detections,
        "before": view.statistics(np.zeros(len(view.offsets))),
        "after": view.statistics(view_x),
        "mount_offsets": mounts,
    }
    # alone: the shared offsets and this camera's mounts (others do not act on it)
    others = {n: values[n] for n in view.offsets if is_mount(n) and split_camera(n)[0] != name}
    notes: list[str] = []
    # the fit alone on the detections the joint fit used (every one with a ground point
    # for the robust default), its statistics above on the outlier rule's inliers
    fitted = run.fitted
    fit_view = view if fitted is problem else fitted.camera_view(index)
    try:
        candidates = fit_view.holding(others)
        selection = select_offsets(candidates)
        left_out = {n: 0.0 for n in candidates.offsets if n not in selection.offsets}
        notes += [n for n in selection.notes if "left out" in n]
        alone = candidates.holding(left_out) if left_out else candidates
        start = np.array([values[n] for n in alone.offsets])
        fit = solve(
            alone, "lm", x0=start, loss=run.loss, xtol=STEP_TOLERANCE, warm_start=True
        )
        scale = fit.f_scale if fit.loss != "linear" else None
        # as the joint fit's are reported (selfcheck.run_uncertainty): comparable
        se = reported_uncertainty(alone, fit.x, loss=fit.loss, scale=scale).standard_errors
    except CalibrationError as error:  # too few detections of this camera alone
        return CameraResult(**base, notes=(*notes, f"no calibration of {name} alone: {error}"))
    return CameraResult(
        **base,
        alone_offsets=alone.offsets,
        alone_x=fit.x,
        alone_standard_errors=se,
        notes=tuple(notes),
    )
