"""Camera latency: the time offset between image stamps and the joint clock.

An image stamped ``t`` was exposed at ``t + time_offset`` (negative when
stamps are late; docs/dataset-format.md). With a joint stream (dataset v2
``joints.csv``) each frame's joints, and the EKF orientation, are taken at
that time, and ``time_offset`` [s] is estimated together with the offsets:

- :class:`TimeOffsetPoseFunction`: the camera poses as a function of
  ``x' = (x_1 .. x_K [rad], time_offset [s])``, with the exact derivative:
  ``d pose / d time_offset`` is the pose's rate of change along the stream's
  joint velocities (the slope of the interpolant; Pinocchio frame velocities,
  through the same pose chain as the offsets) plus the EKF track's angular
  velocity for ``orientation: imu``;
- :func:`time_offset_problem`: a :class:`~calibrate.solve.points.CalibrationProblem`
  over ``x'`` (same inliers), which the solvers and the uncertainty code take
  as they are;
- :func:`sweep_residuals` / :class:`DirectionCheck`: each frame's apparent
  error of the sweep (neck yaw) joint against its velocity: with latency it
  grows with the velocity and flips sign with the sweep direction.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.binding import (
    BoundDataset,
    HeldPoseFunction,
    bind,
    frame_orientations,
    hold,
)
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import noise_sigma, robust_sum
from robot_description.kinematics import camera_pose_chain
from robot_description.model import (
    CameraPoses,
    OffsetPoseFunction,
    RobotModel,
    quaternions_to_matrices,
)

if TYPE_CHECKING:
    from calibrate.assess.uncertainty import Uncertainty

#: The name of the time offset in a problem's parameter vector.
TIME_OFFSET = "time_offset"
#: Frames slower than this [rad/s] (about 3 deg/s) say nothing about the sweep direction.
MIN_SWEEP_RATE = 0.05
#: The residuals "correlate with the sweep direction" beyond this many standard errors ...
DIRECTION_Z = 4.0
#: ... and when the apparent joint error differs by more than this between directions [rad].
DIRECTION_MIN_RAD = math.radians(0.01)


def pose_rate(
    bound: BoundDataset,
    joints: dict[str, np.ndarray],
    R_world_imu: np.ndarray,
    x: np.ndarray,
    rates: dict[str, np.ndarray],
    imu_rate: np.ndarray | None = None,
) -> np.ndarray:
    """(F, 1, 6) rate of change ``[phi_world_camera, d t_world_camera]`` per second of
    the camera poses of ``bound``'s frames at ``joints`` (name -> (F,)), measured IMU
    orientations ``R_world_imu`` (F, 3, 3) and offsets ``x`` (K,) [rad], when the
    joints move at ``rates`` (name -> (F,) [rad/s or m/s]) and the IMU turns at the
    world angular velocity ``imu_rate`` (F, 3) [rad/s] (None: still)."""
    placement = bound.dataset.placement
    return camera_rate(
        bound.robot, (placement.x, placement.y, placement.yaw), bound.frame_cameras,
        joints, R_world_imu, x, rates, imu_rate,
    )  # fmt: skip


def camera_rate(
    robot: RobotModel,
    placement: tuple[float, float, float],
    cameras: np.ndarray | None,
    joints: dict[str, np.ndarray],
    R_world_imu: np.ndarray,
    x: np.ndarray,
    rates: dict[str, np.ndarray],
    imu_rate: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`pose_rate` of any F camera poses: the robot placed at ``placement`` (x [m],
    y [m], yaw [rad]), ``cameras`` (F,) each pose's camera (None: the first), the
    joints, IMU orientations (F, 3, 3), offsets and rates as there. (F, 1, 6)."""
    n = len(R_world_imu)
    q = robot.configuration(joints, x)
    kinematics, derivative = robot.torso_kinematics_rate(
        q, robot.velocity_vector(rates, n), cameras
    )
    if imu_rate is not None:
        # R_world_imu -> exp(w dt) R_world_imu moves R0 = R_world_imu R_imu_torso by w (world),
        # which camera_pose_chain reads as phi0 = -R0 phi_imu: phi_imu = -R0^T w
        R0 = R_world_imu @ np.swapaxes(kinematics.R_torso_imu, -1, -2)
        phi_imu = derivative.phi_imu - np.einsum("fji,fj->fi", R0, imu_rate)[:, None, :]
        derivative = dataclasses.replace(derivative, phi_imu=phi_imu)
    _, _, jacobian = camera_pose_chain(kinematics, R_world_imu, placement, derivative)
    assert jacobian is not None
    return jacobian


@dataclass
class _State:
    time_offset: float
    poses: OffsetPoseFunction
    joints: dict[str, np.ndarray]
    R_world_imu: np.ndarray
    imu_rate: np.ndarray | None


class TimeOffsetPoseFunction:
    """Camera poses of a dataset's frames as a function of ``x' = (x (K,) [rad], time_offset [s])``.

    Like :class:`~robot_description.model.OffsetPoseFunction` (``__call__``,
    ``with_jacobian`` with a (F, K + 1, 6) derivative), for a dataset with a
    joint stream. The offsets' part is the offset pose function of the
    frames' joints at ``stamp + time_offset``, rebuilt (one Pinocchio pass)
    when the time offset changes.
    """

    def __init__(self, bound: BoundDataset) -> None:
        stream = bound.dataset.joint_stream
        if stream is None:
            raise CalibrationError(
                "the time offset needs a joint stream (dataset v2 joints.csv); this dataset "
                "has none"
            )
        self.bound, self.stream = bound, stream
        self.n_offsets = len(bound.offsets) + 1  # the free offsets (held ones stay held)
        self._state = self._build(bound.time_offset, bound)

    def _build(self, time_offset: float, bound: BoundDataset | None = None) -> _State:
        dataset, robot = self.bound.dataset, self.bound.robot
        if bound is None:
            joints = dataset.frame_joints(time_offset)
            joints = {k: v for k, v in joints.items() if k in robot.joint_names}
            quaternions, _ = frame_orientations(dataset, time_offset, self.bound.track)
            placement = dataset.placement
            poses = hold(
                robot.pose_function(
                    joints, quaternions, (placement.x, placement.y, placement.yaw),
                    self.bound.frame_cameras,
                ),
                robot,
                self.bound.held,
            )  # fmt: skip
        else:
            joints, quaternions, poses = dict(bound.joints or {}), bound.quaternions, bound.poses
        imu_rate = None
        if dataset.orientation == "imu" and self.bound.track is not None:
            imu_rate = self.bound.track.angular_velocity(dataset.frames.stamps + time_offset)
        R_world_imu = quaternions_to_matrices(quaternions, len(dataset.frames))
        return _State(float(time_offset), poses, joints, R_world_imu, imu_rate)

    def _at(self, time_offset: float) -> _State:
        if time_offset != self._state.time_offset:
            self._state = self._build(time_offset)
        return self._state

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_offsets,) or not np.all(np.isfinite(x)):
            raise CalibrationError(
                f"expected {self.n_offsets} finite values (offsets, then the time offset [s]), "
                f"got {x.tolist()}"
            )
        return x[:-1], float(x[-1])

    def __call__(self, x: np.ndarray) -> CameraPoses:
        """Camera poses at ``x'`` = (offsets [rad], time offset [s])."""
        offsets, time_offset = self._split(x)
        return self._at(time_offset).poses(offsets)

    def with_jacobian(self, x: np.ndarray) -> tuple[CameraPoses, np.ndarray]:
        """Camera poses at ``x'`` and their (F, K + 1, 6) derivative (last: per second)."""
        offsets, time_offset = self._split(x)
        state = self._at(time_offset)
        poses, jacobian = state.poses.with_jacobian(offsets)
        full = state.poses.full(offsets) if isinstance(state.poses, HeldPoseFunction) else offsets
        # d q(stamp + time_offset) / d time_offset: the stream's velocity there
        velocity = self.stream.trajectory.velocity(self.bound.dataset.frames.stamps + time_offset)
        rates = {k: v for k, v in velocity.items() if k in self.bound.robot.joint_names}
        d_time = pose_rate(self.bound, state.joints, state.R_world_imu, full, rates, state.imu_rate)
        return poses, np.concatenate([jacobian, d_time], axis=1)


def time_offset_problem(problem: CalibrationProblem) -> CalibrationProblem:
    """``problem`` (its inliers, residual kind, rule) over ``x' = (x, time_offset)``.

    The time offset starts where ``problem`` is bound (``bound.time_offset``);
    ``outlier_x`` gets it appended. The dataset needs a joint stream. On a problem
    with intrinsic parameters (:meth:`CalibrationProblem.with_intrinsics`) they stay
    last: ``x' = (x_offsets, time_offset, x_intrinsics)``, as when the intrinsics are
    added to the time offset's problem.
    """
    bound = problem.bound
    extended = copy.copy(problem)
    extended.bound = dataclasses.replace(bound, poses=TimeOffsetPoseFunction(bound))  # type: ignore[arg-type]
    if problem.intrinsics is None:
        extended.offsets = (*problem.offsets, TIME_OFFSET)
        extended.outlier_x = np.r_[problem.outlier_x, bound.time_offset]
        return extended
    k = len(problem.offsets) - len(problem.intrinsics.names)
    extended.offsets = (*problem.offsets[:k], TIME_OFFSET, *problem.offsets[k:])
    extended.outlier_x = np.r_[problem.outlier_x[:k], bound.time_offset, problem.outlier_x[k:]]
    return extended


# ------------------------------------------------------------------ residual vs sweep


def sweep_joint(bound: BoundDataset, velocity: dict[str, np.ndarray]) -> str | None:
    """The joint that sweeps the camera: the config's neck yaw joint, else the fastest one."""
    name = bound.robot.config.neck_yaw_joint
    if name is not None and name in velocity:
        return name
    moving = {k: float(np.sqrt(np.mean(v**2))) for k, v in velocity.items()}
    moving = {k: v for k, v in moving.items() if v > 0}
    return max(moving, key=moving.__getitem__) if moving else None


def frame_velocities(bound: BoundDataset) -> tuple[dict[str, np.ndarray], str]:
    """Joint name -> (F,) velocity of every frame [rad/s], and where it comes from.

    From the joint stream at ``stamp + time_offset`` when there is one; else
    from frames.csv's joints by central differences between frames in stamp
    order (meaningful for a continuous recording only).
    """
    dataset = bound.dataset
    stamps = dataset.frames.stamps
    names = bound.robot.joint_names
    if dataset.joint_stream is not None:
        velocity = dataset.joint_stream.trajectory.velocity(stamps + bound.time_offset)
        return {k: v for k, v in velocity.items() if k in names}, "joints.csv"
    order = np.argsort(stamps, kind="stable")
    velocity: dict[str, np.ndarray] = {}
    if len(order) >= 3 and np.all(np.diff(stamps[order]) > 0):
        for name, values in dataset.frames.joints.items():
            if name in names:
                out = np.empty(len(stamps))
                out[order] = np.gradient(values[order], stamps[order])
                velocity[name] = out
    return velocity, "frames.csv differences"


@dataclass(frozen=True)
class DirectionCheck:
    """Do the residuals depend on the sweep direction?

    ``difference``: mean apparent joint error of the frames sweeping in the
    positive direction minus that of the negative ones [rad], with its
    standard error; ``slope``: least-squares slope of the apparent error on
    the velocity [s] (an apparent latency: the stamps are late by about this
    much more than the time offset used says).
    """

    joint: str
    difference: float
    standard_error: float
    slope: float
    n_positive: int
    n_negative: int

    @property
    def z(self) -> float:
        return abs(self.difference) / self.standard_error if self.standard_error > 0 else 0.0

    @property
    def correlated(self) -> bool:
        return self.z > DIRECTION_Z and abs(self.difference) > DIRECTION_MIN_RAD

    def to_mapping(self) -> dict[str, Any]:
        return {
            "joint": self.joint,
            "correlated": self.correlated,
            "difference_deg": math.degrees(self.difference),
            "difference_se_deg": math.degrees(self.standard_error),
            "apparent_latency_s": self.slope,
            "frames_positive": self.n_positive,
            "frames_negative": self.n_negative,
        }


@dataclass(frozen=True)
class SweepResiduals:
    """Per frame with inlier detections: the sweep joint's velocity and apparent error.

    ``apparent`` (F',) [rad] is the error of the sweep joint's value that best
    explains the frame's residuals (least squares along the residuals'
    derivative w.r.t. that joint): ``r ~ e * apparent``. With image stamps
    late by L, ``apparent ~ L * velocity``.
    """

    joint: str
    source: str
    frames: np.ndarray  # (F',) rows of the frame table
    velocity: np.ndarray  # (F',) [rad/s]
    apparent: np.ndarray  # (F',) [rad]

    def direction_check(self) -> DirectionCheck | None:
        """None when too few frames sweep in either direction (faster than MIN_SWEEP_RATE)."""
        positive = self.velocity > MIN_SWEEP_RATE
        negative = self.velocity < -MIN_SWEEP_RATE
        if positive.sum() < 3 or negative.sum() < 3:
            return None
        a, b = self.apparent[positive], self.apparent[negative]
        se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        v = self.velocity
        slope = float(v @ self.apparent / (v @ v)) if v @ v > 0 else 0.0
        return DirectionCheck(
            self.joint, float(a.mean() - b.mean()), se, slope, int(len(a)), int(len(b))
        )


def sweep_residuals(problem: CalibrationProblem, x: np.ndarray) -> SweepResiduals | None:
    """The sweep joint's apparent error per frame at offsets ``x`` (K,), or None when
    no joint velocity is known (a single frame, no stream and no joint columns)."""
    bound = problem.bound
    velocity, source = frame_velocities(bound)
    joint = sweep_joint(bound, velocity)
    if joint is None:
        return None
    x = np.asarray(x, dtype=float)
    robot, dataset = bound.robot, bound.dataset
    joints = bound.joints or {
        k: v for k, v in dataset.frames.joints.items() if k in robot.joint_names
    }
    unit = {joint: np.ones(len(dataset.frames))}
    R_world_imu = quaternions_to_matrices(bound.quaternions, len(dataset.frames))
    full = bound.poses.full(x) if isinstance(bound.poses, HeldPoseFunction) else x
    d_pose = pose_rate(bound, joints, R_world_imu, full, unit)  # per rad of the sweep joint
    residuals, blocks, valid, _ = problem._blocks(x)
    e = np.einsum("ijn,nj->ni", blocks, d_pose[problem.pose_index, 0])  # (N, 2)
    e[~valid] = 0.0
    frames = problem.pose_index
    numerator = np.bincount(frames, np.sum(e * residuals, axis=1), len(dataset.frames))
    denominator = np.bincount(frames, np.sum(e * e, axis=1), len(dataset.frames))
    rows = np.flatnonzero(denominator > 0)
    return SweepResiduals(
        joint, source, rows, velocity[joint][rows], numerator[rows] / denominator[rows]
    )


# ------------------------------------------------------------------ the estimate


#: Beyond this standard error [s] the data does not determine the time offset
#: (a stop-and-go session: the joints hardly move while images are taken).
MAX_TIME_OFFSET_SE = 0.005
#: The time offset is determined only if moving it MAX_TIME_OFFSET_SE either way
#: from the estimate raises the sum of squared residuals by this much (in units
#: of the noise variance, a chi-square of 1 dof: 25 = 5 sigma). The standard
#: error alone can mislead: in a stop-and-go recording the cost is flat while
#: the joints stand still around each image, and the estimate ends on the edge
#: of that plateau, where the joints start to move and the local slope is steep.
MIN_PROFILE_RISE = 25.0


def profile_rise(
    problem: CalibrationProblem,
    x: np.ndarray,
    delta: float,
    *,
    loss: str = "linear",
    f_scale: float | None = None,
) -> tuple[float, float]:
    """How much the fit's objective on ``problem`` (a :func:`time_offset_problem`) rises
    when the time offset in ``x`` moves by ``-delta`` and ``+delta`` [s], the offsets
    held, in units of the residuals' robust noise variance at ``x``.

    The objective is the one the fit minimised: ``loss`` at scale ``f_scale`` (least
    squares for ``'linear'``). Plain squares would let false detections metres off
    decide it: their large residuals change more with a shifted time than the
    inliers' do, and the rise could come out hugely negative at a true minimum."""

    def objective(r: np.ndarray) -> float:
        if loss == "linear" or f_scale is None:
            return float(r @ r)
        return robust_sum(r, loss, f_scale)

    residuals = problem.residuals(x)
    sigma2 = noise_sigma(residuals.reshape(-1, 2)) ** 2
    base = objective(residuals)
    rises = []
    for sign in (-1.0, 1.0):
        shifted = np.array(x, dtype=float)
        shifted[-1] += sign * delta
        rises.append((objective(problem.residuals(shifted)) - base) / sigma2)
    # back at x: the pose function caches the last time offset
    problem.residuals(x)
    return rises[0], rises[1]


@dataclass(frozen=True)
class TimeOffset:
    """The time offset of a calibration: estimated, fixed, or not estimable, and why.

    ``value`` [s] is what the calibration used (``stamp + value`` is the
    exposure); ``standard_error`` [s] when estimated. ``start`` [s]: the value
    the offsets were first fitted at, ``offsets_at_start`` [rad] that fit (the
    offsets a calibration without latency estimation gives). ``joint``: the
    uncertainty of the joint fit over ``(offsets, time_offset)`` when estimated
    (its offsets' block is the offsets' reported covariance; not in calibration.yaml).
    """

    value: float
    estimated: bool
    message: str
    standard_error: float | None = None
    start: float = 0.0
    offsets_at_start: dict[str, float] | None = None
    iterations: int = 0
    before: SweepResiduals | None = None
    after: SweepResiduals | None = None
    joint: Uncertainty | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def direction_before(self) -> DirectionCheck | None:
        return None if self.before is None else self.before.direction_check()

    @property
    def direction_after(self) -> DirectionCheck | None:
        return None if self.after is None else self.after.direction_check()

    def direction_message(self) -> str | None:
        """A warning when the final residuals still depend on the sweep direction."""
        check = self.direction_after
        if check is None or not check.correlated:
            return None
        return (
            f"WARNING: the residuals correlate with the sweep direction: frames turning "
            f"'{check.joint}' one way read it {math.degrees(check.difference):+.3f} deg off from "
            f"frames turning the other way ({check.z:.0f} s.e.), as if the image stamps were "
            f"{1000 * check.slope:+.1f} ms late beyond the time offset used; "
            + (
                "the time offset is not modelled well (check the stamps' clock)"
                if self.estimated
                else "calibrate without --time-offset to estimate it"
                if self.after is not None and self.after.source == "joints.csv"
                else "record the joints as a stream (dataset v2 joints.csv) so that the "
                "latency can be estimated"
            )
        )

    def to_mapping(self) -> dict[str, Any]:
        before, after = self.direction_before, self.direction_after
        return {
            "estimated": self.estimated,
            "message": self.message,
            "start_s": self.start,
            "offsets_at_start_deg": None
            if self.offsets_at_start is None
            else {k: math.degrees(v) for k, v in self.offsets_at_start.items()},
            "iterations": self.iterations,
            "velocity_source": None if self.after is None else self.after.source,
            "direction_before": None if before is None else before.to_mapping(),
            "direction_after": None if after is None else after.to_mapping(),
        }


def shown_sweeps(
    problem: CalibrationProblem, x: np.ndarray, latency: TimeOffset
) -> tuple[SweepResiduals | None, SweepResiduals | None]:
    """The residuals against the sweep velocity (before, after) on ``problem``'s
    inliers: at ``x``, and for an estimated time offset at its start with the
    offsets fitted there (``ipmcal report`` rebuilds the same)."""
    after = sweep_residuals(problem, x)
    at_start = latency.offsets_at_start
    if not latency.estimated or not at_start or list(at_start) != list(problem.offsets):
        return after, after
    bound = problem.bound
    first = CalibrationProblem.build(
        bind(
            bound.dataset,
            bound.robot,
            float(latency.start),
            track=bound.track,
            held=bound.held,
            rebinding=True,
        ),
        rule=problem.rule,
        residual=problem.residual_kind,
        outlier_x=problem.outlier_x,
    )
    return sweep_residuals(first, np.array(list(at_start.values()))), after
