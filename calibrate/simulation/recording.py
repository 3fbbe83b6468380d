"""What a simulated robot records in a session, whatever it looks at.

The simulated robot is the URDF *plus* a true set of offsets (``truth``). What
it records is what a real robot would: encoder readings that miss the true
neck angles by the neck offsets, an IMU mounted with the torso offsets, leg
joints with a little noise. Truth and record, per frame f at stamp t_f:

- true torso orientation ``R_world_torso(t)``: standing sway (a few tenths of
  a degree, plus a mean lean) from :func:`estimation.imu_sim.standing_sway`
  (:mod:`calibrate.simulation.torso`);
- the IMU is mounted as the augmented model's IMU frame at the true offsets,
  so ``R_world_imu = R_world_torso * R_torso_imu'(truth)``; the dataset gets
  either that orientation with EKF-like noise (``orientation='frames'``) or
  raw gyro/accel samples of it (``orientation='imu'``, a BMI088);
- encoders: ``recorded = true - offset`` for offset joints, plus noise;
- the true camera pose is the augmented model at the truth with the noise-free
  record, so calibration can only recover the truth up to that noise.

A target's simulator adds what the cameras see of it at the true poses
(:mod:`calibrate.simulation.projection`) and assembles the dataset
(:mod:`calibrate.simulation.assembly`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.joint_stream import JointStream
from calibrate.simulation.imu import imu_track, record_imu
from calibrate.simulation.motion import (
    ContinuousMotion,
    JointTrajectory,
    StreamJoints,
    exposure_stamps,
    session_joints,
)
from calibrate.simulation.rolling_shutter import ShutterPoses
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.simulation.torso import Track, torso_track
from estimation.imu_log import ImuSamples
from ipm.camera import CameraModel
from robot_description.model import CameraPoses, RobotModel
from robot_description.offsets import JOINT_PREFIX


@dataclass(frozen=True)
class RobotRecording:
    """One simulated session of the robot: everything of its dataset but the detections.

    Every camera takes an image of each of the F robot states at the same stamp:
    frame row ``state * C + k`` (R = F C rows) is camera k's image of that state.

    Attributes:
        robot: the model simulated (its offset set is the truth's).
        settings: what was simulated.
        truth: the true offsets [rad], in ``robot.offsets`` order.
        camera: the dataset's camera (the first that records).
        cameras: name -> intrinsics of the cameras that record (a version-2
            dataset), or None (the robot's one camera, a version-1 dataset).
        stamps: (F,) exposure times of the robot states [s].
        state: (R,) robot state of each frame row; ``row_camera`` (R,): its camera,
            an index into :attr:`camera_names`.
        recorded: joint -> (F,) encoder readings per state [rad] (empty with a joint
            stream: the joints are in ``joint_stream``).
        joint_stream: the joints at their own rate, or None.
        frame_quaternions: (F, 4) per-state IMU orientations (x, y, z, w), or None.
        imu: raw IMU samples, or None.
        true_poses: (R,) true camera poses of the frame rows (at each frame's centre row;
            with a rolling shutter :class:`~calibrate.simulation.rolling_shutter.ShutterPoses`,
            which give the pose at any row's time).
    """

    robot: RobotModel
    settings: SimulationSettings
    truth: dict[str, float]
    camera: CameraModel
    cameras: dict[str, CameraModel] | None
    stamps: np.ndarray
    state: np.ndarray
    row_camera: np.ndarray
    recorded: dict[str, np.ndarray]
    joint_stream: JointStream | None
    frame_quaternions: np.ndarray | None
    imu: ImuSamples | None
    true_poses: CameraPoses

    @property
    def camera_names(self) -> list[str]:
        """The recording cameras' names (the robot's first camera without ``cameras``)."""
        return list(self.cameras) if self.cameras is not None else [self.robot.camera_names[0]]

    @property
    def frame_ids(self) -> np.ndarray:
        """(R,) int64 frame id of each frame row (the row itself)."""
        return np.arange(len(self.state), dtype=np.int64)

    def camera_views(self) -> list[tuple[CameraModel, np.ndarray, CameraPoses]]:
        """Per recording camera: its intrinsics, its (R_k,) frame rows and their true poses
        (:class:`~calibrate.simulation.rolling_shutter.ShutterPoses` with a rolling shutter)."""
        models = list(self.cameras.values()) if self.cameras is not None else [self.camera]
        views = []
        for k, model in enumerate(models):
            rows = np.flatnonzero(self.row_camera == k)
            true = self.true_poses
            if len(models) == 1:
                poses = true
            elif isinstance(true, ShutterPoses):
                poses = true.of_frames(rows)
            else:
                poses = CameraPoses(true.R_world_camera[rows], true.t_world_camera[rows])
            views.append((model, rows, poses))
        return views


def record_session(
    robot: RobotModel,
    truth: Mapping[str, float],
    settings: SimulationSettings,
    rng: np.random.Generator,
    *,
    camera: CameraModel | None = None,
    cameras: Mapping[str, CameraModel] | None = None,
    trajectory: JointTrajectory | None = None,
) -> RobotRecording:
    """Simulate what ``robot`` with the true offsets ``truth`` [rad] records in a session.

    ``robot`` must have the truth's offsets in its offset set. ``camera``: the
    intrinsics of a one-camera session (default :func:`default_camera`);
    ``cameras``: name -> intrinsics of the cameras that record (a robot with
    several cameras, a version-2 dataset). ``trajectory``: instead of the neck
    sweep, the true angles [rad] of the joints it names at the (F,) frame times
    since the first frame [s] (a plan, calibrate/output/plan.py); the other joints
    stand as without it. ``rng`` draws every random number, in a fixed order.
    """
    camera = _dataset_camera(robot, camera, cameras)
    x_true = _true_offsets(robot, truth)
    stamps = exposure_stamps(settings, rng)
    sweep_cameras = (0,) if cameras is None else tuple(robot.camera_names.index(c) for c in cameras)
    true_joints, stream = session_joints(robot, settings, stamps, rng, trajectory, sweep_cameras)
    clean, stream = _noise_free_readings(robot, x_true, true_joints, stream)
    recorded, joint_stream = _encoder_readings(settings, clean, stream, rng)
    torso, duration = torso_track(robot, settings, clean, x_true, stamps, rng)
    imu = imu_track(robot, clean, x_true, torso)
    clean_quaternions = imu(stamps).as_quat()
    names = list(cameras) if cameras is not None else [robot.camera_names[0]]
    state, row_camera, true_poses = _true_poses(
        robot, settings, names, cameras is not None, clean, clean_quaternions, x_true
    )
    if settings.rolling_shutter and stream is not None and stream.motion is not None:
        several = None if cameras is None else _camera_of_row(robot, names, row_camera)
        pose_at = _PoseAtTime(robot, settings, stream.motion, imu, x_true, several)
        true_poses = ShutterPoses(
            true_poses.R_world_camera, true_poses.t_world_camera, stamps[state],
            settings.rolling_shutter, pose_at,
        )  # fmt: skip
    imu_samples, frame_quaternions = record_imu(settings, imu, clean_quaternions, duration, rng)
    return RobotRecording(
        robot=robot,
        settings=settings,
        truth=dict(zip(robot.offsets, x_true.tolist(), strict=True)),
        camera=camera,
        cameras=None if cameras is None else dict(cameras),
        stamps=stamps,
        state=state,
        row_camera=row_camera,
        recorded=recorded,
        joint_stream=joint_stream,
        frame_quaternions=frame_quaternions,
        imu=imu_samples,
        true_poses=true_poses,
    )


def _dataset_camera(
    robot: RobotModel, camera: CameraModel | None, cameras: Mapping[str, CameraModel] | None
) -> CameraModel:
    """The dataset's camera: ``camera`` (default :func:`default_camera`), or the first
    of ``cameras``, which must be cameras of the robot config."""
    if cameras is None:
        return camera or default_camera()
    unknown = [c for c in cameras if c not in robot.camera_names]
    if unknown or not cameras:
        raise CalibrationError(
            f"simulate: camera(s) {unknown or '(none)'} are not cameras of the robot "
            f"config ({', '.join(robot.camera_names)})"
        )
    return next(iter(cameras.values()))


def _true_offsets(robot: RobotModel, truth: Mapping[str, float]) -> np.ndarray:
    """(K,) the true offsets [rad] in ``robot.offsets`` order (0 where ``truth`` has none)."""
    unknown = sorted(set(truth) - set(robot.offsets))
    if unknown:
        raise CalibrationError(
            f"simulate: truth offsets {unknown} are not in the model's offset set {list(robot.offsets)}"
        )
    return np.array([truth.get(name, 0.0) for name in robot.offsets])


def _noise_free_readings(
    robot: RobotModel,
    x_true: np.ndarray,
    true_joints: dict[str, np.ndarray],
    stream: StreamJoints | None,
) -> tuple[dict[str, np.ndarray], StreamJoints | None]:
    """What the encoders read without noise, per frame and on the stream: the true angle
    minus the offset of each joint with an offset."""
    clean = _readings(robot, x_true, true_joints)
    if stream is None:
        return clean, None
    return clean, StreamJoints(
        stream.stamps, _readings(robot, x_true, stream.joints), stream.motion
    )


def _readings(
    robot: RobotModel, x_true: np.ndarray, true_joints: Mapping[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """What the encoders read without noise at the true angles ``true_joints``: the
    angle minus the offset of each joint with an offset."""
    clean = dict(true_joints)
    for site, value in zip(robot.sites, x_true, strict=True):
        if site.offset in ("neck_yaw", "neck_pitch") or site.offset.startswith(JOINT_PREFIX):
            clean[site.joint] = clean[site.joint] - value
    return clean


def _encoder_readings(
    settings: SimulationSettings,
    clean: dict[str, np.ndarray],
    stream: StreamJoints | None,
    rng: np.random.Generator,
) -> tuple[dict[str, np.ndarray], JointStream | None]:
    """The recorded joints: per frame with ``encoder_noise``, or (with a stream) none per
    frame and the stream with half that noise per sample (a servo's reading resolution;
    a per-frame reading, which also holds the frame's timing error, gets the whole)."""
    n = settings.n_frames
    recorded = {k: v + rng.normal(0.0, settings.encoder_noise, n) for k, v in clean.items()}
    if stream is None:
        return recorded, None
    joint_stream = JointStream(
        stream.stamps,
        {
            k: v + rng.normal(0.0, 0.5 * settings.encoder_noise, len(stream.stamps))
            for k, v in stream.joints.items()
        },
    )
    return {}, joint_stream  # frames.csv has no joint columns: they come from joints.csv


def _true_poses(
    robot: RobotModel,
    settings: SimulationSettings,
    names: list[str],
    several: bool,
    clean: dict[str, np.ndarray],
    clean_quaternions: np.ndarray,
    x_true: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, CameraPoses]:
    """Every recording camera's true pose in every state, rows state-major: (R,) state,
    (R,) camera index into ``names``, and the (R,) poses (``several``: the cameras are
    named, else the robot's first camera)."""
    n = len(clean_quaternions)
    placement = settings.placement
    state = np.repeat(np.arange(n), len(names))
    row_camera = np.tile(np.arange(len(names)), n)
    camera_of_row = _camera_of_row(robot, names, row_camera)
    true_poses = robot.camera_poses(
        {k: v[state] for k, v in clean.items()},
        clean_quaternions[state],
        (placement.x, placement.y, placement.yaw),
        x_true,
        cameras=camera_of_row if several else None,
    )
    return state, row_camera, true_poses


def _camera_of_row(robot: RobotModel, names: list[str], row_camera: np.ndarray) -> np.ndarray:
    """(R,) index into ``robot.camera_names`` of each frame row's camera (``row_camera``
    indexes ``names``)."""
    return np.array([robot.camera_names.index(c) for c in names])[row_camera]


@dataclass(frozen=True)
class _PoseAtTime:
    """The true camera pose of frame rows at any times: the continuous ``motion``'s joints
    and the ``imu`` track there, through the augmented model at ``x_true``
    (``cameras``: (R,) each row's camera, None: the robot's first)."""

    robot: RobotModel
    settings: SimulationSettings
    motion: ContinuousMotion
    imu: Track
    x_true: np.ndarray
    cameras: np.ndarray | None

    def __call__(self, rows: np.ndarray, times: np.ndarray) -> CameraPoses:
        placement = self.settings.placement
        return self.robot.camera_poses(
            _readings(self.robot, self.x_true, self.motion(times)),
            self.imu(times).as_quat(),
            (placement.x, placement.y, placement.yaw),
            self.x_true,
            cameras=None if self.cameras is None else self.cameras[rows],
        )
