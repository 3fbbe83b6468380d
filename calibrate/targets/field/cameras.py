"""Per-camera results of a field calibration of several cameras (dataset v2).

The carpet's :mod:`calibrate.assess.cameras` on the field problem. One staged
solve fits every camera at once (shared torso, joint and placement
parameters, each camera's own mount offsets). Per camera:

- its numbers at the joint solution: frames, line points used of the
  camera's, ``J``, RMS and mean distance to the lines before (x = 0) and after;
- the same calibration from that camera's line points alone ("alone"): the
  shared parameters and its own mount offsets (other cameras' mounts do not
  act on it), started at the joint solution, the points selected there, with
  the joint fit's loss and a scale from its own residuals, and standard errors
  computed as the joint fit's are (:func:`calibrate.assess.uncertainty.offset_uncertainty`).
  Its mount offsets that its data alone cannot tell apart from the shared
  ones (:func:`calibrate.solve.offset_selection.select_offsets`: a second camera on
  the same head, its mount pitch and yaw against the neck's) are held at 0,
  as a one-camera calibration leaves them out.
"""

from __future__ import annotations

import numpy as np

from calibrate.assess.cameras import CameraResult
from calibrate.assess.uncertainty import offset_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.solve.offset_selection import select_offsets
from calibrate.solve.solvers import STEP_TOLERANCE, solve
from calibrate.targets.field.problem import FieldProblem
from calibrate.targets.field.solve import GATE_M, WIDE_GATE_M, FieldFit
from robot_description.offsets import is_mount, split_camera


def field_camera_results(run: FieldFit) -> list[CameraResult]:
    """The per-camera results of ``run`` (empty when its points come from one camera)."""
    problem = run.problem
    camera_of_frame = problem.bound.camera_index
    present = sorted(set(camera_of_frame[problem.pose_index].tolist()))
    if len(present) < 2:
        return []
    return [_camera_result(run, int(index)) for index in present]


def _camera_result(run: FieldFit, index: int) -> CameraResult:
    problem = run.problem
    name = problem.bound.robot.camera_names[index]
    rows = np.flatnonzero(problem.bound.camera_index == index)
    view = problem.frame_subset(rows)  # the same points of these frames (same gate and x)
    mounts = tuple(n for n in problem.offsets if split_camera(n)[0] == name)
    base = {
        "name": name,
        "frames": int(len(np.unique(view.pose_index))),
        "detections_total": int(np.isin(problem.base.pose_index_all, rows).sum()),
        "detections_used": view.n_detections,
        "before": view.statistics(np.zeros(len(view.offsets))),
        "after": view.statistics(run.x),
        "mount_offsets": mounts,
    }
    values = run.values
    others = {
        n: run.offsets[n]
        for n in problem.robot_offsets
        if is_mount(n) and split_camera(n)[0] != name
    }
    notes: list[str] = []

    def alone_problem(held: dict[str, float]) -> FieldProblem:
        built = FieldProblem(
            problem.bound, run.session, placement=problem.placement_names,
            fixed={**run.fixed, **others, **held}, gate=WIDE_GATE_M,
        )  # fmt: skip
        start = built.parameters(values, _placement(values))
        return built.with_outliers_at(start, gate=GATE_M).frame_subset(rows)

    try:
        candidates = alone_problem({})
        selection = select_offsets(candidates)
        left_out = {n: 0.0 for n in candidates.robot_offsets if n not in selection.offsets}
        notes += [n for n in selection.notes if "left out" in n]
        alone = alone_problem(left_out) if left_out else candidates
        start = alone.parameters(values, _placement(values))
        fit = solve(alone, "lm", x0=start, loss=run.loss, xtol=STEP_TOLERANCE, warm_start=True)
        scale = fit.f_scale if fit.loss != "linear" else None
        uncertainty = offset_uncertainty(alone, fit.x, loss=fit.loss, scale=scale)
    except CalibrationError as error:  # too few points of this camera alone
        return CameraResult(**base, notes=(*notes, f"no calibration of {name} alone: {error}"))
    k = len(alone.robot_offsets)  # the robot's offsets [rad] (its placement fit: not shown)
    return CameraResult(
        **base,
        alone_offsets=alone.robot_offsets,
        alone_x=fit.x[:k],
        alone_standard_errors=uncertainty.standard_errors[:k],
        notes=tuple(notes),
    )


def _placement(values: dict[str, float]) -> tuple[float, float, float]:
    return (values.get("place_x", 0.0), values.get("place_y", 0.0), values.get("place_yaw", 0.0))
