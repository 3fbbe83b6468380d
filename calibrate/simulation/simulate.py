"""Simulated calibration sessions: the robot on the carpet sweeping its neck.

The simulated robot is the URDF *plus* a true set of offsets (``truth``). What
it records is what a real robot would: encoder readings that miss the true
neck angles by the neck offsets, an IMU mounted with the torso offsets, leg
joints with a little noise, and marker detections in a distorted camera.

Truth and record, per frame f at stamp t_f:

- true torso orientation ``R_world_torso(t)``: standing sway (a few tenths of
  a degree, plus a mean lean) from :func:`estimation.imu_sim.standing_sway`;
- the IMU is mounted as the augmented model's IMU frame at the true offsets,
  so ``R_world_imu = R_world_torso * R_torso_imu'(truth)``; the dataset gets
  either that orientation with EKF-like noise (``orientation='frames'``) or
  raw gyro/accel samples of it (``orientation='imu'``, a BMI088);
- encoders: ``recorded = true - offset`` for offset joints, plus noise;
- the true camera pose is the augmented model at the truth with the noise-free
  record, so calibration can only recover the truth up to that noise.

Detections are either projections of the marker centres plus pixel noise, or
(``render=True``) markers found by the real ArUco detector in images rendered
through the exact camera model.

False detections (``false_kind``, ``false_positive_rate`` = the fraction of
*all* detections that are false) are applied to either kind of detection, the
way a real ArUco detector errs:

- ``random``: a valid id at a random point where the carpet is seen, more than
  0.3 m from its marker (the paper's false detections); added;
- ``wrong-id``: a real detection (pixel, corners, noise) decoded as another
  carpet id, a bit error. Each marker has one confusable id (nearest in Hamming
  distance, 90 % of its misreads; the next nearest the rest) and its own misread
  probability (heavy-tailed over markers, at most 50 % while F allows), so the
  misreads of marker A form a tight cluster at A's true position under id B, a
  second cluster for B that the per-marker k-sigma rule does not see as a
  tail. Replaces the detection;
- ``duplicate``: a ghost, as a reflection in the camera's cover window makes: a
  second detection of a visible marker in the same frame under the same id,
  displaced by one session-wide image offset (5..30 px, +-30 % per frame),
  its quad rescaled by 0.9..1.1, fresh pixel noise. Added; close enough to the
  real one to stay inside the marker's spread before calibration;
- ``mix``: a third of each.

``Simulation.false_mask`` and ``detection_kinds`` record which detections are
false (for tests); the dataset written to disk does not.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calibrate.exceptions import CalibrationError
from calibrate.session.dataset import (
    Dataset,
    Detections,
    FrameTable,
    Placement,
    default_image_paths,
)
from calibrate.session.joint_stream import JointStream
from calibrate.session.writer import write_dataset
from calibrate.simulation.imaging import Exposure
from calibrate.targets.carpet.layout import Carpet, default_carpet, marker_bits, marker_corners
from estimation.imu_sim import ImuSpec, mounted, simulate_imu, standing_sway
from ipm.camera import CameraModel
from ipm.ground import ground_to_pixels
from robot_description.model import CameraPoses, RobotModel
from robot_description.offsets import JOINT_PREFIX, write_offsets
from robot_description.plumbing.files import atomic_path, output_folder
from robot_description.urdf import BUNDLED_ROBOTS

log = logging.getLogger(__name__)

#: A kid-size robot's standing pose: knees bent, feet flat [rad].
STANCES: dict[str, dict[str, float]] = {
    "kidsize": {
        "l_hip_pitch": -0.3, "l_knee": 0.6, "l_ankle_pitch": -0.3,
        "r_hip_pitch": -0.3, "r_knee": 0.6, "r_ankle_pitch": -0.3,
        "l_shoulder_roll": 0.15, "r_shoulder_roll": -0.15,
    },
}  # fmt: skip

#: The paper's offsets (section 4: torso roll 7 deg, camera yaw 1.4 deg) plus small others [deg].
PAPER_TRUTH_DEG = {
    "torso_roll": 7.0,
    "torso_pitch": -1.2,
    "neck_roll": 0.6,
    "neck_pitch": 0.9,
    "neck_yaw": 1.4,
    # a robot without a neck: the same rotations on the camera mount
    "camera_roll": 0.6,
    "camera_pitch": 0.9,
    "camera_yaw": 1.4,
}


def default_camera() -> CameraModel:
    """A 640x480 kid-size robot camera, 67 deg horizontal FOV, noticeable barrel distortion."""
    return CameraModel(
        width=640,
        height=480,
        camera_matrix=np.array([[480.0, 0.0, 319.5], [0.0, 480.0, 239.5], [0.0, 0.0, 1.0]]),
        distortion_model="plumb_bob",
        distortion=np.array([-0.25, 0.08, 0.0005, -0.0003, -0.01]),
    )


#: Periods of the lean protocol's forward bow and side lean [s]: slow against the
#: neck's rows, and not in step with each other.
LEAN_PERIODS_S = (17.0, 11.0)
#: The largest bow or side lean the simulator accepts [deg].
LEAN_LIMIT_DEG = 60.0

#: The kinds of false detection the simulator makes (see the module docstring).
FALSE_KINDS = ("wrong-id", "random", "duplicate", "mix")


@dataclass(frozen=True)
class SimulationSettings:
    """What to simulate. Angles [rad] unless named ``_deg``; times [s]."""

    n_frames: int = 600
    render: bool = False
    noise_px: float = 0.5
    false_positive_rate: float = 0.0  # fraction of all detections that are false, [0, 1)
    orientation: str = "frames"
    seed: int = 0
    frame_interval: float = 0.1
    settle_time: float = 5.0
    imu_rate: float = 200.0
    sway_deg: float = 0.4
    lean_deg: tuple[float, float] = (0.3, 1.5)  # mean torso roll, pitch
    #: The lean protocol (None: stand still): (forward bow, side lean) amplitudes [deg].
    #: During the sweep the torso bows forward 0..bow (a 17 s cosine) and leans
    #: +-side sideways (an 11 s sine), moved by the hip (or waist) joints with the
    #: feet flat: :func:`lean_joints`. It makes a yaw offset about the torso's z
    #: separable from the placement's yaw (docs/field.md).
    lean_sweep_deg: tuple[float, float] | None = None
    joint_noise: float = 0.003  # true legs/arms around the stance
    encoder_noise: float = 0.0015  # recorded vs true
    orientation_noise_deg: float = 0.05  # 'frames': per-frame error of the robot's filter
    min_side_px: float = 12.0
    placement: Placement = field(default_factory=Placement)
    false_kind: str = "random"  # one of FALSE_KINDS
    #: None: no joint stream (dataset v1, joints in frames.csv). A number [s]: a
    #: continuous sweep recorded as joints.csv at ``joint_rate``, with image stamps
    #: late by this much (the dataset's true time offset is its negative)
    latency: float | None = None
    joint_rate: float = 200.0  # [Hz] of joints.csv

    def __post_init__(self) -> None:
        if self.latency is not None and not abs(self.latency) < 1.0:  # also refuses NaN
            raise CalibrationError(f"simulate: --latency must be within +-1 s, got {self.latency}")
        if not (math.isfinite(self.joint_rate) and self.joint_rate >= 10.0):
            raise CalibrationError(
                f"simulate: --joint-rate must be at least 10 Hz, got {self.joint_rate}"
            )
        if self.n_frames < 1:
            raise CalibrationError(f"simulate: --frames must be >= 1, got {self.n_frames}")
        if self.orientation not in ("frames", "imu"):
            raise CalibrationError(
                f"simulate: orientation must be 'frames' or 'imu', got {self.orientation!r}"
            )
        if not 0.0 <= self.false_positive_rate < 1.0:  # also refuses NaN
            raise CalibrationError(
                f"simulate: --false-frac must be in [0, 1), got {self.false_positive_rate}"
            )
        if self.false_kind not in FALSE_KINDS:
            raise CalibrationError(
                f"simulate: --false-kind must be one of {', '.join(FALSE_KINDS)}, "
                f"got {self.false_kind!r}"
            )
        if self.noise_px < 0:
            raise CalibrationError(f"simulate: --noise-px must be >= 0, got {self.noise_px}")
        if self.lean_sweep_deg is not None:
            bow, side = self.lean_sweep_deg
            if not (0.0 <= bow <= LEAN_LIMIT_DEG and 0.0 <= side <= LEAN_LIMIT_DEG):
                raise CalibrationError(
                    f"simulate: --lean BOW,SIDE must be within 0..{LEAN_LIMIT_DEG:g} deg each, "
                    f"got {bow:g},{side:g}"
                )


@dataclass(frozen=True)
class Simulation:
    """A simulated session: the dataset, the truth [rad], the true camera poses.

    ``false_mask`` (N,) bool and ``detection_kinds`` (N,) str (``"true"`` or a
    kind of FALSE_KINDS but ``"mix"``) are aligned with ``dataset.detections``;
    ``n_false = false_mask.sum()``. Neither is written to disk.
    """

    dataset: Dataset
    truth: dict[str, float]
    true_poses: CameraPoses
    images: list[np.ndarray] | None
    n_false: int
    false_mask: np.ndarray
    detection_kinds: np.ndarray


def random_truth(
    offsets: tuple[str, ...], max_deg: float, rng: np.random.Generator
) -> dict[str, float]:
    """Offsets drawn uniformly in +-max_deg [deg] -> [rad]."""
    return {name: math.radians(rng.uniform(-max_deg, max_deg)) for name in offsets}


def paper_truth(offsets: tuple[str, ...]) -> dict[str, float]:
    """The paper-like truth for the named offsets [rad] (0 for offsets it does not name)."""
    from robot_description.offsets import split_camera

    # a camera's mount offsets (top/camera_roll) take the camera_* values
    return {
        name: math.radians(PAPER_TRUTH_DEG.get(split_camera(name)[1], 0.0)) for name in offsets
    }


def torso_axis(robot: RobotModel, joint_name: str) -> np.ndarray:
    """(3,) the axis of joint ``joint_name`` in the torso frame (at the zero posture)."""
    joint = robot.tree.joints[joint_name]
    rotation, _ = robot.tree.placement_between(robot.config.torso_frame, joint.child)
    return rotation @ joint.axis


def sweep_joints(robot: RobotModel) -> tuple[str, str, tuple[str, ...]]:
    """The joints that point the camera: (yaw, pitch, others).

    The neck joints where the config names them; otherwise, on the path from
    the soles' common ancestor to the camera (waist and head joints, not the
    legs), the joint about the torso's z nearest the camera for yaw and the
    one about y nearest the camera for pitch. ``others`` are the remaining
    revolute joints on that path: the simulator moves them a little too.
    """
    tree, config = robot.tree, robot.config
    ancestor = tree.common_ancestor(*config.sole_frames)
    _, down = tree.joints_between(ancestor, config.camera_frame)
    moving = [j for j in down if j.type in ("revolute", "continuous")]

    def nearest(axis: int) -> str | None:
        names = [j.name for j in moving if abs(torso_axis(robot, j.name)[axis]) > 0.9]
        return names[-1] if names else None

    yaw = config.neck_yaw_joint or nearest(2)
    pitch = config.neck_pitch_joint or nearest(1)
    if yaw is None or pitch is None:
        raise CalibrationError(
            f"simulate: no joints to sweep the camera with: between '{ancestor}' and "
            f"'{config.camera_frame}' the revolute joints are {[j.name for j in moving]} "
            "(a yaw joint about z and a pitch joint about y are needed)"
        )
    others = tuple(j.name for j in moving if j.name not in (yaw, pitch))
    return yaw, pitch, others


def waist_joints(robot: RobotModel) -> list[str]:
    """Moving joints between the soles' common ancestor and the torso (a waist below
    the IMU): when they move, the torso turns while the feet stay flat."""
    tree, config = robot.tree, robot.config
    ancestor = tree.common_ancestor(*config.sole_frames)
    up, down = tree.joints_between(ancestor, config.torso_frame)
    return [j.name for j in up + down if j.type in ("revolute", "continuous", "prismatic")]


def joint_limits(robot: RobotModel, name: str) -> tuple[float, float]:
    """(lower, upper) position limits of joint ``name`` [rad]; +-inf for a continuous
    joint (Pinocchio's limits there bound cos/sin, not the angle)."""
    model = robot.plain_model
    joint = model.joints[model.getJointId(name)]
    if joint.nq == 2:
        return -np.inf, np.inf
    return model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]


def lean_joints(
    robot: RobotModel, stance: Mapping[str, float] | None = None
) -> dict[str, tuple[float, float]]:
    """The joints that lean the torso, feet flat: joint -> (angle per radian of forward
    bow, angle per radian of side lean toward +y).

    A robot with a waist below the torso (:func:`waist_joints`) leans with the
    waist joints about the torso's y (bow) and x (side), the legs unmoved. Any
    other robot leans at the hips: on each leg the first joint from the torso
    about its y (hip pitch) and about its x (hip roll); the leg below the hip,
    and so the foot, keeps its attitude in the world while the torso turns
    above it. Both hips rolling alike turn the torso about two parallel axes a
    hip width apart, so the side lean leaves one sole above the other (by hip
    width x sin(lean)); the simulator stands the robot on its feet centre, as
    calibration does, so both agree. The gains (about +-1) and their signs are
    measured on the model at ``stance`` (default the robot's standing pose):
    the torso's z axis in the sole frame moves toward +x per bow, +y per side.
    """
    tree, config = robot.tree, robot.config
    stance = dict(STANCES.get(robot.tree.name, {}) if stance is None else stance)

    def aligned(joint_name: str, axis: int) -> float:
        return abs(torso_axis(robot, joint_name)[axis])

    waist = [n for n in waist_joints(robot) if tree.joints[n].type in ("revolute", "continuous")]
    chosen: list[tuple[str, int, int]] = []  # (joint, sole, axis)
    if waist:
        for axis in (1, 0):
            names = [n for n in waist if aligned(n, axis) > 0.9]
            if names:
                chosen.append((names[-1], 0, axis))
    else:
        for s, sole in enumerate(config.sole_frames):
            _, down = tree.joints_between(config.torso_frame, sole)
            moving = [j.name for j in down if j.type in ("revolute", "continuous")]
            for axis in (1, 0):
                names = [n for n in moving if aligned(n, axis) > 0.9]
                if names:
                    chosen.append((names[0], s, axis))
    axes = {axis for _, _, axis in chosen}
    if axes != {0, 1}:
        raise CalibrationError(
            f"simulate: --lean: no {'hip' if not waist else 'waist'} joints about the torso's "
            f"{' and '.join('xy'[a] for a in (0, 1) if a not in axes)} axis to lean with "
            f"(looked at {waist or 'the joints from the torso to the soles'})"
        )
    base = {n: stance.get(n, 0.0) for n in robot.joint_names if n not in config.fixed_joints}
    step = 1e-3
    columns = {n: np.full(1 + len(chosen), v) for n, v in base.items()}
    for k, (name, _, _) in enumerate(chosen):
        columns[name][1 + k] += step
    soles = robot.torso_kinematics(robot.configuration(columns)).sole_rotations  # R_torso_sole
    gains: dict[str, tuple[float, float]] = {}
    for k, (name, s, axis) in enumerate(chosen):
        z0, z1 = soles[s, 0, 2, :], soles[s, 1 + k, 2, :]  # the torso's z in the sole frame
        moved = 0 if axis == 1 else 1  # a turn about y moves it along x (bow), about x along y
        rate = (z1[moved] - z0[moved]) / step
        if abs(rate) < 0.5:
            raise CalibrationError(
                f"simulate: --lean: joint '{name}' hardly leans the torso ({rate:.2f} per rad)"
            )
        bow, side = gains.get(name, (0.0, 0.0))
        gains[name] = (1.0 / rate, side) if axis == 1 else (bow, 1.0 / rate)
    return {name: (float(b), float(d)) for name, (b, d) in gains.items()}


def lean_angles(
    settings: SimulationSettings, since_first: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(forward bow, side lean) [rad] of the lean protocol at ``since_first`` (T,) seconds
    after the first frame: 0 before it (the robot settles upright), then the bow
    ``B (1 - cos(2 pi t / 17 s)) / 2`` (0..B, forward only, as a robot bows) and the
    side lean ``S sin(2 pi t / 11 s)`` (+-S)."""
    t = np.clip(np.asarray(since_first, dtype=float), 0.0, None)
    if settings.lean_sweep_deg is None:
        return np.zeros_like(t), np.zeros_like(t)
    bow, side = (math.radians(v) for v in settings.lean_sweep_deg)
    bow_period, side_period = LEAN_PERIODS_S
    return (
        bow * 0.5 * (1.0 - np.cos(2.0 * np.pi * t / bow_period)),
        side * np.sin(2.0 * np.pi * t / side_period),
    )


def _add_lean(
    robot: RobotModel,
    settings: SimulationSettings,
    joints: dict[str, np.ndarray],
    since_first: np.ndarray,
) -> None:
    """Move ``joints`` ((T,) true angles at ``since_first``) by the lean protocol, in place
    (within the joints' limits: the torso then leans less, as the FK says)."""
    if settings.lean_sweep_deg is None:
        return
    bow, side = lean_angles(settings, since_first)
    gains = lean_joints(robot)
    for name, (per_bow, per_side) in gains.items():
        joints[name] = np.clip(
            joints[name] + per_bow * bow + per_side * side, *joint_limits(robot, name)
        )
    # the head takes the bow back (as much of it as lies along the head's yaw): the camera
    # keeps about the standing sweep's view of the ground (a 30 deg bow on a 60 deg look
    # down would see the robot's own feet)
    yaw_name, pitch_name, _ = sweep_joints(robot)
    if pitch_name not in gains and pitch_name in joints:
        about_y = float(torso_axis(robot, pitch_name)[1])
        along = np.cos(joints[yaw_name]) if yaw_name in joints and yaw_name not in gains else 1.0
        joints[pitch_name] = np.clip(
            joints[pitch_name] - along * bow / about_y, *joint_limits(robot, pitch_name)
        )


def _lean_torso_track(
    robot: RobotModel,
    settings: SimulationSettings,
    stance_values: Mapping[str, float],
    first: float,
    duration: float,
) -> Callable[[np.ndarray], Rotation]:
    """``t -> R_stance_torso(t)``: the torso's turn by the lean at the hips (stamps t
    [s]), from the FK of the noise-free stance with the lean's joints, relative to
    the stance itself (so a robot standing still keeps its attitude). The legs'
    attitude in the world stays: ``R_world_torso = R_world_torso0 R_stance_torso``."""
    from scipy.spatial.transform import Slerp

    grid = np.arange(0.0, duration + 0.05, 0.05)
    joints = {
        n: np.full(len(grid), stance_values.get(n, 0.0))
        for n in robot.joint_names
        if n not in robot.config.fixed_joints
    }
    _add_lean(robot, settings, joints, grid - first)
    soles = robot.torso_kinematics(robot.configuration(joints)).sole_rotations[0]
    R_sole_torso = Rotation.from_matrix(np.swapaxes(soles, -1, -2))
    track = Slerp(grid, R_sole_torso[0].inv() * R_sole_torso)
    return lambda t: track(np.clip(t, grid[0], grid[-1]))


def _feet_level_quaternions(robot: RobotModel, joints: dict[str, np.ndarray]) -> np.ndarray:
    """(F, 4) IMU orientations of a robot standing with its left sole level."""
    kinematics = robot.torso_kinematics(robot.configuration(joints))
    R_sole_torso = np.swapaxes(kinematics.sole_rotations[0], -1, -2)
    return Rotation.from_matrix(R_sole_torso @ kinematics.R_torso_imu).as_quat()


def feet_to_torso_track(
    robot: RobotModel, joints: dict[str, np.ndarray], x: np.ndarray, stamps: np.ndarray
):  # noqa: ANN201
    """``t -> R_sole_torso(t)`` (scipy Rotation) interpolated between frames, or None
    when no joint lies between the feet and the torso (the torso is the legs' root)."""
    if not waist_joints(robot):
        return None
    from scipy.spatial.transform import Slerp

    kinematics = robot.torso_kinematics(robot.configuration(joints, x))
    R_sole_torso = Rotation.from_matrix(np.swapaxes(kinematics.sole_rotations[0], -1, -2))
    if len(stamps) == 1:
        return lambda t: Rotation.from_quat(np.tile(R_sole_torso.as_quat(), (np.size(t), 1)))
    slerp = Slerp(stamps, R_sole_torso)
    return lambda t: slerp(np.clip(t, stamps[0], stamps[-1]))


def _depression(robot: RobotModel, joints: dict[str, np.ndarray], camera: int = 0) -> np.ndarray:
    """(F,) angle of camera ``camera``'s optical axis below the horizon [rad], feet level."""
    n = len(next(iter(joints.values())))
    poses = robot.camera_poses(
        joints, _feet_level_quaternions(robot, joints), cameras=np.full(n, camera)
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
    yaw_name, pitch_name, others = sweep_joints(robot)

    yaw_lo, yaw_hi = joint_limits(robot, yaw_name)
    yaw_limit = min(1.25, -yaw_lo if yaw_lo < 0 else 1.25, yaw_hi if yaw_hi > 0 else 1.25)
    probe = {k: v[:2] for k, v in stance.items()}
    probe[pitch_name] = np.array([0.0, 0.1])
    at_zero, at_probe = _depression(robot, probe, cameras[0])
    slope = (at_probe - at_zero) / 0.1  # depression per pitch angle, about +-1
    rows = max(len(cameras), min(6 * len(cameras), n_frames // 20))
    lo, hi = joint_limits(robot, pitch_name)
    low, high = 0.3, 1.05
    if len(cameras) > 1:  # in the first camera's depression: every camera's 0.3..1.05 rad
        shifts = [float(_depression(robot, probe, c)[0] - at_zero) for c in cameras]
        low, high = low - max(shifts), high - min(shifts)
    if np.isfinite(lo) and np.isfinite(hi) and hi > lo:  # rows the joint can reach
        reach = sorted((at_zero + slope * lo, at_zero + slope * hi))
        low, high = max(low, reach[0]), min(high, reach[1])
        if high <= low:
            low = high = float(np.clip(0.5 * (low + high), *reach))
    depression_levels = np.linspace(low, high, rows)
    if progress is None:
        s = np.linspace(0.0, rows, n_frames, endpoint=False)
        t = np.linspace(0.0, 1.0, n_frames)
    else:
        t = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)
        s = np.minimum(t * rows, rows - 1e-9)
    count = len(s)
    row = np.minimum(s.astype(int), rows - 1)
    phase = s - row
    phase = np.where(row % 2 == 0, phase, 1.0 - phase)
    yaw = (2.0 * phase - 1.0) * yaw_limit + rng.normal(0.0, jitter, count)
    depression = depression_levels[row]
    if progress is not None:  # continuous: to the next row's level in the first tenth of it
        blend = np.clip((s - row) / 0.1, 0.0, 1.0)
        previous = depression_levels[np.maximum(row - 1, 0)]
        depression = previous + blend * (depression - previous)
    pitch = (depression - at_zero) / slope + rng.normal(0.0, jitter, count)
    if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
        pitch = np.clip(pitch, lo, hi)
    sweep = {yaw_name: yaw, pitch_name: pitch}
    for name in others:  # slow wander: a few sines of random phase, +-0.1 rad
        phases = rng.uniform(0.0, 2.0 * np.pi, 3)
        wander = sum(np.sin(2.0 * np.pi * (k + 1) * t + p) for k, p in enumerate(phases)) / 3.0
        lo, hi = joint_limits(robot, name)
        sweep[name] = np.clip(stance[name] + 0.1 * wander, lo, hi)
    return sweep


_STAMPS = "__stamps__"


def _stream_noise(stamps: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """(M,) encoder error of a joint stream [rad]: independent noise of ``sigma / 2``
    per sample (a servo's reading resolution; a per-frame reading, which also
    holds the frame's timing error, gets ``sigma``)."""
    return rng.normal(0.0, 0.5 * sigma, len(stamps))


def _continuous_joints(
    robot: RobotModel,
    settings: SimulationSettings,
    stamps: np.ndarray,
    stance_values: dict[str, float],
    rng: np.random.Generator,
    trajectory: Callable[[np.ndarray], Mapping[str, np.ndarray]] | None = None,
    cameras: tuple[int, ...] = (0,),
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """True joints at the exposure ``stamps`` (F,) and on the joint stream's clock.

    One continuous trajectory (the serpentine without per-sample jitter: a
    back-and-forth sweep at constant speed; legs and arms at the stance with a
    per-session error; or ``trajectory``, a plan) sampled at the frames and at
    ``joint_rate`` from 1 s
    before the first exposure to 1 s after the last image stamp (the grid at
    a random phase, so frames fall between samples). Returns the frames' true
    joints and the stream's (true) joints with its stamps under ``_STAMPS``.
    """
    step = 1.0 / settings.joint_rate
    first = stamps[0] - 1.0 + rng.uniform(0.0, step)
    last = stamps[-1] + max(settings.latency or 0.0, 0.0) + 1.0
    stream_stamps = first + step * np.arange(int(math.ceil((last - first) / step)) + 1)
    times = np.concatenate([stamps, stream_stamps])
    span = settings.frame_interval * settings.n_frames
    stance = {
        name: np.full(
            len(times), stance_values.get(name, 0.0) + rng.normal(0.0, settings.joint_noise)
        )
        for name in robot.joint_names
        if name not in robot.config.fixed_joints
    }
    if trajectory is None:
        progress = (times - stamps[0]) / span
        stance.update(
            neck_sweep(robot, settings.n_frames, rng, stance, progress, 0.0, cameras)
        )
    else:  # a plan: its joints at these times (held at its ends)
        moved = trajectory(np.clip(times - stamps[0], 0.0, None))
        stance.update({k: np.asarray(v, dtype=float) for k, v in moved.items()})
    _add_lean(robot, settings, stance, times - stamps[0])
    n = len(stamps)
    frames = {k: v[:n] for k, v in stance.items()}
    stream = {k: v[n:] for k, v in stance.items()}
    stream[_STAMPS] = stream_stamps
    return frames, stream


def _project_markers(
    carpet: Carpet, camera: CameraModel, poses: CameraPoses, min_side_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Frame rows, marker ids, centre pixels (N, 2), corner pixels (N, 4, 2) of visible markers."""
    n_frames, n_markers = len(poses.t_world_camera), len(carpet.markers)
    centres = np.column_stack([carpet.positions, np.zeros(n_markers)])
    corners = np.array([marker_corners(m) for m in carpet.markers])  # (M, 4, 2)
    corners = np.concatenate([corners, np.zeros((n_markers, 4, 1))], axis=-1)
    points = np.concatenate([centres[:, None, :], corners], axis=1).reshape(-1, 3)  # (M*5, 3)
    pose_index = np.repeat(np.arange(n_frames), len(points))
    tiled = np.tile(points, (n_frames, 1))
    pixels, valid = ground_to_pixels(
        camera, poses.R_world_camera, poses.t_world_camera, tiled, pose_index
    )
    pixels = pixels.reshape(n_frames, n_markers, 5, 2)
    valid = valid.reshape(n_frames, n_markers, 5).all(axis=-1)
    margin = 3.0
    inside = (
        (pixels[..., 0] >= margin) & (pixels[..., 0] <= camera.width - 1 - margin)
        & (pixels[..., 1] >= margin) & (pixels[..., 1] <= camera.height - 1 - margin)
    ).all(axis=-1)  # fmt: skip
    quad = pixels[..., 1:, :]
    sides = np.linalg.norm(quad - np.roll(quad, -1, axis=-2), axis=-1).min(axis=-1)
    visible = valid & inside & (sides >= min_side_px)
    frame_rows, marker_rows = np.nonzero(visible)
    return (
        frame_rows,
        carpet.ids[marker_rows],
        pixels[frame_rows, marker_rows, 0],
        pixels[frame_rows, marker_rows, 1:],
    )


def _false_detections(
    n: int, carpet: Carpet, camera: CameraModel, poses: CameraPoses, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n wrong detections: valid ids at pixels where the carpet is seen, far from their marker."""
    frames, ids, pixels = [], [], []
    depth, width = carpet.size[1], carpet.size[0]
    while len(frames) < n:
        batch = max(64, 4 * (n - len(frames)))
        pose_index = rng.integers(0, len(poses.t_world_camera), batch)
        ground = np.column_stack(
            [
                rng.uniform(0.1, depth, batch),
                rng.uniform(-width / 2, width / 2, batch),
                np.zeros(batch),
            ]
        )
        px, valid = ground_to_pixels(
            camera, poses.R_world_camera, poses.t_world_camera, ground, pose_index
        )
        marker = rng.integers(0, len(carpet.markers), batch)
        far = np.linalg.norm(carpet.positions[marker] - ground[:, :2], axis=1) > 0.3
        inside = valid & far & (px[:, 0] >= 0) & (px[:, 0] <= camera.width - 1)
        inside &= (px[:, 1] >= 0) & (px[:, 1] <= camera.height - 1)
        frames.extend(pose_index[inside].tolist())
        ids.extend(carpet.ids[marker[inside]].tolist())
        pixels.extend(px[inside].tolist())
    return np.array(frames[:n]), np.array(ids[:n]), np.array(pixels[:n]).reshape(-1, 2)


#: Share of each kind of false detection for SimulationSettings.false_kind.
_FALSE_SHARES: dict[str, dict[str, float]] = {
    "random": {"random": 1.0},
    "wrong-id": {"wrong-id": 1.0},
    "duplicate": {"duplicate": 1.0},
    "mix": {"wrong-id": 1 / 3, "duplicate": 1 / 3, "random": 1 / 3},
}
_PRIMARY_CONFUSION = 0.9  # share of a marker's misreads that go to its most confusable id
_MAX_MISREAD = 0.5  # per-marker misread probability cap: the right decode still wins on it
_GHOST_PX = (5.0, 30.0)  # range of the session's ghost offset [px]


def _false_counts(kind: str, rate: float, n_true: int) -> dict[str, int]:
    """How many false detections of each kind make ``rate`` of all detections false.

    Wrong ids replace true detections, the others are added: with the share
    ``a`` of added kinds, ``k = rate * (n_true + a k)``.
    """
    shares = _FALSE_SHARES[kind]
    added = sum(share for name, share in shares.items() if name != "wrong-id")
    # for 'random' this is exactly the old rate / (1 - rate) * n (bit-identical datasets)
    total = rate / (1.0 - rate * added) * n_true
    return {name: int(round(total * share)) for name, share in shares.items()}


def _confusable_ids(carpet: Carpet, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) carpet rows each marker is misread as (most, next most confusable), and (M, 2) the
    quarter turns at which that marker's code matches theirs.

    Confusable = fewest differing code bits over the four rotations, ties broken
    at random: a bit error turns a code into a near one.
    """
    n_markers = len(carpet.markers)
    codes = np.array([marker_bits(carpet.dictionary, int(i))[1:-1, 1:-1] for i in carpet.ids])
    turned = np.stack([np.rot90(codes, k, axes=(1, 2)) for k in range(4)], axis=1)  # (M, 4, B, B)
    bits = codes.reshape(n_markers, 1, 1, -1)
    distance = (bits != turned.reshape(1, n_markers, 4, -1)).sum(axis=-1)  # (M, M, 4)
    nearest, turns = distance.min(axis=-1).astype(float), distance.argmin(axis=-1)
    nearest[np.arange(n_markers), np.arange(n_markers)] = np.inf
    order = np.argsort(nearest + rng.uniform(0.0, 0.5, nearest.shape), axis=1)[:, :2]
    return order, np.take_along_axis(turns, order, axis=1)


def _misread(
    marker_rows: np.ndarray, n_markers: int, n: int, rng: np.random.Generator
) -> np.ndarray:
    """(n,) indices into ``marker_rows`` (N,) of the detections decoded as a wrong id.

    Each marker gets a misread probability ``p_m = min(_MAX_MISREAD, s * w_m)``
    with heavy-tailed weights ``w_m`` (Gamma(0.5): most markers are rarely
    misread, a few often, which makes their wrong-id clusters dense) and ``s``
    such that the expected count is n; then exactly the n detections with the
    smallest ``u / p`` (u uniform) are taken, a Bernoulli(p) draw conditioned
    on its count.
    """
    weights = rng.gamma(0.5, 1.0, n_markers) + 1e-9
    counts = np.bincount(marker_rows, minlength=n_markers)
    lo, hi = 0.0, _MAX_MISREAD / weights.min()
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        expected = (counts * np.minimum(_MAX_MISREAD, mid * weights)).sum()
        lo, hi = (mid, hi) if expected < n else (lo, mid)
    p = np.minimum(_MAX_MISREAD, hi * weights)
    key = rng.uniform(size=len(marker_rows)) / p[marker_rows]
    return np.sort(np.argsort(key, kind="stable")[:n])


def _wrong_ids(
    n: int,
    marker_ids: np.ndarray,
    corners: np.ndarray,
    carpet: Carpet,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode n of the (N,) true detections as another carpet id.

    Returns the (n,) chosen indices, their (n,) wrong ids and (n, 4, 2) corners
    [px]: the detection's own quad, its corner order turned as the wrong code
    matches (the detector orders corners by the decoded rotation).
    """
    if len(carpet.markers) < 2:
        raise CalibrationError("simulate: --false-kind wrong-id needs a carpet of >= 2 markers")
    rows = carpet.index_of(marker_ids, missing_ok=True)
    candidates = np.flatnonzero(rows >= 0)
    n = min(n, len(candidates))
    confusable, turns = _confusable_ids(carpet, rng)
    chosen = candidates[_misread(rows[candidates], len(carpet.markers), n, rng)]
    second = (rng.uniform(size=n) >= _PRIMARY_CONFUSION).astype(int)
    target = confusable[rows[chosen], second]
    turn = turns[rows[chosen], second]
    roll = (np.arange(4) - turn[:, None]) % 4  # np.roll by `turn` along the corners
    turned = np.take_along_axis(corners[chosen], roll[:, :, None], axis=1)
    return chosen, carpet.ids[target], turned


def _ghosts(
    n: int,
    candidates: np.ndarray,
    frame_rows: np.ndarray,
    pixels: np.ndarray,
    corners: np.ndarray,
    n_frames: int,
    camera: CameraModel,
    noise_px: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n duplicates of detections among ``candidates`` (indices into the (N,) true ones).

    A ghost image (a reflection in the camera's cover window) is displaced by
    about the same image vector in every frame: one session offset of 5..30 px
    in a random direction, scaled by 0.7..1.3 per frame, the quad rescaled by
    0.9..1.1 about its centre, fresh ``noise_px`` noise. A ghost that would
    leave the image is mirrored to the other side of its marker, then clipped.
    Returns (n,) source indices, (n, 2) pixels and (n, 4, 2) corners [px].
    """
    source = rng.choice(candidates, n, replace=n > len(candidates))
    angle = rng.uniform(0.0, 2.0 * math.pi)
    length = math.exp(rng.uniform(math.log(_GHOST_PX[0]), math.log(_GHOST_PX[1])))
    per_frame = rng.uniform(0.7, 1.3, n_frames)
    direction = np.array([math.cos(angle), math.sin(angle)])
    shift = length * per_frame[frame_rows[source], None] * direction
    centre = pixels[source] + shift
    size = np.array([camera.width - 1.0, camera.height - 1.0])
    outside = ((centre < 0.0) | (centre > size)).any(axis=1)
    centre[outside] = pixels[source][outside] - shift[outside]
    scale = rng.uniform(0.9, 1.1, (n, 1, 1))
    quad = centre[:, None, :] + scale * (corners[source] - pixels[source][:, None, :])
    centre = centre + rng.normal(0.0, noise_px, centre.shape)
    quad = quad + rng.normal(0.0, noise_px, quad.shape)
    return source, np.clip(centre, 0.0, size), np.clip(quad, 0.0, size)


def _add_false_detections(
    settings: SimulationSettings,
    frame_rows: np.ndarray,
    marker_ids: np.ndarray,
    pixels: np.ndarray,
    corners: np.ndarray,
    carpet: Carpet,
    camera: CameraModel,
    poses: CameraPoses,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The (N,) true detections with ``settings``' false ones made from or added to them.

    Returns frame rows, marker ids, (M, 2) pixels, (M, 4, 2) corners [px] and
    (M,) kinds (``"true"`` or the false kind), true ones first in their order.
    """
    counts = _false_counts(settings.false_kind, settings.false_positive_rate, len(frame_rows))
    kinds = np.full(len(frame_rows), "true", dtype="<U9")
    if counts.get("wrong-id"):
        chosen, ids, turned = _wrong_ids(counts["wrong-id"], marker_ids, corners, carpet, rng)
        marker_ids, corners = marker_ids.copy(), corners.copy()
        marker_ids[chosen], corners[chosen] = ids, turned
        kinds[chosen] = "wrong-id"
    rows, ids, px, quads, new_kinds = [frame_rows], [marker_ids], [pixels], [corners], [kinds]
    if counts.get("duplicate"):
        # the ghost of a marker read correctly (a misread one would be two false ones)
        candidates = np.flatnonzero(kinds == "true")
        source, g_pixels, g_corners = _ghosts(
            counts["duplicate"], candidates, frame_rows, pixels, corners,
            len(poses.t_world_camera), camera, settings.noise_px, rng,
        )  # fmt: skip
        rows.append(frame_rows[source])
        ids.append(marker_ids[source])
        px.append(g_pixels)
        quads.append(g_corners)
        new_kinds.append(np.full(len(source), "duplicate"))
    n_random = counts.get("random", 0)
    if n_random:
        f_rows, f_ids, f_pixels = _false_detections(n_random, carpet, camera, poses, rng)
        offsets = rng.normal(0.0, 3.0, (n_random, 4, 2))
        rows.append(f_rows)
        ids.append(f_ids)
        px.append(f_pixels)
        quads.append(f_pixels[:, None, :] + offsets)
        new_kinds.append(np.full(n_random, "random"))
    if len(rows) == 1:
        return frame_rows, marker_ids, pixels, corners, kinds
    return (
        np.concatenate(rows),
        np.concatenate(ids),
        np.concatenate(px),
        np.concatenate(quads),
        np.concatenate(new_kinds),
    )


def simulate(
    robot: RobotModel,
    truth: Mapping[str, float],
    settings: SimulationSettings | None = None,
    *,
    camera: CameraModel | None = None,
    carpet: Carpet | None = None,
    robot_reference: str = "kidsize",
    robot_config_reference: str | None = None,
    cameras: Mapping[str, CameraModel] | None = None,
    trajectory: Callable[[np.ndarray], Mapping[str, np.ndarray]] | None = None,
) -> Simulation:
    """Simulate one calibration session of ``robot`` with the true offsets ``truth`` [rad].

    ``robot`` must have the truth's offsets in its offset set; ``robot_reference``
    is what dataset.yaml names as the robot (a bundled name or a URDF path).

    ``cameras`` (a robot with several cameras): camera name -> intrinsics of the
    cameras that record (a version-2 dataset). Every camera takes an image of
    each of the ``n_frames`` robot states at the same stamp: frame id
    ``state * len(cameras) + k`` is camera k's image of that state.
    ``trajectory``: instead of :func:`neck_sweep`, the true angles [rad] of the
    joints it names at the (F,) frame times since the first frame [s] (a plan,
    calibrate/output/plan.py); the other joints stand as without it.
    """
    settings = settings or SimulationSettings()
    camera = camera or default_camera()
    carpet = carpet or default_carpet()
    if cameras is not None:
        unknown = [c for c in cameras if c not in robot.camera_names]
        if unknown or not cameras:
            raise CalibrationError(
                f"simulate: camera(s) {unknown or '(none)'} are not cameras of the robot "
                f"config ({', '.join(robot.camera_names)})"
            )
        camera = next(iter(cameras.values()))
    if robot.config.offsets_auto:
        # The default set of a robot without a neck depends on the sweep: decide it on
        # this very session (as calibration will), then simulate the truth on that set.
        from calibrate.solve.offset_selection import choose_on
        from calibrate.solve.points import CalibrationProblem

        fixed = RobotModel(dataclasses.replace(robot.config, offsets_auto=False), robot.offsets)
        probe = simulate(
            fixed, truth, settings, camera=camera, carpet=carpet, cameras=cameras,
            trajectory=trajectory,
        )  # fmt: skip
        robot, _ = choose_on(probe.dataset, robot, CalibrationProblem.build)
        truth = {k: v for k, v in truth.items() if k in robot.offsets}
    unknown = sorted(set(truth) - set(robot.offsets))
    if unknown:
        raise CalibrationError(
            f"simulate: truth offsets {unknown} are not in the model's offset set {list(robot.offsets)}"
        )
    x_true = np.array([truth.get(name, 0.0) for name in robot.offsets])
    rng = np.random.default_rng(settings.seed)
    n = settings.n_frames
    stamps = settings.settle_time + settings.frame_interval * np.arange(n)
    if settings.latency is not None:
        # exposures are not locked to the joint clock: +-1 ms of jitter (a camera's
        # frame timing), so the frames fall anywhere between two joint samples
        stamps = stamps + rng.uniform(-1e-3, 1e-3, n)

    stance_values = STANCES.get(robot.tree.name, {})
    sweep_cameras = (
        (0,) if cameras is None else tuple(robot.camera_names.index(c) for c in cameras)
    )
    stream = None
    if settings.latency is None:
        true_joints = {
            name: stance_values.get(name, 0.0) + rng.normal(0.0, settings.joint_noise, n)
            for name in robot.joint_names
            if name not in robot.config.fixed_joints
        }
        if trajectory is None:
            true_joints.update(neck_sweep(robot, n, rng, true_joints, cameras=sweep_cameras))
        else:
            true_joints.update(
                {k: np.asarray(v, dtype=float) for k, v in trajectory(stamps - stamps[0]).items()}
            )
        _add_lean(robot, settings, true_joints, stamps - stamps[0])
    else:
        true_joints, stream = _continuous_joints(
            robot, settings, stamps, stance_values, rng, trajectory, sweep_cameras
        )
    # what the encoders read without noise: true angle - offset
    clean = dict(true_joints)
    for site, value in zip(robot.sites, x_true, strict=True):
        if site.offset in ("neck_yaw", "neck_pitch") or site.offset.startswith(JOINT_PREFIX):
            clean[site.joint] = clean[site.joint] - value
            if stream is not None:
                stream[site.joint] = stream[site.joint] - value
    recorded = {k: v + rng.normal(0.0, settings.encoder_noise, n) for k, v in clean.items()}
    joint_stream = None
    if stream is not None:
        stream_stamps = stream.pop(_STAMPS)
        joint_stream = JointStream(
            stream_stamps,
            {
                k: v + _stream_noise(stream_stamps, settings.encoder_noise, rng)
                for k, v in stream.items()
            },
        )
        recorded = {}  # frames.csv has no joint columns: they come from joints.csv

    duration = float(stamps[-1] + 1.0)
    sway = standing_sway(
        duration, settings.sway_deg, int(rng.integers(2**31)), bumps=max(1, n // 50)
    )
    lean = Rotation.from_euler("xy", np.radians(settings.lean_deg))

    feet_to_torso = feet_to_torso_track(robot, clean, x_true, stamps)

    lean_track = None
    if feet_to_torso is None and settings.lean_sweep_deg is not None:
        lean_track = _lean_torso_track(robot, settings, stance_values, stamps[0], duration)

    def torso(t: np.ndarray) -> Rotation:
        # the feet sway on the ground; joints between them and the torso turn the torso
        if feet_to_torso is not None:
            return sway(t) * lean * feet_to_torso(t)
        return sway(t) * lean if lean_track is None else sway(t) * lean * lean_track(t)

    q_mount = robot.configuration({k: v[:1] for k, v in clean.items()}, x_true)
    kin = robot.torso_kinematics(q_mount)
    R_torso_imu = Rotation.from_matrix(kin.R_torso_imu[0])  # IMU mounting does not move with joints
    imu_fn = mounted(torso, R_torso_imu)
    clean_quats = imu_fn(stamps).as_quat()
    placement = settings.placement
    # every camera's image of every state: rows state-major (frame id = row)
    names = list(cameras) if cameras is not None else [robot.camera_names[0]]
    n_cameras = len(names)
    state = np.repeat(np.arange(n), n_cameras)
    row_camera = np.tile(np.arange(n_cameras), n)
    camera_of_row = np.array([robot.camera_names.index(c) for c in names])[row_camera]
    true_poses = robot.camera_poses(
        {k: v[state] for k, v in clean.items()},
        clean_quats[state],
        (placement.x, placement.y, placement.yaw),
        x_true,
        cameras=camera_of_row if cameras is not None else None,
    )

    imu_samples = None
    if settings.orientation == "imu":
        imu_stamps = np.arange(0.0, duration, 1.0 / settings.imu_rate)
        imu_samples = simulate_imu(imu_fn, imu_stamps, ImuSpec(), rng)
        frame_quats = None
    else:
        error = Rotation.from_euler(
            "xy", rng.normal(0.0, math.radians(settings.orientation_noise_deg), (n, 2))
        )
        frame_quats = (Rotation.from_quat(clean_quats) * error).as_quat()

    models = list(cameras.values()) if cameras is not None else [camera]
    parts, images_by_row = [], {}
    for k, model in enumerate(models):
        rows = np.flatnonzero(row_camera == k)
        poses_k = (
            true_poses
            if n_cameras == 1
            else CameraPoses(true_poses.R_world_camera[rows], true_poses.t_world_camera[rows])
        )
        detected = _detect_simulated(settings, carpet, model, poses_k, rng)
        parts.append((rows[detected[0]], *detected[1:5]))
        for local, image in enumerate(detected[5] or []):
            images_by_row[int(rows[local])] = image
    frame_rows, marker_ids, pixels, corners, kinds = (
        np.concatenate([p[i] for p in parts]) for i in range(5)
    )
    images = [images_by_row[r] for r in range(len(state))] if settings.render else None
    order = np.argsort(frame_rows, kind="stable")
    kinds = kinds[order]
    n_false = int(np.count_nonzero(kinds != "true"))
    frame_ids = np.arange(len(state), dtype=np.int64)
    detections = Detections(
        frame_ids=frame_ids[frame_rows[order]],
        marker_ids=marker_ids[order].astype(np.int64),
        pixels=pixels[order],
        corners=corners[order],
    )
    frames = FrameTable(
        frame_ids=frame_ids,
        # the image stamps, late by the latency (exposure at ``stamps``)
        stamps=(stamps if settings.latency is None else stamps + settings.latency)[state],
        joints={k: recorded[k][state] for k in robot.joint_names if k in recorded},
        imu_quaternions=None if frame_quats is None else frame_quats[state],
        cameras=None if cameras is None else np.array(names, dtype=object)[row_camera],
    )
    dataset = Dataset(
        root=None,
        robot_urdf=robot_reference,
        robot_config=robot_config_reference,
        camera=camera,
        carpet=carpet,
        placement=placement,
        orientation=settings.orientation,
        frames=frames,
        detections=detections,
        imu=imu_samples,
        images=None,
        cameras=None if cameras is None else dict(cameras),
        metadata={
            "simulated": {
                "seed": settings.seed,
                "render": settings.render,
                "false_detections": n_false,
                "false_kind": settings.false_kind,
                **({} if settings.latency is None else {"latency_s": settings.latency}),
                **(
                    {}
                    if settings.lean_sweep_deg is None
                    else {"lean_deg": [float(v) for v in settings.lean_sweep_deg]}
                ),
            }
        },
        joint_stream=joint_stream,
    )
    truth_rad = dict(zip(robot.offsets, x_true.tolist(), strict=True))
    return Simulation(dataset, truth_rad, true_poses, images, n_false, kinds != "true", kinds)


def _detect_simulated(
    settings: SimulationSettings,
    carpet: Carpet,
    camera: CameraModel,
    poses: CameraPoses,
    rng: np.random.Generator,
) -> tuple:
    """One camera's detections of its frames (rows of ``poses``): frame rows, marker ids,
    pixels, corners, kinds (true ones and ``settings``' false ones), and the rendered
    images (None without rendering)."""
    images: list[np.ndarray] | None = None
    if settings.render:
        frame_rows, marker_ids, pixels, corners, images = _render_and_detect(
            carpet, camera, poses, rng
        )
    else:
        frame_rows, marker_ids, pixels, corners = _project_markers(
            carpet, camera, poses, settings.min_side_px
        )
        pixels = pixels + rng.normal(0.0, settings.noise_px, pixels.shape)
        corners = corners + rng.normal(0.0, settings.noise_px, corners.shape)
    frame_rows, marker_ids, pixels, corners, kinds = _add_false_detections(
        settings, frame_rows, marker_ids, pixels, corners, carpet, camera, poses, rng
    )
    return frame_rows, marker_ids, pixels, corners, kinds, images


def _render_one(args: tuple) -> tuple[np.ndarray, object]:
    from calibrate.targets.carpet.detect import detect_markers
    from calibrate.targets.carpet.render import render_frame

    carpet, camera, R, t, seed = args
    rng = np.random.default_rng(seed)
    exposure = Exposure(
        blur_sigma_px=float(rng.uniform(0.3, 0.8)),
        noise_std=float(rng.uniform(1.0, 3.0)),
        brightness=float(rng.uniform(0.8, 1.15)),
        contrast=float(rng.uniform(0.85, 1.1)),
    )
    image = render_frame(carpet, camera, R, t, rng, exposure)
    return image, detect_markers(image, carpet)


def _render_and_detect(
    carpet: Carpet, camera: CameraModel, poses: CameraPoses, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    seeds = rng.integers(0, 2**63, len(poses.t_world_camera))
    jobs = [
        (carpet, camera, poses.R_world_camera[f], poses.t_world_camera[f], int(seeds[f]))
        for f in range(len(seeds))
    ]
    import sys
    import time

    from robot_description.plumbing.progress import Progress

    workers = min(len(os.sched_getaffinity(0)), 8)
    start = time.perf_counter()
    log.info("rendering and detecting %d frames (%d process(es))", len(jobs), workers)
    bar = Progress(len(jobs), "render + detect", sys.stderr, sys.stderr.isatty())
    results = []
    if workers > 1 and len(jobs) > 8:
        import multiprocessing

        # spawn, not fork: forking after OpenCV started its thread pool can hang
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for result in pool.imap(_render_one, jobs, chunksize=8):
                results.append(result)
                bar.update(len(results))
    else:
        for job in jobs:
            results.append(_render_one(job))
            bar.update(len(results))
    log.info("rendered %d frames in %.1f s", len(results), time.perf_counter() - start)
    frames, ids, pixels, corners, images = [], [], [], [], []
    for f, (image, found) in enumerate(results):
        images.append(image)
        frames.append(np.full(len(found.ids), f))
        ids.append(found.ids)
        pixels.append(found.centres)
        corners.append(found.corners)
    return (
        np.concatenate(frames).astype(int),
        np.concatenate(ids),
        np.concatenate(pixels).reshape(-1, 2),
        np.concatenate(corners).reshape(-1, 4, 2),
        images,
    )


#: What :func:`write_simulation` writes into its folder: all replaced at once on a rerun.
SIMULATION_FILES = (
    "dataset.yaml", "carpet.yaml", "frames.csv", "detections.csv", "imu.csv", "joints.csv",
    "truth.yaml", "images",
)  # fmt: skip


def write_simulation(simulation: Simulation, out_dir: str | Path) -> Path:
    """Write the dataset (and images) to ``out_dir`` and the truth to ``out_dir/../truth``.

    The truth goes to ``truth.yaml`` beside the dataset files but is never
    read by the dataset loader (it is not part of the contract). Everything
    is written to a fresh folder that replaces ``out_dir`` at the end: a rerun
    leaves no image of the previous one, an interrupted one the previous dataset.
    """
    out = Path(out_dir)
    with output_folder(out, SIMULATION_FILES) as folder:
        _write_simulation(simulation, folder)
    return out


def _write_simulation(simulation: Simulation, out: Path) -> None:
    dataset = simulation.dataset
    if simulation.images is not None:
        names: dict[int, str] = {}
        # images/frame_0007.png, or images/<camera>/frame_0007.png with several cameras
        several = dataset.cameras is not None and len(dataset.cameras) > 1
        paths = default_image_paths(dataset.frames, several)
        for frame_id, image in zip(dataset.frames.frame_ids, simulation.images, strict=True):
            name = paths[int(frame_id)]
            with atomic_path(out / name) as tmp:
                if not cv2.imwrite(str(tmp), image):
                    raise CalibrationError(f"{out / name}: cannot write image")
            names[int(frame_id)] = name
        dataset = dataclasses.replace(dataset, root=out, images=names)
    urdf, config = dataset.robot_urdf, dataset.robot_config
    if urdf not in BUNDLED_ROBOTS or config is not None:
        # paths given to the simulator are relative to the working directory (``out`` is
        # a sibling of the final folder: the same relative paths); a bundled name stays
        def relative(path: str) -> str:
            return os.path.relpath(Path(path).resolve(), out.resolve())

        dataset = dataclasses.replace(
            dataset,
            root=out,
            robot_urdf=urdf if urdf in BUNDLED_ROBOTS else relative(urdf),
            robot_config=None if config is None else relative(config),
        )
    write_dataset(dataset, out)
    write_offsets(
        out / "truth.yaml", simulation.truth, note="simulation truth; not part of the dataset"
    )
