"""A recording plan: where to point the head, for how long, and what it buys.

``plan_trajectory`` lays out a head (or, on a robot without a neck, waist)
trajectory for one carpet placement:

- the joints that point the camera (:func:`calibrate.simulation.joints.sweep_joints`:
  a yaw and a pitch joint; the other joints on the way stand still);
- rows of constant depression of the optical axis below the horizon,
  ``rows`` levels between the nearest and the farthest at which the camera
  at yaw 0 sees at least ``min_markers`` markers of the carpet (and within
  the pitch joint's URDF limits);
- along each row the yaw joint sweeps the whole range over which that row
  sees ``min_markers`` markers (within the yaw joint's limits, at most
  +-``MAX_YAW``): the ends of that range, where the neck pitch axis is
  furthest from the torso's, are what separate torso from neck offsets;
- a boustrophedon order (row after row, alternating direction, each row
  change a short pitch move at the row's end): the path is short and has no
  jumps; along a row the yaw follows a half cosine in time, so the robot
  spends more frames near the ends and starts and stops each row smoothly.

``predict`` simulates sessions along the plan (the simulator's noise model:
calibrate/simulation/) and calibrates each as ``ipmcal calibrate`` does; the
predicted standard error of each offset is the root mean square of the
standard errors reported (calibrate/assess/uncertainty.py) over ``seeds`` sessions.
The standard errors scale as 1/sqrt(frames) at a fixed shape, which is how
``duration_for`` answers "how long for 3 s.e. <= 0.02 deg".
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from calibrate.assess.selfcheck import run_uncertainty
from calibrate.exceptions import CalibrationError
from calibrate.pipeline import calibrate_dataset
from calibrate.session.dataset import Placement
from calibrate.simulation.joints import STANCES, sweep_joints
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.sweep import camera_depression, feet_level_quaternions
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.layout import Carpet, default_carpet
from calibrate.targets.carpet.simulator import project_markers, simulate
from ipm.camera import CameraModel
from robot_description.model import RobotModel
from robot_description.plumbing.errors import close_names
from robot_description.plumbing.files import atomic_write_text, output_folder
from robot_description.plumbing.text import read_text

#: The longest default plan [s]: the default ``ipmcal demo`` sweep (400 frames at 10 Hz,
#: calibrate/cli/commands/demo.py ``demo_settings``); the automatic duration never exceeds it.
DEFAULT_DURATION = 40.0
#: Frames per second the prediction counts: a typical robot camera's rate (the simulator's
#: default and the demo's is 10 Hz). What a frame rate assumes: :data:`ASSUMPTIONS`.
DEFAULT_FRAME_RATE = 30.0
DEFAULT_ROWS = 4
#: A row's yaw range ends where the camera sees fewer markers than this.
MIN_MARKERS = 30
#: Depressions of the optical axis below the horizon the rows may use [rad].
DEPRESSION_RANGE = (math.radians(12.0), math.radians(70.0))
#: The yaw sweep's largest amplitude [rad] (also for continuous joints).
MAX_YAW = math.radians(90.0)
#: Seconds spent moving from one row to the next.
ROW_CHANGE = 1.0
#: Waypoint spacing of the written trajectory [s].
WAYPOINT_STEP = 0.1
#: What the plan aims at: 3 s.e. <= 0.02 deg on every offset (calibrate/assess/uncertainty.py).
TARGET_DEG, TARGET_SIGMAS = 0.02, 3.0


class PlanError(CalibrationError):
    """A plan that cannot be made (no joints, nothing visible) or read (waypoints.csv)."""


@dataclass(frozen=True)
class Trajectory:
    """Joint waypoints, linearly interpolated between them.

    ``times`` (W,) [s] from 0, increasing; ``positions`` (W, J) [rad] of
    ``joints``; ``stance``: the other joints' fixed angles [rad].
    """

    joints: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __call__(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Joint angles at the (F,) times ``t`` [s] (held at the ends outside the plan)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        return {
            name: np.interp(t, self.times, self.positions[:, j])
            for j, name in enumerate(self.joints)
        }

    def peak_speeds(self) -> np.ndarray:
        """(J,) largest |velocity| of each joint between waypoints [rad/s]."""
        dt = np.diff(self.times)
        return np.abs(np.diff(self.positions, axis=0) / dt[:, None]).max(axis=0)

    def path_length(self) -> float:
        """Joint-space length of the path [rad] (Euclidean over the joints)."""
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())


def _limits(robot: RobotModel, name: str) -> tuple[float, float]:
    model = robot.plain_model
    joint = model.joints[model.getJointId(name)]
    if joint.nq == 2:  # continuous: Pinocchio's limits bound cos/sin, not the angle
        return -math.inf, math.inf
    return float(model.lowerPositionLimit[joint.idx_q]), float(
        model.upperPositionLimit[joint.idx_q]
    )


def _velocity_limit(robot: RobotModel, name: str) -> float:
    model = robot.plain_model
    joint = model.joints[model.getJointId(name)]
    limit = float(model.velocityLimit[joint.idx_v])
    return limit if limit > 0 and math.isfinite(limit) else math.inf


def stance(robot: RobotModel) -> dict[str, float]:
    """The standing pose the simulator uses [rad] (0 for joints it does not name)."""
    values = STANCES.get(robot.tree.name, {})
    return {
        name: float(values.get(name, 0.0))
        for name in robot.joint_names
        if name not in robot.config.fixed_joints
    }


def _visible_counts(
    robot: RobotModel,
    carpet: Carpet,
    camera: CameraModel,
    placement: Placement,
    joints: Mapping[str, np.ndarray],
    min_side_px: float = 12.0,
) -> np.ndarray:
    """(F,) markers the camera sees fully (quad inside the image, side >= min_side_px)."""
    quats = feet_level_quaternions(robot, joints)
    poses = robot.camera_poses(joints, quats, (placement.x, placement.y, placement.yaw))
    rows = project_markers(carpet, camera, poses, min_side_px).frame_rows
    return np.bincount(rows, minlength=len(quats))


@dataclass(frozen=True)
class Layout:
    """The rows of a plan: pitch joint angle and yaw range of each [rad]."""

    yaw_joint: str
    pitch_joint: str
    pitches: np.ndarray  # (R,)
    depressions: np.ndarray  # (R,) of the optical axis at yaw 0 [rad]
    yaw_ranges: np.ndarray  # (R, 2) low, high
    stance: dict[str, float]


def layout_rows(
    robot: RobotModel,
    carpet: Carpet,
    camera: CameraModel,
    placement: Placement,
    rows: int = DEFAULT_ROWS,
    min_markers: int = MIN_MARKERS,
    max_yaw: float = MAX_YAW,
) -> Layout:
    """Rows of constant depression that see the carpet, and each row's yaw range."""
    if rows < 1:
        raise PlanError(f"plan: --rows must be >= 1, got {rows}")
    yaw_name, pitch_name, _ = sweep_joints(robot)
    base = stance(robot)
    pitch_lo, pitch_hi = _limits(robot, pitch_name)
    pitch_grid = np.linspace(
        max(pitch_lo, -1.6) if math.isfinite(pitch_lo) else -1.6,
        min(pitch_hi, 1.6) if math.isfinite(pitch_hi) else 1.6,
        161,
    )

    def pose(yaw: np.ndarray, pitch: np.ndarray) -> dict[str, np.ndarray]:
        joints = {k: np.full(len(yaw), v) for k, v in base.items()}
        joints[yaw_name], joints[pitch_name] = yaw, pitch
        return joints

    ahead = pose(np.zeros(len(pitch_grid)), pitch_grid)
    depression = camera_depression(robot, ahead)
    seen = _visible_counts(robot, carpet, camera, placement, ahead)
    usable = (
        (depression >= DEPRESSION_RANGE[0])
        & (depression <= DEPRESSION_RANGE[1])
        & (seen >= min_markers)
    )
    if not usable.any():
        raise PlanError(
            f"plan: at yaw 0 no pitch of '{pitch_name}' within its limits "
            f"[{math.degrees(pitch_lo):.0f}, {math.degrees(pitch_hi):.0f}] deg sees "
            f"{min_markers} markers of the carpet with the optical axis "
            f"{math.degrees(DEPRESSION_RANGE[0]):.0f}..{math.degrees(DEPRESSION_RANGE[1]):.0f} "
            "deg below the horizon; check the placement and the carpet"
        )
    low, high = depression[usable].min(), depression[usable].max()
    targets = np.linspace(low, high, rows) if rows > 1 else np.array([0.5 * (low + high)])
    candidates = np.flatnonzero(usable)
    pick = [candidates[np.argmin(np.abs(depression[candidates] - d))] for d in targets]
    pitches, depressions = pitch_grid[pick], depression[pick]

    yaw_lo, yaw_hi = _limits(robot, yaw_name)
    yaw_grid = np.radians(np.arange(-180.0, 180.5, 1.0))
    yaw_grid = yaw_grid[(yaw_grid >= max(yaw_lo, -max_yaw)) & (yaw_grid <= min(yaw_hi, max_yaw))]
    if not len(yaw_grid) or not (yaw_grid.min() <= 0.0 <= yaw_grid.max()):
        raise PlanError(
            f"plan: the yaw joint '{yaw_name}' cannot reach 0 within its limits "
            f"[{math.degrees(yaw_lo):.0f}, {math.degrees(yaw_hi):.0f}] deg"
        )
    ranges = []
    for pitch in pitches:
        counts = _visible_counts(
            robot, carpet, camera, placement, pose(yaw_grid, np.full(len(yaw_grid), pitch))
        )
        good = counts >= min_markers
        # the contiguous run of good yaws around 0
        centre = int(np.argmin(np.abs(yaw_grid)))
        lo = hi = centre
        while lo > 0 and good[lo - 1]:
            lo -= 1
        while hi < len(yaw_grid) - 1 and good[hi + 1]:
            hi += 1
        ranges.append((yaw_grid[lo], yaw_grid[hi]))
    return Layout(yaw_name, pitch_name, pitches, depressions, np.array(ranges), base)


def _row_ends(layout: Layout) -> list[tuple[float, float]]:
    """(start, end) yaw of each row: alternate directions, the first from the low end."""
    return [(lo, hi) if r % 2 == 0 else (hi, lo) for r, (lo, hi) in enumerate(layout.yaw_ranges)]


def plan_trajectory(layout: Layout, duration: float = DEFAULT_DURATION) -> Trajectory:
    """The boustrophedon over ``layout``'s rows in ``duration`` seconds (see module doc).

    Every row and every row change follows a half cosine in time at one common
    peak speed (a row change takes at least :data:`ROW_CHANGE`), so the time
    of a row is in proportion to its yaw range.
    """
    rows = len(layout.pitches)
    ends = _row_ends(layout)
    widths = np.array([abs(b - a) for a, b in ends])
    moves = np.array(
        [
            max(abs(ends[r + 1][0] - ends[r][1]), abs(layout.pitches[r + 1] - layout.pitches[r]))
            for r in range(rows - 1)
        ]
    )
    if not duration > ROW_CHANGE * (rows - 1) or widths.sum() <= 0:
        raise PlanError(
            f"plan: --duration {duration:g} s is too short for {rows} rows "
            f"({ROW_CHANGE:g} s per row change), or no row has a yaw range; give more time "
            "or fewer --rows"
        )
    # the common mean speed v [rad/s]: sum(widths) / v + sum(max(ROW_CHANGE, moves / v)) = duration
    lo_v, hi_v = 1e-6, 1e3
    for _ in range(100):
        v = math.sqrt(lo_v * hi_v)
        total = widths.sum() / v + np.maximum(ROW_CHANGE, moves / v).sum()
        lo_v, hi_v = (v, hi_v) if total > duration else (lo_v, v)
    row_times = widths / v
    change_times = np.maximum(ROW_CHANGE, moves / v)
    times, yaws, pitches = [], [], []
    t0 = 0.0

    def segment(length: float, yaw: tuple[float, float], pitch: tuple[float, float]) -> None:
        nonlocal t0
        n = max(2, int(math.ceil(length / WAYPOINT_STEP)) + 1)
        s = np.linspace(0.0, 1.0, n)
        ease = 0.5 * (1.0 - np.cos(np.pi * s))
        times.append(t0 + s * length)
        yaws.append(yaw[0] + (yaw[1] - yaw[0]) * ease)
        pitches.append(pitch[0] + (pitch[1] - pitch[0]) * ease)
        t0 += length

    for r in range(rows):
        q = layout.pitches[r]
        segment(row_times[r], ends[r], (q, q))
        if r + 1 < rows:  # the row change: to the next row's start
            segment(change_times[r], (ends[r][1], ends[r + 1][0]), (q, layout.pitches[r + 1]))
    t = np.concatenate(times)
    positions = np.column_stack([np.concatenate(yaws), np.concatenate(pitches)])
    keep = np.concatenate([[True], np.diff(t) > 1e-9])  # segment ends are shared
    return Trajectory((layout.yaw_joint, layout.pitch_joint), t[keep], positions[keep])


@dataclass(frozen=True)
class Prediction:
    """Predicted standard errors of a plan [rad], from simulated sessions along it.

    ``standard_errors`` (K,): RMS over the sessions of the s.e. that
    ``ipmcal calibrate`` reports; ``spread`` (K,): the sessions' s.e. range
    (min, max) per offset; ``frames``: frames per session; ``detections``:
    mean detections per session.
    """

    offsets: tuple[str, ...]
    standard_errors: np.ndarray
    lowest: np.ndarray
    highest: np.ndarray
    frames: int
    detections: float
    seeds: tuple[int, ...]

    @property
    def worst(self) -> int:
        return int(np.argmax(self.standard_errors))

    @property
    def met(self) -> bool:
        """Every offset's 3 s.e. within the target (0.02 deg)."""
        return bool(np.all(TARGET_SIGMAS * self.standard_errors <= math.radians(TARGET_DEG)))

    def scaled(self, frames: int) -> np.ndarray:
        """(K,) predicted s.e. [rad] of the same plan shape with ``frames`` frames."""
        return self.standard_errors * math.sqrt(self.frames / frames)

    def frames_for_target(self) -> int:
        """Frames of this plan's shape for 3 s.e. <= 0.02 deg (s.e. ~ 1/sqrt(frames))."""
        ratio = TARGET_SIGMAS * float(self.standard_errors.max()) / math.radians(TARGET_DEG)
        return int(math.ceil(self.frames * ratio**2))


def frames_of(duration: float, frame_rate: float) -> int:
    """Frames a recording of ``duration`` [s] at ``frame_rate`` [Hz] holds."""
    return int(math.floor(duration * frame_rate + 1e-9)) + 1


def assumptions(frame_rate: float, joint_stream: bool) -> list[str]:
    """What a prediction assumes about the recording, in words (plan.yaml ``assumes``)."""
    lines = [
        f"{frame_rate:g} frames per second whose errors are independent from frame to frame "
        "(the simulator draws each frame's pixel noise, joint reading and orientation error "
        "afresh): a robot whose orientation filter's error drifts over seconds, or whose "
        "joints are read less often than the frames, gets larger errors than predicted; "
        "give --frame-rate the rate at which they are independent",
    ]
    if joint_stream:
        lines.append(
            "the joints recorded as a stream (sensor_msgs/JointState at 100 Hz or more in the "
            "bag, joints.csv of dataset version 2 after ipmcal from-bag): each frame's joints "
            "interpolated at its stamp, the camera latency estimated with the offsets; "
            "with one joint reading per frame (dataset version 1) plan with --per-frame-joints"
        )
    else:
        lines.append("one joint reading per frame, in frames.csv (dataset version 1)")
    return lines


@dataclass(frozen=True)
class PredictionSettings:
    """How the sessions a prediction simulates along a plan are recorded.

    Attributes:
        frame_rate: frames per second [Hz] the prediction counts.
        joint_stream: the joints recorded as a 200 Hz stream (dataset version 2;
            calibrate then also estimates the time offset), else one reading per
            frame (version 1), whose encoder error is twice a stream sample's.
        camera, carpet, placement: the intrinsics (default: the simulator's camera),
            the carpet (default: the paper's) and where the robot stands.
        seeds: one simulated session per seed.
        robot_reference, config_reference: what the sessions name as the robot and its config.
    """

    frame_rate: float = DEFAULT_FRAME_RATE
    joint_stream: bool = True
    camera: CameraModel | None = None
    carpet: Carpet | None = None
    placement: Placement | None = None
    seeds: tuple[int, ...] = (0, 1)
    robot_reference: str = "kidsize"
    config_reference: str | None = None


def predict(
    robot: RobotModel, trajectory: Trajectory, settings: PredictionSettings | None = None
) -> Prediction:
    """Simulate a session along ``trajectory`` per seed, calibrate it, collect the s.e."""
    settings = settings or PredictionSettings()
    n = frames_of(trajectory.duration, settings.frame_rate)
    errors, detections, offsets = [], [], None
    for seed in settings.seeds:
        simulation = simulate(
            robot, paper_truth(robot.offsets), _session_settings(settings, n, seed),
            camera=settings.camera, carpet=settings.carpet, trajectory=trajectory,
            robot_reference=settings.robot_reference,
            robot_config_reference=settings.config_reference,
        )  # fmt: skip
        run = calibrate_dataset(simulation.dataset)
        if offsets is None:
            offsets = run.problem.offsets
        if run.problem.offsets != offsets:
            raise PlanError(
                f"plan: the offset set chosen on the simulated sessions differs between seeds "
                f"({list(offsets)} vs {list(run.problem.offsets)}); give --offsets in the config"
            )
        errors.append(run_uncertainty(run).standard_errors)
        detections.append(len(simulation.dataset.detections))
    se = np.array(errors)
    return Prediction(
        offsets=tuple(offsets or ()),
        standard_errors=np.sqrt(np.mean(se**2, axis=0)),
        lowest=se.min(axis=0),
        highest=se.max(axis=0),
        frames=n,
        detections=float(np.mean(detections)),
        seeds=tuple(settings.seeds),
    )


def _session_settings(settings: PredictionSettings, n_frames: int, seed: int) -> SimulationSettings:
    """The simulator's settings of one predicted session: ``n_frames`` at the frame rate."""
    return SimulationSettings(
        n_frames=n_frames,
        frame_interval=1.0 / settings.frame_rate,
        seed=seed,
        placement=settings.placement or Placement(),
        latency=0.0 if settings.joint_stream else None,
    )


def check_speeds(robot: RobotModel, trajectory: Trajectory) -> None:
    """Refuse a trajectory faster than a joint's URDF velocity limit (naming the joint)."""
    for name, speed in zip(trajectory.joints, trajectory.peak_speeds(), strict=True):
        limit = _velocity_limit(robot, name)
        if speed > limit:
            raise PlanError(
                f"plan: joint '{name}' would move at {math.degrees(speed):.0f} deg/s, above its "
                f"URDF velocity limit {math.degrees(limit):.0f} deg/s; give a longer --duration "
                f"(about {trajectory.duration * speed / limit:.0f} s)"
            )


@dataclass(frozen=True)
class Plan:
    """A trajectory, the rows it came from and what it is predicted to determine."""

    layout: Layout
    trajectory: Trajectory
    prediction: Prediction
    frame_rate: float
    robot: str
    camera: CameraModel | None = None
    joint_stream: bool = True

    def to_mapping(self) -> dict[str, Any]:
        p, t, lay = self.prediction, self.trajectory, self.layout
        se = np.degrees(p.standard_errors)
        needed = p.frames_for_target()
        return {
            "format": "ipm-calibration-plan",
            "version": 1,
            "robot": self.robot,
            "joints": list(t.joints),
            "duration_s": t.duration,
            "frame_rate_hz": self.frame_rate,
            "frames": p.frames,
            "joint_stream": self.joint_stream,
            "assumes": assumptions(self.frame_rate, self.joint_stream),
            "rows": [
                {
                    "depression_deg": float(math.degrees(d)),
                    f"{lay.pitch_joint}_deg": float(math.degrees(q)),
                    f"{lay.yaw_joint}_range_deg": [float(math.degrees(v)) for v in r],
                }
                for d, q, r in zip(lay.depressions, lay.pitches, lay.yaw_ranges, strict=True)
            ],
            "standing_joints_deg": {
                k: math.degrees(v) for k, v in lay.stance.items() if k not in t.joints
            },
            "peak_speed_deg_s": {
                k: float(math.degrees(v)) for k, v in zip(t.joints, t.peak_speeds(), strict=True)
            },
            "path_length_deg": math.degrees(t.path_length()),
            "predicted_standard_errors_deg": {
                k: float(v) for k, v in zip(p.offsets, se, strict=True)
            },
            "predicted_from": {
                "sessions": len(p.seeds),
                "seeds": list(p.seeds),
                "detections_per_session": p.detections,
                "standard_errors_range_deg": {
                    k: [float(math.degrees(lo)), float(math.degrees(hi))]
                    for k, lo, hi in zip(p.offsets, p.lowest, p.highest, strict=True)
                },
            },
            "what_duration_buys": [
                {
                    "duration_s": d,
                    "largest_3se_deg": float(
                        TARGET_SIGMAS * math.degrees(p.scaled(frames_of(d, self.frame_rate)).max())
                    ),
                }
                for d in self.durations_shown()
            ],
            "target_deg": TARGET_DEG,
            "target_sigmas": TARGET_SIGMAS,
            "camera": None if self.camera is None else self.camera.to_mapping(),
            "target_met": p.met,
            "duration_for_target_s": float((needed - 1) / self.frame_rate),
        }

    def durations_shown(self) -> list[float]:
        """Half, this, twice and four times the plan's duration [s]."""
        return [round(f * self.trajectory.duration, 1) for f in (0.5, 1.0, 2.0, 4.0)]

    def summary(self) -> str:
        """Plain-text lines: the plan, the predicted s.e. and what the duration buys."""
        p, t = self.prediction, self.trajectory
        speeds = ", ".join(
            f"{k} {math.degrees(v):.0f} deg/s"
            for k, v in zip(t.joints, t.peak_speeds(), strict=True)
        )
        lines = [
            f"plan for {self.robot}: {len(self.layout.pitches)} rows, {t.duration:.0f} s, "
            f"{p.frames} frames at {self.frame_rate:g} Hz; joints {', '.join(t.joints)} "
            f"(peak {speeds})",
            "",
            f"{'offset':<22}{'predicted s.e. [deg]':>22}{'3 s.e. [deg]':>14}",
        ]
        for k, v in zip(p.offsets, np.degrees(p.standard_errors), strict=True):
            lines.append(f"{k:<22}{v:>22.4f}{TARGET_SIGMAS * v:>14.4f}")
        worst = p.offsets[p.worst]
        needed = (p.frames_for_target() - 1) / self.frame_rate
        if p.met:
            lines.append(
                f"\nevery offset within {TARGET_DEG:g} deg ({TARGET_SIGMAS:g} s.e.); "
                f"{needed:.0f} s of this plan would just do"
            )
        else:
            lines.append(
                f"\nNOT every offset within {TARGET_DEG:g} deg ({TARGET_SIGMAS:g} s.e.): {worst} "
                f"{TARGET_SIGMAS * math.degrees(p.standard_errors[p.worst]):.3f} deg; about "
                f"{needed:.0f} s of this plan (--duration) would bring every offset there"
            )
        buys = ", ".join(
            f"{d:g} s: {TARGET_SIGMAS * math.degrees(p.scaled(frames_of(d, self.frame_rate)).max()):.3f} deg"
            for d in self.durations_shown()
        )
        lines.append(f"what --duration buys (largest 3 s.e.): {buys}")
        lines.append(
            f"(predicted from {len(p.seeds)} simulated sessions along the plan; s.e. ~ "
            "1/sqrt(duration))"
        )
        lines.append("assumes: " + "; ".join(assumptions(self.frame_rate, self.joint_stream)))
        return "\n".join(lines)


#: Shortest and longest automatic duration [s]: the longest is the demo's sweep.
AUTO_DURATION = (20.0, DEFAULT_DURATION)
#: The automatic duration aims at this many times the frames predicted to just meet the
#: target (the prediction averages a few sessions; their s.e. scatter by several %).
AUTO_MARGIN = 1.1


@dataclass(frozen=True)
class PlanSettings:
    """What plan to make: its ``duration`` [s] (None: the shortest predicted to meet the
    target, see :func:`make_plan`), its ``rows`` and ``min_markers`` (see
    :func:`layout_rows`), and how the prediction records its sessions."""

    duration: float | None = None
    rows: int = DEFAULT_ROWS
    min_markers: int = MIN_MARKERS
    prediction: PredictionSettings = PredictionSettings()


def make_plan(robot: RobotModel, settings: PlanSettings | None = None) -> Plan:
    """Lay out, time and predict a plan. ``duration`` None: the shortest (10 s steps,
    within :data:`AUTO_DURATION`, :data:`AUTO_MARGIN` more frames than just enough)
    predicted to meet 3 s.e. <= 0.02 deg; at the longest (the demo's sweep) the plan
    says whether it meets it. ``joint_stream``: see :class:`PredictionSettings`."""
    settings = settings or PlanSettings()
    _check_plan_settings(settings)
    given = settings.prediction
    options = dataclasses.replace(
        given,
        camera=given.camera or default_camera(),
        carpet=given.carpet or default_carpet(),
        placement=given.placement or Placement(),
    )
    layout = layout_rows(
        robot, options.carpet, options.camera, options.placement,
        rows=settings.rows, min_markers=settings.min_markers,
    )  # fmt: skip
    probe = DEFAULT_DURATION if settings.duration is None else settings.duration
    trajectory = plan_trajectory(layout, probe)
    prediction = predict(robot, trajectory, options)
    if settings.duration is None:
        trajectory, prediction = _automatic_duration(robot, layout, trajectory, prediction, options)
    check_speeds(robot, trajectory)
    return Plan(
        layout, trajectory, prediction, options.frame_rate, robot.tree.name, options.camera,
        options.joint_stream,
    )  # fmt: skip


def _check_plan_settings(settings: PlanSettings) -> None:
    """Refuse a frame rate or a duration that is not a positive number."""
    frame_rate, duration = settings.prediction.frame_rate, settings.duration
    if not frame_rate > 0 or not math.isfinite(frame_rate):
        raise PlanError(f"plan: --frame-rate must be > 0 Hz, got {frame_rate}")
    if duration is not None and (not duration > 0 or not math.isfinite(duration)):
        raise PlanError(f"plan: --duration must be > 0 s, got {duration}")


def _automatic_duration(
    robot: RobotModel,
    layout: Layout,
    trajectory: Trajectory,
    prediction: Prediction,
    options: PredictionSettings,
) -> tuple[Trajectory, Prediction]:
    """The plan's duration scaled to the target (s.e. ~ 1/sqrt(frames)) and predicted
    again, a few times: the trajectory and its prediction."""
    frame_rate = options.frame_rate
    for _ in range(6):  # s.e. ~ 1/sqrt(frames): scale to the target, predict again
        needed = AUTO_MARGIN * (prediction.frames_for_target() - 1) / frame_rate
        chosen = float(np.clip(10.0 * math.ceil(needed / 10.0), *AUTO_DURATION))
        if not prediction.met and chosen <= trajectory.duration:
            chosen = min(trajectory.duration + 10.0, AUTO_DURATION[1])  # noisy: a step on
        if math.isclose(chosen, trajectory.duration) or (
            prediction.met and chosen > trajectory.duration
        ):
            break  # converged, at the cap, or met already (the margin only adds time)
        trajectory = plan_trajectory(layout, chosen)
        prediction = predict(robot, trajectory, options)
    return trajectory, prediction


#: What ``ipmcal plan`` writes into its ``--out`` folder (replaced all at once).
PLAN_FILES = ("waypoints.csv", "trajectory.yaml", "plan.yaml")


def waypoints_csv(trajectory: Trajectory) -> str:
    """``time_s,<joint>...`` rows: time [s] and joint angles [rad]."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["time_s", *trajectory.joints])
    for t, row in zip(trajectory.times, trajectory.positions, strict=True):
        writer.writerow([f"{t:.3f}", *(f"{v:.6f}" for v in row)])
    return buffer.getvalue()


def joint_trajectory_mapping(trajectory: Trajectory) -> dict[str, Any]:
    """A ROS 2 ``trajectory_msgs/msg/JointTrajectory`` as plain data (positions [rad],
    velocities [rad/s] by central differences, 0 at the ends; time_from_start)."""
    t, q = trajectory.times, trajectory.positions
    velocity = np.gradient(q, t, axis=0) if len(t) > 1 else np.zeros_like(q)
    velocity[0] = velocity[-1] = 0.0
    points = []
    for time, position, speed in zip(t, q, velocity, strict=True):
        sec, nanosec = divmod(int(round(time * 1e9)), 1_000_000_000)  # nanosec < 1e9
        points.append(
            {
                "positions": [round(float(v), 6) for v in position],
                "velocities": [round(float(v), 6) for v in speed],
                "time_from_start": {"sec": sec, "nanosec": nanosec},
            }
        )
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(trajectory.joints),
        "points": points,
    }


def write_plan(plan: Plan, out_dir: str | Path) -> dict[str, Path]:
    """Write waypoints.csv, trajectory.yaml and plan.yaml into a fresh ``out_dir``."""
    out = Path(out_dir)
    with output_folder(out, PLAN_FILES) as folder:
        atomic_write_text(folder / "waypoints.csv", waypoints_csv(plan.trajectory))
        atomic_write_text(
            folder / "trajectory.yaml",
            "# trajectory_msgs/msg/JointTrajectory (ipmcal plan)\n"
            + yaml.safe_dump(joint_trajectory_mapping(plan.trajectory), sort_keys=False),
        )
        atomic_write_text(folder / "plan.yaml", yaml.safe_dump(plan.to_mapping(), sort_keys=False))
    return {name.split(".")[0]: out / name for name in PLAN_FILES}


def read_waypoints(path: str | Path, robot: RobotModel | None = None) -> Trajectory:
    """Read a waypoints.csv (``ipmcal plan``'s, or any with ``time_s`` and joint columns).

    Times must start at 0 or later and increase; angles finite [rad]; with
    ``robot``, every column must name one of its movable joints.
    """
    path = Path(path)
    text = read_text(path, PlanError)
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or not rows[0] or rows[0][0].strip() != "time_s" or len(rows[0]) < 2:
        raise PlanError(f"{path}: line 1 must be the header time_s,<joint>,... ")
    joints = tuple(h.strip() for h in rows[0][1:])
    if robot is not None:
        movable = set(stance(robot))
        for name in joints:
            if name not in movable:
                raise PlanError(
                    f"{path}: line 1: column '{name}' is not a movable joint of "
                    f"{robot.tree.name}; close names: {', '.join(close_names(name, movable))}"
                )
    values = []
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(joints) + 1:
            raise PlanError(
                f"{path}: line {line}: {len(row)} values, the header has {len(joints) + 1}"
            )
        try:
            numbers = [float(v) for v in row]
        except ValueError:
            raise PlanError(f"{path}: line {line}: not a number in {row}") from None
        if not all(math.isfinite(v) for v in numbers):
            raise PlanError(f"{path}: line {line}: values must be finite")
        values.append(numbers)
    if len(values) < 2:
        raise PlanError(f"{path}: needs two waypoints or more, got {len(values)}")
    table = np.array(values)
    if table[0, 0] < 0 or np.any(np.diff(table[:, 0]) <= 0):
        line = 2 + int(np.argmax(np.diff(table[:, 0]) <= 0)) + 1 if table[0, 0] >= 0 else 2
        raise PlanError(f"{path}: line {line}: time_s must start at >= 0 and increase")
    times = table[:, 0] - table[0, 0]
    return Trajectory(joints, times, table[:, 1:])
