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

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.dataset import SINGLE_CAMERA
from calibrate.session.joint_stream import JointStream
from calibrate.simulation.camera_error import true_cameras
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
from robot_description.offsets import JOINT_PREFIX, canonical

log = logging.getLogger(__name__)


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
        true_cameras: the recording cameras' true intrinsics, named as the dataset names
            them (``camera`` for a one-camera dataset): the dataset's with the settings'
            camera error (:mod:`calibrate.simulation.camera_error`); the very same objects
            without one.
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
    true_cameras: dict[str, CameraModel]

    @property
    def camera_names(self) -> list[str]:
        """The recording cameras' names (the robot's first camera without ``cameras``)."""
        return list(self.cameras) if self.cameras is not None else [self.robot.camera_names[0]]

    @property
    def frame_ids(self) -> np.ndarray:
        """(R,) int64 frame id of each frame row (the row itself)."""
        return np.arange(len(self.state), dtype=np.int64)

    def camera_views(self) -> list[tuple[CameraModel, np.ndarray, CameraPoses]]:
        """Per recording camera: its true intrinsics (what its images are made through), its
        (R_k,) frame rows and their true poses
        (:class:`~calibrate.simulation.rolling_shutter.ShutterPoses` with a rolling shutter)."""
        models = list(self.true_cameras.values())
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

    Offsets of ``truth`` beyond ``robot``'s offset set (a mount yaw on a robot whose
    set is the paper's five) are added to the model simulated (:func:`true_model`):
    they act on the true poses, and the recording's robot and truth have them; the
    dataset does not name an offset set (its calibration estimates the robot
    config's). ``camera``: the
    intrinsics of a one-camera session (default :func:`default_camera`);
    ``cameras``: name -> intrinsics of the cameras that record (a robot with
    several cameras, a version-2 dataset). ``trajectory``: instead of the neck
    sweep, the true angles [rad] of the joints it names at the (F,) frame times
    since the first frame [s] (a plan, calibrate/output/plan.py); the other joints
    stand as without it. ``rng`` draws every random number, in a fixed order.
    """
    camera = _dataset_camera(robot, camera, cameras)
    true_intrinsics = true_cameras(nominal_cameras(camera, cameras), settings.camera_error)
    robot, truth = true_model(robot, truth)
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
        true_cameras=true_intrinsics,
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


def nominal_cameras(
    camera: CameraModel, cameras: Mapping[str, CameraModel] | None
) -> dict[str, CameraModel]:
    """The recording cameras' intrinsics as the dataset names them: ``cameras``, or the
    one ``camera`` under the name ``camera``."""
    return dict(cameras) if cameras is not None else {SINGLE_CAMERA: camera}


def true_model(
    robot: RobotModel, truth: Mapping[str, float]
) -> tuple[RobotModel, dict[str, float]]:
    """The model a session with the true offsets ``truth`` [rad] is simulated with, and the
    truth in its names: ``robot`` itself when its offset set has every name of ``truth``,
    else ``robot`` with the others appended to its set. A truth name that is another name
    of a model offset (``camera_roll`` for ``neck_roll``) is taken as the model's."""
    names = {canonical(name): name for name in robot.offsets}
    renamed = {names.get(canonical(name), name): value for name, value in truth.items()}
    extra = tuple(name for name in renamed if name not in robot.offsets)
    if not extra:
        return robot, renamed
    return RobotModel(robot.config, (*robot.offsets, *extra)), renamed


def truth_of_selection(
    truth: Mapping[str, float],
    candidates: tuple[str, ...],
    chosen: tuple[str, ...],
    reasons: Mapping[str, str] | None = None,
) -> dict[str, float]:
    """The truth [rad] a session of a robot whose offsets are chosen on the data is
    simulated with: the candidates the session's choice keeps, and every name of ``truth``
    that is not a candidate. A candidate left out (its calibration will not estimate it)
    is simulated as 0 (the truth of what is calibrated); a nonzero one is logged (-v) with
    ``reasons`` [name] (why it was left out)."""
    kept = {}
    for name, value in truth.items():
        if name in chosen or name not in candidates:
            kept[name] = value
        elif value != 0.0:
            why = (reasons or {}).get(name, "the session's choice of offsets leaves it out")
            log.info(
                "simulate: the truth's %s (%+.3f deg) is simulated as 0: %s",
                name, math.degrees(value), why,
            )  # fmt: skip
    return kept


def _true_offsets(robot: RobotModel, truth: Mapping[str, float]) -> np.ndarray:
    """(K,) the true offsets [rad] in ``robot.offsets`` order (0 where ``truth`` has none;
    ``truth`` has no other names: :func:`true_model`)."""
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
