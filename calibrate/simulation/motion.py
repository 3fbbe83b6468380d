"""The robot's true motion over a session: the frames' exposure stamps and the true
joint angles, one set per frame or a continuous trajectory on a joint stream's clock.

The neck sweeps (:func:`calibrate.simulation.sweep.neck_sweep`, or a plan's
trajectory), the legs and arms stand at the stance with a little noise, and the
lean protocol moves the hips or waist (:func:`calibrate.simulation.lean.add_lean`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from calibrate.simulation.joints import STANCES
from calibrate.simulation.lean import add_lean
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.sweep import SweepCurve, continuous_sweep, neck_sweep
from robot_description.model import RobotModel

#: A plan's joints: the (F,) times since the first frame [s] -> true angles [rad] by joint.
JointTrajectory = Callable[[np.ndarray], Mapping[str, np.ndarray]]


@dataclass(frozen=True)
class StreamJoints:
    """The true joints on a joint stream's clock: ``stamps`` (M,) [s], ``joints`` (M,) [rad];
    ``motion``: the same trajectory at any times (a rolling shutter's rows need them)."""

    stamps: np.ndarray
    joints: dict[str, np.ndarray]
    motion: ContinuousMotion | None = None


def exposure_stamps(settings: SimulationSettings, rng: np.random.Generator) -> np.ndarray:
    """(F,) the frames' exposure times [s]: every ``frame_interval`` after ``settle_time``.

    With a joint stream (``latency`` set) the exposures are not locked to the joint
    clock: +-1 ms of jitter (a camera's frame timing), so the frames fall anywhere
    between two joint samples.
    """
    n = settings.n_frames
    stamps = settings.settle_time + settings.frame_interval * np.arange(n)
    if settings.latency is not None:
        stamps = stamps + rng.uniform(-1e-3, 1e-3, n)
    return stamps


def session_joints(
    robot: RobotModel,
    settings: SimulationSettings,
    stamps: np.ndarray,
    rng: np.random.Generator,
    trajectory: JointTrajectory | None = None,
    cameras: tuple[int, ...] = (0,),
) -> tuple[dict[str, np.ndarray], StreamJoints | None]:
    """The true joints at the exposure ``stamps`` (F,) [rad], and on the joint stream's
    clock (None without a stream: ``settings.latency`` None).

    ``trajectory``: the joints it names follow it instead of the neck sweep;
    ``cameras``: indices into ``robot.camera_names`` whose views the sweep covers.
    """
    if settings.latency is None:
        return frame_joints(robot, settings, stamps, rng, trajectory, cameras), None
    return continuous_joints(robot, settings, stamps, rng, trajectory, cameras)


def frame_joints(
    robot: RobotModel,
    settings: SimulationSettings,
    stamps: np.ndarray,
    rng: np.random.Generator,
    trajectory: JointTrajectory | None = None,
    cameras: tuple[int, ...] = (0,),
) -> dict[str, np.ndarray]:
    """True joints at the (F,) ``stamps``, drawn afresh per frame: the stance plus
    ``joint_noise``, the sweep with its per-frame jitter (or ``trajectory``), the lean."""
    n = len(stamps)
    stance_values = STANCES.get(robot.tree.name, {})
    true_joints = {
        name: stance_values.get(name, 0.0) + rng.normal(0.0, settings.joint_noise, n)
        for name in robot.joint_names
        if name not in robot.config.fixed_joints
    }
    if trajectory is None:
        true_joints.update(neck_sweep(robot, n, rng, true_joints, cameras=cameras))
    else:
        true_joints.update(
            {k: np.asarray(v, dtype=float) for k, v in trajectory(stamps - stamps[0]).items()}
        )
    add_lean(robot, settings, true_joints, stamps - stamps[0])
    return true_joints


def continuous_joints(
    robot: RobotModel,
    settings: SimulationSettings,
    stamps: np.ndarray,
    rng: np.random.Generator,
    trajectory: JointTrajectory | None = None,
    cameras: tuple[int, ...] = (0,),
) -> tuple[dict[str, np.ndarray], StreamJoints]:
    """True joints at the exposure ``stamps`` (F,) and on the joint stream's clock.

    One continuous trajectory (the serpentine without per-sample jitter: a
    back-and-forth sweep at constant speed; legs and arms at the stance with a
    per-session error; or ``trajectory``, a plan) sampled at the frames and at
    ``joint_rate`` from 1 s before the first exposure to 1 s after the last image
    stamp (the grid at a random phase, so frames fall between samples). The
    stream's ``motion`` gives the same trajectory at any other time.
    """
    step = 1.0 / settings.joint_rate
    first = stamps[0] - 1.0 + rng.uniform(0.0, step)
    last = stamps[-1] + max(settings.latency or 0.0, 0.0) + 1.0
    stream_stamps = first + step * np.arange(int(math.ceil((last - first) / step)) + 1)
    times = np.concatenate([stamps, stream_stamps])
    stance_values = STANCES.get(robot.tree.name, {})
    standing = {
        name: stance_values.get(name, 0.0) + rng.normal(0.0, settings.joint_noise)
        for name in robot.joint_names
        if name not in robot.config.fixed_joints
    }
    sweep = None
    if trajectory is None:
        at_start = {name: np.full(2, value) for name, value in standing.items()}
        sweep = continuous_sweep(robot, settings.n_frames, rng, at_start, len(times), cameras)
    motion = ContinuousMotion(robot, settings, float(stamps[0]), standing, trajectory, sweep)
    sampled = motion(times)
    n = len(stamps)
    frames = {k: v[:n] for k, v in sampled.items()}
    return frames, StreamJoints(stream_stamps, {k: v[n:] for k, v in sampled.items()}, motion)


@dataclass(frozen=True)
class ContinuousMotion:
    """The true joints of a continuous session as a function of time: the joints
    standing at ``standing`` (name -> [rad]), the neck sweep (or ``trajectory``, a
    plan) over the session from ``start`` [s], the lean protocol's hips or waist.
    ``sweep``: the neck sweep (None with a ``trajectory``)."""

    robot: RobotModel
    settings: SimulationSettings
    start: float
    standing: dict[str, float]
    trajectory: JointTrajectory | None = None
    sweep: SweepCurve | None = None

    def __call__(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Joint name -> (T,) true angle [rad] at ``times`` (T,) [s]."""
        times = np.asarray(times, dtype=float)
        stance = self._stance(len(times))
        if self.trajectory is None:
            assert self.sweep is not None
            stance.update(self.sweep((times - self.start) / self._span, stance))
        else:
            stance.update(self._planned(times))
        add_lean(self.robot, self.settings, stance, times - self.start)
        return stance

    @property
    def _span(self) -> float:
        return self.settings.frame_interval * self.settings.n_frames

    def _stance(self, n: int) -> dict[str, np.ndarray]:
        return {name: np.full(n, value) for name, value in self.standing.items()}

    def _planned(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """A plan's joints at ``times`` (held at its ends)."""
        moved = self.trajectory(np.clip(times - self.start, 0.0, None))  # type: ignore[misc]
        return {k: np.asarray(v, dtype=float) for k, v in moved.items()}
