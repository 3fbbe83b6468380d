"""A field calibration's staged ICP-like solve: field session -> :class:`FieldFit`.

The solve (:func:`calibrate_field`) uses the carpet's solvers on the
:class:`~calibrate.targets.field.problem.FieldProblem`, in stages that free the
parameters from the most to the least constrained, each from the previous
solution: a field's lines repeat (goal area and penalty area lines are
parallel, a metre apart), so from x = 0, with the paper's 7 deg of torso roll,
a free yaw or placement lands on the wrong line:

1. the torso's roll and pitch offsets (they tilt every ray);
2. every offset but the yaw-like ones;
3. every estimated offset;
4. with the placement (``place_x``, ``place_y`` and, where it can be told
   apart, ``place_yaw``).

Stages 1-3 run on the global stage's subsample of frames with a wide gate
(points within ``WIDE_GATE_M`` of a line); stage 4 on every frame. After
stage 4 the points are selected again at the solution (``GATE_M``) and it is
solved again until the selection no longer changes (the outer ICP loop; the
association to the nearest line is redone at every evaluation inside). Robust
loss (``auto``: Cauchy, scale from the residuals) throughout, as for the carpet.

**Placement yaw and the robot's yaw offset.** ``place_yaw`` turns the whole
robot about the vertical through its feet; ``neck_yaw`` (``camera_yaw`` on a
robot without a neck) turns the camera about the neck's axis, the torso's z.
While the torso stands upright the two differ only by a shift (absorbed by
place_x, place_y): the lines see only their sum (correlation -0.999). A torso
that bows and leans during the session (the lean protocol, docs/field.md)
tilts the neck's axis away from the vertical and tells them apart.
``placement='auto'`` estimates ``place_yaw`` when no estimated offset is
degenerate with it (the design correlation at the start of the last stage,
:data:`calibrate.solve.problem.PAIR_CORRELATION_LIMIT`): on a leaning session;
on a standing one the placement's yaw is taken as given, its error goes into
the yaw offset, and the summary says so. Holding the yaw offset at a carpet
calibration's value (``fixed``) also lets ``place_yaw`` be estimated.

The first stage starts from the best point of a coarse grid over its (torso)
offsets (:func:`grid_start`): from zero a leaning session's first stage could
settle where the points sit on the wrong lines.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from calibrate.assess.uncertainty import Uncertainty, offset_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.results import DEFAULT_PLAUSIBILITY_DEG
from calibrate.session.binding import BoundDataset, bind, robot_for_dataset
from calibrate.solve.offset_selection import (
    OffsetSelection,
    choose_with,
    with_held,
    without_absent_cameras,
)
from calibrate.solve.problem import PAIR_CORRELATION_LIMIT
from calibrate.solve.solvers import (
    GLOBAL_FRAMES,
    STEP_TOLERANCE,
    SolverResult,
    resolve_loss,
    solve,
)
from calibrate.targets.field.problem import PLACE_NAMES, PLACE_UNITS, FieldProblem
from calibrate.targets.field.session import FieldSession
from robot_description.model import RobotModel

log = logging.getLogger(__name__)

#: Points within this of a line at the start of stages 1-3 are used [m].
WIDE_GATE_M = 1.0
#: ... and within this at the solution of stage 4 and after [m].
GATE_M = 0.25
#: The first stage's start grid (:func:`grid_start`): +-this [deg], in these steps [deg],
#: on every this-th frame of the stage's.
GRID_DEG, GRID_STEP_DEG, GRID_FRAME_STEP = 12.0, 3.0, 4
#: At most this many outer (re-selection) iterations.
MAX_OUTER = 5
PLACEMENT_CHOICES = ("auto", "xy", "xyz", "none")
#: A placement error beyond these is refused [m, deg]: the lines then fit another
#: place as well (and place_x, place_y wrap at +-pi decimetres in the solvers).
PLACE_LIMIT_M, PLACE_YAW_LIMIT_DEG = 0.25, 15.0


@dataclass(frozen=True)
class FieldFit:
    """A solved field calibration, before it is assessed.

    ``values``: every estimated parameter in SI units (offsets [rad], place_x /
    place_y [m], place_yaw [rad]); ``offsets``: the robot's whole offset set
    [rad] (fixed ones at their values); ``placement``: the estimated feet
    centre (x, y [m], yaw [rad]) in the field frame; ``notes``: what the user
    must know (a parameter not estimated, and why).
    """

    session: FieldSession
    bound: BoundDataset
    problem: FieldProblem
    x: np.ndarray
    values: dict[str, float]
    offsets: dict[str, float]
    fixed: dict[str, float]
    placement: tuple[float, float, float]
    before: dict[str, float]
    after: dict[str, float]
    uncertainty: Uncertainty
    loss: str
    f_scale: float | None
    stages: list[dict[str, Any]]
    seconds: float
    notes: tuple[str, ...] = field(default_factory=tuple)
    plausibility_limit_deg: float = DEFAULT_PLAUSIBILITY_DEG
    #: the camera's time offset the joints and IMU were taken at [s] (held, not estimated)
    time_offset_s: float = 0.0

    @property
    def standard_errors(self) -> dict[str, float]:
        """{name: s.e.} in SI units (as ``values``)."""
        se = self.uncertainty.standard_errors
        return {
            n: float(s) * PLACE_UNITS.get(n, 1.0)
            for n, s in zip(self.problem.offsets, se, strict=True)
        }

    @property
    def implausible(self) -> dict[str, float]:
        return {
            n: math.degrees(v)
            for n, v in self.offsets.items()
            if abs(math.degrees(v)) > self.plausibility_limit_deg
        }


def _yaw_degenerate(problem: FieldProblem, x: np.ndarray) -> list[str]:
    """Estimated offsets that cannot be told apart from place_yaw at x: design
    correlation (of (J^T J)^-1, as :mod:`calibrate.assess.uncertainty` reports it) at or
    beyond :data:`calibrate.solve.problem.PAIR_CORRELATION_LIMIT`."""
    if "place_yaw" not in problem.offsets:
        return []
    jac = problem.jacobian(x)
    norms = np.linalg.norm(jac, axis=0)
    unit = jac / np.where(norms > 0, norms, 1.0)
    covariance = np.linalg.pinv(unit.T @ unit)
    d = np.sqrt(np.clip(np.diag(covariance), 1e-300, None))
    correlation = covariance / np.outer(d, d)
    yaw = problem.offsets.index("place_yaw")
    return [
        n
        for i, n in enumerate(problem.robot_offsets)
        if abs(float(correlation[i, yaw])) >= PAIR_CORRELATION_LIMIT
    ]


def grid_start(problem: FieldProblem) -> np.ndarray:
    """The first stage's start: the best point of a grid over its (one or two) parameters.

    The torso's roll and pitch offsets tilt every ray, and the lines repeat:
    from zero, a few degrees from the truth, the first stage can settle on a
    plateau where the points sit on the wrong lines (a torso that leans during
    the session, docs/field.md, made it do so on some seeds). The grid
    (+-:data:`GRID_DEG` in steps of :data:`GRID_STEP_DEG`; ``problem``: the stage's
    on every :data:`GRID_FRAME_STEP`-th of its frames) is scored by the median
    distance of the points to their nearest line, which is small only near the
    right lines; LM then starts from its best point. (K,) x [rad].
    """
    grid = np.radians(np.arange(-GRID_DEG, GRID_DEG + 1e-9, GRID_STEP_DEG))
    axes = [grid] * len(problem.offsets)
    candidates = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(axes), -1).T
    scores = [float(np.median(problem.distances(x))) for x in candidates]
    return candidates[int(np.argmin(scores))]


def _placement_names(choice: str) -> tuple[str, ...]:
    return {"auto": PLACE_NAMES, "xyz": PLACE_NAMES, "xy": PLACE_NAMES[:2], "none": ()}[choice]


def model_for_session(
    session: FieldSession,
    offsets: tuple[str, ...] | None = None,
    robot: str | Path | None = None,
    config: str | Path | None = None,
    placement: str = "auto",
    time_offset: float = 0.0,
) -> tuple[RobotModel, OffsetSelection | None]:
    """The robot model of a field session with its offset set decided.

    An explicit ``offsets`` or a config with a fixed set is used as it is; the
    default set of a robot with several cameras loses the mount offsets of
    cameras without frames; a candidate set (``offsets: auto``) is chosen on the
    session by :func:`choose_on_session`.
    """
    model = robot_for_dataset(session.dataset, offsets, robot, config)
    if offsets is not None:
        return model, None
    model = without_absent_cameras(model, session.dataset)
    if not model.config.offsets_auto:
        return model, None
    return choose_on_session(session, model, placement, time_offset)


def choose_on_session(
    session: FieldSession, model: RobotModel, placement: str = "auto", time_offset: float = 0.0
) -> tuple[RobotModel, OffsetSelection]:
    """``model`` with its candidate offsets (``offsets: auto``, a robot without a neck)
    pruned on this field session: the carpet's rule
    (:func:`calibrate.solve.offset_selection.select_offsets`) on the field problem's
    Jacobian at x = 0 (points within ``WIDE_GATE_M`` of a line), with the placement
    parameters the solve estimates for sure beside the candidates: place_x,
    place_y, and place_yaw only with ``placement='xyz'`` (in ``auto`` the solve
    decides place_yaw later, against the chosen offsets)."""
    names = PLACE_NAMES if placement == "xyz" else _placement_names(placement)[:2]
    candidates = FieldProblem(
        bind(session.dataset, model, time_offset), session, placement=names, gate=WIDE_GATE_M
    )
    model, selection = choose_with(candidates, model)
    for note in selection.notes:
        log.info("offsets: %s", note)
    return model, selection


def _left_out_notes(selection: OffsetSelection | None, fixed: dict[str, float]) -> list[str]:
    """A note per candidate offset this session's choice left out (and not held): its
    true value goes into the offsets it cannot be told apart from, and so into the
    robot's ground mapping (a torso pitch carrying a camera pitch also moves the
    camera by its height times the angle, which place_x takes on the field)."""
    if selection is None:
        return []
    return [
        f"{name} not estimated ({reason}): a true {name} goes into the offsets kept and "
        "the placement, and the robot-frame ground mapping is then off (docs/field.md, 'Any "
        f"humanoid'); hold {name} at a carpet calibration's value (--fix-from FILE --fix "
        f"{name}) to calibrate the rest on the field"
        for name, reason in selection.left_out.items()
        if name not in fixed
    ]


@dataclass(frozen=True)
class FieldSettings:
    """How a field session is calibrated (every field optional).

    ``offsets``: the offset set (default: the robot config's; ``offsets: auto``
    robots choose it on the session); ``robot`` / ``config``: the robot (default:
    the dataset's); ``placement``: ``auto`` (x, y, and yaw where it can be told
    apart from the offsets), ``xyz``, ``xy`` or ``none``; ``fixed``: offsets held
    at values [rad]; ``loss``: the robust loss (default ``auto``);
    ``time_offset`` [s]: the camera's time offset, held (joints and IMU at each
    image's stamp + it; a carpet calibration's ``time_offset_s``): the field does
    not estimate it.
    """

    offsets: tuple[str, ...] | None = None
    robot: str | Path | None = None
    config: str | Path | None = None
    placement: str = "auto"
    fixed: dict[str, float] | None = None
    loss: str | None = None
    plausibility_limit_deg: float = DEFAULT_PLAUSIBILITY_DEG
    time_offset: float = 0.0


def solve_field(session: FieldSession, settings: FieldSettings | None = None) -> FieldFit:
    """The staged solve of a field session (the module doc): the stages from the most to
    the least constrained parameters on a subsample, then the placement and the outer
    re-selection loop on every frame."""
    settings = FieldSettings() if settings is None else settings
    if settings.placement not in PLACEMENT_CHOICES:
        raise CalibrationError(
            f"placement must be one of {', '.join(PLACEMENT_CHOICES)}, got {settings.placement!r}"
        )
    begin = time.perf_counter()
    loss = resolve_loss("auto" if settings.loss is None else settings.loss)
    model, selection = model_for_session(
        session, settings.offsets, settings.robot, settings.config, settings.placement,
        settings.time_offset,
    )  # fmt: skip
    fixed = dict(settings.fixed or {})
    notes: list[str] = _left_out_notes(selection, fixed)
    model = with_held(model, fixed)
    bound = bind(session.dataset, model, settings.time_offset)
    values, stages = _first_stages(session, bound, model, fixed, loss)
    if session.dataset.joint_stream is not None:
        notes.append(_time_offset_note(settings.time_offset))
    problem, x = _last_stage_problem(session, bound, fixed, values, settings.placement, notes)
    problem, x, result = _outer_loop(problem, x, loss, stages)
    result_values = problem.values(x)
    _check_placement(result_values)
    x_r, place = problem.split(x)
    robot_offsets = dict(zip(model.offsets, (float(v) for v in x_r), strict=True))
    nominal = session.dataset.placement
    # place_yaw turns about the nominal feet centre; the shift adds
    estimated_placement = (nominal.x + place[0], nominal.y + place[1], nominal.yaw + place[2])
    after = problem.statistics(x)
    if after["median_error_m"] > session.field.line_width / 4:
        notes.append(_off_the_lines_note(after, session.field.line_width))
        log.warning("%s", notes[-1])
    uncertainty = offset_uncertainty(problem, x, loss=loss, scale=result.f_scale)
    for warning in uncertainty.warnings:
        log.warning("%s", warning.message)
    zero = problem.parameters({}, (0.0, 0.0, 0.0))
    return FieldFit(
        session=session,
        bound=bound,
        problem=problem,
        x=x,
        values=result_values,
        offsets=robot_offsets,
        fixed=fixed,
        placement=estimated_placement,
        before=problem.statistics(zero),
        after=after,
        uncertainty=uncertainty,
        loss=loss,
        f_scale=result.f_scale,
        stages=stages,
        seconds=time.perf_counter() - begin,
        notes=tuple(notes),
        plausibility_limit_deg=settings.plausibility_limit_deg,
        time_offset_s=float(settings.time_offset),
    )


def _first_stages(
    session: FieldSession,
    bound: BoundDataset,
    model: RobotModel,
    fixed: dict[str, float],
    loss: str,
) -> tuple[dict[str, float], list[dict[str, Any]]]:
    """Stages 1-3 on the global stage's subsample of frames with the wide gate: the torso's
    roll and pitch (from the grid's best point), every offset but the yaw-like ones,
    every estimated offset; each from the previous solution. The values found [rad]
    and the stages' records."""
    estimated = [n for n in model.offsets if n not in fixed]
    values: dict[str, float] = {}
    stages: list[dict[str, Any]] = []
    full = FieldProblem(bound, session, placement=(), fixed=fixed, gate=WIDE_GATE_M)
    rows = np.unique(full.pose_index_all)
    if len(rows) > GLOBAL_FRAMES:
        rows = rows[np.round(np.linspace(0, len(rows) - 1, GLOBAL_FRAMES)).astype(int)]
    torso = [n for n in estimated if n.startswith("torso_") and not n.endswith("_yaw")]
    untwisted = [n for n in estimated if not n.endswith("_yaw")]
    done: list[list[str]] = []
    for names in (torso, untwisted, estimated):
        if not names or names in done:
            continue
        done.append(names)
        held = {n: values.get(n, fixed.get(n, 0.0)) for n in model.offsets if n not in names}
        problem = FieldProblem(bound, session, placement=(), fixed=held, gate=WIDE_GATE_M)
        x0 = problem.parameters(values, (0.0, 0.0, 0.0))
        problem = problem.with_outliers_at(x0)
        if not done[:-1] and len(names) <= 2:
            x0 = grid_start(problem.frame_subset(rows[::GRID_FRAME_STEP]))
        problem = problem.frame_subset(rows)
        result = solve(problem, "lm", x0=x0, loss=loss, xtol=1e-4, max_evaluations=400)
        values.update(problem.values(result.x))
        stages.append(
            {"parameters": list(names), "frames": len(rows), "iterations": result.iterations}
        )
    return values, stages


def _time_offset_note(time_offset: float) -> str:
    # the carpet estimates it from the sweep; the field's lines are not yet used for it
    return (
        f"the camera's time offset is not estimated on the field: joints and IMU are taken "
        f"at each image's stamp {time_offset * 1000:+.1f} ms (--time-offset; a carpet "
        "calibration's time_offset_s). A latency left out goes into the neck offsets"
    )


def _last_stage_problem(
    session: FieldSession,
    bound: BoundDataset,
    fixed: dict[str, float],
    values: dict[str, float],
    placement: str,
    notes: list[str],
) -> tuple[FieldProblem, np.ndarray]:
    """Stage 4's problem (every frame, the narrow gate, the placement) and its start; with
    ``placement='auto'`` place_yaw only where no offset is degenerate with it (a note
    says why otherwise)."""
    names = _placement_names(placement)
    problem = FieldProblem(bound, session, placement=names, fixed=fixed, gate=GATE_M)
    x = problem.parameters(values, (0.0, 0.0, 0.0))
    if placement == "auto":
        degenerate = _yaw_degenerate(problem, x)
        if degenerate:
            notes.append(_place_yaw_note(degenerate))
            problem = FieldProblem(bound, session, placement=PLACE_NAMES[:2], fixed=fixed, gate=GATE_M)
            x = problem.parameters(values, (0.0, 0.0, 0.0))
    return problem.with_outliers_at(x), x


def _place_yaw_note(degenerate: list[str]) -> str:
    return (
        f"place_yaw not estimated: on the field it cannot be told apart from "
        f"{', '.join(degenerate)} (only their sum is seen); the placement's yaw is taken "
        f"as given and its error goes into {', '.join(degenerate)} (1 deg of placement "
        f"yaw = 1 deg of {degenerate[0]}). The robot stood still: record with the lean "
        "protocol (the torso bows and leans at the hips while the neck sweeps, "
        "docs/field.md), or hold "
        f"{degenerate[0]} at a carpet calibration's value (--fix-offsets FILE) to estimate "
        "place_yaw instead"
    )


def _outer_loop(
    problem: FieldProblem, x: np.ndarray, loss: str, stages: list[dict[str, Any]]
) -> tuple[FieldProblem, np.ndarray, SolverResult]:
    """Solve, select the points again at the solution, until the selection no longer
    changes (at most ``MAX_OUTER`` times); each round is recorded in ``stages``."""
    result = None
    for outer in range(MAX_OUTER):
        result = solve(problem, "lm", x0=x, loss=loss, xtol=STEP_TOLERANCE, warm_start=outer > 0)
        x = result.x
        again = problem.with_outliers_at(x)
        same = np.array_equal(again.keep, problem.keep)
        problem = again
        stages.append(
            {
                "parameters": list(problem.offsets),
                "frames": len(np.unique(problem.pose_index)),
                "iterations": result.iterations,
                "points": problem.n_detections,
            }
        )
        if same:
            break
    assert result is not None
    return problem, x, result


def _check_placement(values: dict[str, float]) -> None:
    """Refuse a placement error beyond ``PLACE_LIMIT_M`` / ``PLACE_YAW_LIMIT_DEG``."""
    far = {
        n: v
        for n, v in values.items()
        if (n in ("place_x", "place_y") and abs(v) > PLACE_LIMIT_M)
        or (n == "place_yaw" and abs(math.degrees(v)) > PLACE_YAW_LIMIT_DEG)
    }
    if far:
        shown = ", ".join(
            f"{n} {100 * v:+.1f} cm" if n != "place_yaw" else f"{n} {math.degrees(v):+.1f} deg"
            for n, v in far.items()
        )
        raise CalibrationError(
            f"the robot stood far from its placement ({shown}; at most {100 * PLACE_LIMIT_M:g} cm "
            f"and {PLACE_YAW_LIMIT_DEG:g} deg): check dataset.yaml's placement and the field"
        )


def _off_the_lines_note(after: dict[str, float], line_width: float) -> str:
    # points on a line lie within half its width of the centre line; a fit on the wrong
    # lines (a field seen too little, a wrong placement) leaves many beyond
    return (
        f"WARNING: the points do not sit on the lines: median distance {100 * after['median_error_m']:.1f} "
        f"cm after the fit (more than a quarter of the {100 * line_width:g} cm line "
        "width); the fit may have landed on the wrong lines: check the placement and the "
        "field, record more of the field (penalty areas, touchlines), or start from a carpet "
        "calibration"
    )
