"""The neck sweep: a serpentine of the camera over the ground ahead, row by row at
fixed depressions of its optical axis, within the joints' limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from calibrate.simulation.joints import joint_limits, sweep_joints
from robot_description.model import RobotModel


def feet_level_quaternions(robot: RobotModel, joints: dict[str, np.ndarray]) -> np.ndarray:
    """(F, 4) IMU orientations (x, y, z, w) of a robot standing with its left sole level."""
    kinematics = robot.torso_kinematics(robot.configuration(joints))
    R_sole_torso = np.swapaxes(kinematics.sole_rotations[0], -1, -2)
    return Rotation.from_matrix(R_sole_torso @ kinematics.R_torso_imu).as_quat()


def camera_depression(
    robot: RobotModel, joints: dict[str, np.ndarray], camera: int = 0
) -> np.ndarray:
    """(F,) angle of camera ``camera``'s optical axis below the horizon [rad], feet level."""
    n = len(next(iter(joints.values())))
    poses = robot.camera_poses(
        joints, feet_level_quaternions(robot, joints), cameras=np.full(n, camera)
    )
    return -np.arcsin(np.clip(poses.R_world_camera[:, 2, 2], -1.0, 1.0))


def neck_sweep(
    robot: RobotModel,
    n_frames: int,
    rng: np.random.Generator,
    stance: dict[str, np.ndarray],
    progress: np.ndarray | None = None,
    jitter: float = 0.01,
    cameras: tuple[int, ...] = (0,),
) -> dict[str, np.ndarray]:
    """(F,) sweep joint angles [rad]: a serpentine over the carpet, within joint limits.

    Yaw runs across +-72 deg (or the joint's limits) in rows; each row holds the
    camera's optical axis at one depression between 17 and 60 deg below the
    horizon, whatever the camera's mounting (the pitch joint's zero and sign
    are measured on the model). Other waist and head joints on the way to the
    camera wander slowly by a few degrees.

    ``progress`` (S,): where along the sweep, 0 .. 1, to sample it (default
    ``n_frames`` even steps); ``stance`` values then have S entries. ``jitter``
    [rad]: independent noise on every sample of yaw and pitch (0 for a
    continuous trajectory: the rows become a back-and-forth sweep at constant
    speed, as a joint stream records it). With several ``cameras`` (indices
    into ``robot.camera_names``) the rows cover each camera's 17..60 deg in
    turn (up to 6 rows per camera): a camera mounted lower looks at the carpet
    in the rows where the first one looks far.
    """
    serpentine = Serpentine.of(robot, n_frames, stance, cameras)
    s, t = _sweep_positions(n_frames, serpentine.rows, progress)
    yaw_noise = rng.normal(0.0, jitter, len(s))
    pitch_noise = rng.normal(0.0, jitter, len(s))
    phases = serpentine.draw_phases(rng)
    return serpentine.at(s, t, progress is not None, stance, phases, yaw_noise, pitch_noise)


def continuous_sweep(
    robot: RobotModel,
    n_frames: int,
    rng: np.random.Generator,
    stance: dict[str, np.ndarray],
    samples: int,
    cameras: tuple[int, ...] = (0,),
) -> SweepCurve:
    """The sweep of a continuous trajectory (no jitter) as a function of its progress.

    It draws from ``rng`` what :func:`neck_sweep` draws for ``samples`` samples
    without jitter (zero noise, then the wander phases), so the curve at those
    samples is :func:`neck_sweep`'s and the random numbers after it are unchanged.
    """
    serpentine = Serpentine.of(robot, n_frames, stance, cameras)
    for _ in range(2):  # the yaw's and the pitch's (zero) jitter
        rng.normal(0.0, 0.0, samples)
    return SweepCurve(serpentine, serpentine.draw_phases(rng))


@dataclass(frozen=True)
class Serpentine:
    """The sweep's geometry, before any random draw: its joints, the yaw's half range
    [rad], the rows and each row's depression of the first camera's axis [rad], and how
    the pitch joint sets that depression (``at_zero`` [rad] + ``slope`` per rad)."""

    yaw_name: str
    pitch_name: str
    others: tuple[str, ...]
    yaw_limit: float
    rows: int
    depression_levels: np.ndarray
    at_zero: float
    slope: float
    n_frames: int
    pitch_limits: tuple[float, float]
    wander_limits: dict[str, tuple[float, float]]

    @classmethod
    def of(
        cls,
        robot: RobotModel,
        n_frames: int,
        stance: dict[str, np.ndarray],
        cameras: tuple[int, ...],
    ) -> Serpentine:
        """The sweep of ``robot`` standing at ``stance`` (its first two samples)."""
        yaw_name, pitch_name, others = sweep_joints(robot)
        yaw_limit = _yaw_amplitude(robot, yaw_name)
        probe = {k: v[:2] for k, v in stance.items()}
        probe[pitch_name] = np.array([0.0, 0.1])
        at_zero, at_probe = camera_depression(robot, probe, cameras[0])
        slope = (at_probe - at_zero) / 0.1  # depression per pitch angle, about +-1
        rows = max(len(cameras), min(6 * len(cameras), n_frames // 20))
        lo, hi = joint_limits(robot, pitch_name)
        levels = _depression_levels(robot, probe, cameras, rows, at_zero, slope, (lo, hi))
        wander_limits = {name: joint_limits(robot, name) for name in others}
        return cls(
            yaw_name, pitch_name, others, yaw_limit, rows, levels, at_zero, slope, n_frames,
            (lo, hi), wander_limits,
        )  # fmt: skip

    def draw_phases(self, rng: np.random.Generator) -> list[np.ndarray]:
        """The wandering joints' random phases, three per joint [rad]."""
        return [rng.uniform(0.0, 2.0 * np.pi, 3) for _ in self.others]

    def at(
        self,
        s: np.ndarray,
        t: np.ndarray,
        continuous: bool,
        stance: dict[str, np.ndarray],
        phases: list[np.ndarray],
        yaw_noise: np.ndarray | float = 0.0,
        pitch_noise: np.ndarray | float = 0.0,
    ) -> dict[str, np.ndarray]:
        """The sweep joints [rad] at the positions ``s`` (S,) along the rows (row + phase)
        and progress ``t`` (S,); ``continuous``: the depression moves to the next row's
        level in the first tenth of a row instead of jumping."""
        row = np.minimum(s.astype(int), self.rows - 1)
        phase = s - row
        phase = np.where(row % 2 == 0, phase, 1.0 - phase)
        yaw = (2.0 * phase - 1.0) * self.yaw_limit + yaw_noise
        levels = self.depression_levels
        depression = levels[row]
        if continuous:
            blend = np.clip((s - row) / 0.1, 0.0, 1.0)
            previous = levels[np.maximum(row - 1, 0)]
            depression = previous + blend * (depression - previous)
        pitch = (depression - self.at_zero) / self.slope + pitch_noise
        lo, hi = self.pitch_limits
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            pitch = np.clip(pitch, lo, hi)
        sweep = {self.yaw_name: yaw, self.pitch_name: pitch}
        for name, phase_k in zip(self.others, phases, strict=True):
            sweep[name] = _wander(stance[name], t, phase_k, self.wander_limits[name])
        return sweep


@dataclass(frozen=True)
class SweepCurve:
    """A continuous sweep as a function of its progress: ``curve(progress, stance)`` gives
    the sweep joints [rad] at the (S,) progress values 0..1, the other joints standing
    at ``stance`` (name -> (S,) [rad])."""

    serpentine: Serpentine
    phases: list[np.ndarray]

    def __call__(
        self, progress: np.ndarray, stance: dict[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        serpentine = self.serpentine
        s, t = _sweep_positions(serpentine.n_frames, serpentine.rows, progress)
        return serpentine.at(s, t, True, stance, self.phases)


def _yaw_amplitude(robot: RobotModel, yaw_name: str) -> float:
    """The yaw's half range [rad]: 1.25 rad (72 deg), or less within the joint's limits."""
    yaw_lo, yaw_hi = joint_limits(robot, yaw_name)
    return min(1.25, -yaw_lo if yaw_lo < 0 else 1.25, yaw_hi if yaw_hi > 0 else 1.25)


def _depression_levels(
    robot: RobotModel,
    probe: dict[str, np.ndarray],
    cameras: tuple[int, ...],
    rows: int,
    at_zero: float,
    slope: float,
    limits: tuple[float, float],
) -> np.ndarray:
    """(rows,) depressions of the first camera's optical axis, one per row [rad]: every
    camera's 0.3..1.05 rad in turn, as far as the pitch joint's ``limits`` reach."""
    lo, hi = limits
    low, high = 0.3, 1.05
    if len(cameras) > 1:  # in the first camera's depression: every camera's 0.3..1.05 rad
        shifts = [float(camera_depression(robot, probe, c)[0] - at_zero) for c in cameras]
        low, high = low - max(shifts), high - min(shifts)
    if np.isfinite(lo) and np.isfinite(hi) and hi > lo:  # rows the joint can reach
        reach = sorted((at_zero + slope * lo, at_zero + slope * hi))
        low, high = max(low, reach[0]), min(high, reach[1])
        if high <= low:
            low = high = float(np.clip(0.5 * (low + high), *reach))
    return np.linspace(low, high, rows)


def _sweep_positions(
    n_frames: int, rows: int, progress: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """(S,) position along the rows (row index + phase within the row) and (S,) the
    sweep's progress 0..1 of each sample."""
    if progress is None:
        return np.linspace(0.0, rows, n_frames, endpoint=False), np.linspace(0.0, 1.0, n_frames)
    t = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)
    return np.minimum(t * rows, rows - 1e-9), t


def _wander(
    stance: np.ndarray, t: np.ndarray, phases: np.ndarray, limits: tuple[float, float]
) -> np.ndarray:
    """A joint's slow wander about ``stance`` at progress ``t``: three sines of the random
    ``phases``, +-0.1 rad, within the joint's ``limits``."""
    wander = sum(np.sin(2.0 * np.pi * (k + 1) * t + p) for k, p in enumerate(phases)) / 3.0
    lo, hi = limits
    return np.clip(stance + 0.1 * wander, lo, hi)
