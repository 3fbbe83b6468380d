"""Bind a dataset to its robot: the robot model, each frame's IMU orientation, camera poses.

Shared by everything that maps a dataset's detections to the ground
(``ipmcal ipm``, the calibration problem, the report).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibrate.exceptions import CalibrationError, DatasetError
from calibrate.session.dataset import Dataset
from estimation.ekf import estimate_orientation
from estimation.orientation import OrientationTrack, frames_orientation_table
from robot_description.model import CameraPoses, OffsetPoseFunction, RobotModel
from robot_description.plumbing.errors import close_names
from robot_description.urdf import BUNDLED_ROBOTS

log = logging.getLogger(__name__)


def robot_for_dataset(
    dataset: Dataset,
    offsets: Sequence[str] | None = None,
    robot: str | Path | None = None,
    config: str | Path | None = None,
) -> RobotModel:
    """The robot model a dataset names (``robot.urdf`` / ``robot.config``), or an override."""
    if robot is None:
        reference = dataset.robot_urdf
        robot = reference if reference in BUNDLED_ROBOTS else dataset.resolve(reference)
        if config is None and dataset.robot_config is not None:
            config = dataset.resolve(dataset.robot_config)
    model = RobotModel.load(robot, config, offsets=offsets)
    log.info(
        "robot %s (config %s), offsets %s",
        model.config.urdf, model.config.source, ", ".join(model.offsets),
    )  # fmt: skip
    return model


def frame_orientations(
    dataset: Dataset, time_offset: float = 0.0, track: OrientationTrack | None = None
) -> tuple[np.ndarray, OrientationTrack | None]:
    """(F, 4) measured IMU quaternions of every frame: from frames.csv, or the EKF on imu.csv.

    The EKF track (``track``, else run here) is taken at ``stamp + time_offset``
    [s], like the joints of a joint stream; frames.csv's ``imu_q*`` are one
    sample per image and are used as they are (see docs/dataset-format.md).
    """
    if dataset.orientation == "frames":
        if dataset.frames.imu_quaternions is None:
            raise DatasetError("frames.csv: orientation: frames needs the imu_qx..imu_qw columns")
        return dataset.frames.imu_quaternions, None
    if dataset.imu is None:
        raise DatasetError("dataset.yaml: orientation: imu needs imu.csv")
    stamps = dataset.frames.stamps + float(time_offset)
    if track is not None:
        return frames_orientation_table(track, dataset.frames.frame_ids, stamps), track
    start = time.perf_counter()
    track = estimate_orientation(dataset.imu, source="imu.csv")
    log.info(
        "EKF: %d IMU samples, %d skipped (%.2f s)",
        len(dataset.imu.stamps), track.n_skipped, time.perf_counter() - start,
    )  # fmt: skip
    return frames_orientation_table(track, dataset.frames.frame_ids, stamps), track


#: A revolute joint may read this far beyond its URDF ``<limit>`` [rad] (encoder noise,
#: limits written loosely) before the reading counts as wrong.
JOINT_LIMIT_MARGIN_RAD = 0.1
#: Refuse the dataset when more than this share of its frames read a joint beyond its
#: limits (a wrong column, degrees for radians, or the wrong URDF); fewer are reported.
MAX_SHARE_BEYOND_LIMITS = 0.1


def _role_paths(robot: RobotModel) -> list[str]:
    """The joints between the torso and the IMU, the camera and the soles (in path order)."""
    config, tree = robot.config, robot.tree
    names: list[str] = []
    cameras = [spec.frame for spec in config.camera_specs]
    for frame in (robot.imu_frame, *cameras, *config.sole_frames):
        if frame not in tree.links:  # the IMU link ipmcal adds is not in the URDF
            continue
        up, down = tree.joints_between(config.torso_frame, frame)
        names += [j.name for j in up + down if j.name not in names]
    return names


def _joint_source(dataset: Dataset) -> str:
    return "frames.csv" if dataset.joint_stream is None else "joints.csv (and frames.csv)"


def check_joint_limits(
    dataset: Dataset, joints: dict[str, np.ndarray], robot: RobotModel
) -> str | None:
    """Compare the readings ``joints`` (name -> (F,) at the frames) of the revolute joints
    between torso, camera and soles with their URDF ``<limit>`` (+- JOINT_LIMIT_MARGIN_RAD).

    Returns a note counting the frames beyond (None when there are none); raises
    DatasetError naming the joint, frame and limit when more than
    MAX_SHARE_BEYOND_LIMITS of the frames are.
    """
    frames = dataset.frames
    bad = np.zeros(len(frames), dtype=bool)
    per_joint: dict[str, int] = {}
    first: dict[str, tuple[int, float, tuple[float, float]]] = {}
    for name in _role_paths(robot):
        joint = robot.tree.joints[name]
        if joint.type != "revolute" or joint.limits is None or name not in joints:
            continue
        lower, upper = joint.limits
        values = joints[name]
        beyond = (values < lower - JOINT_LIMIT_MARGIN_RAD) | (
            values > upper + JOINT_LIMIT_MARGIN_RAD
        )
        if beyond.any():
            row = int(np.flatnonzero(beyond)[0])
            per_joint[name] = int(beyond.sum())
            first[name] = (int(frames.frame_ids[row]), float(values[row]), joint.limits)
            bad |= beyond
    if not per_joint:
        return None
    worst = max(per_joint, key=per_joint.__getitem__)
    frame, value, (lower, upper) = first[worst]
    detail = (
        f"joint '{worst}' reads {value:.4g} rad in frame {frame}, beyond its URDF <limit> "
        f"[{lower:g}, {upper:g}] rad (+-{JOINT_LIMIT_MARGIN_RAD:g} rad)"
    )
    counts = ", ".join(f"{name} {count}" for name, count in per_joint.items())
    share = bad.sum() / len(frames)
    if share > MAX_SHARE_BEYOND_LIMITS:
        raise DatasetError(
            f"{_joint_source(dataset)}: {int(bad.sum())} of {len(frames)} frames read joints "
            f"beyond their "
            f"URDF limits ({counts}; more than {100 * MAX_SHARE_BEYOND_LIMITS:g} %): {detail}; "
            f"a wrong column, degrees for radians, or another robot's URDF?"
        )
    return (
        f"{_joint_source(dataset)}: {int(bad.sum())} of {len(frames)} frames read joints "
        f"beyond their URDF "
        f"limits ({counts}; kept): {detail}"
    )


def unknown_joint_columns(dataset: Dataset, robot: RobotModel) -> str | None:
    """A note naming the joint columns of frames.csv that the robot does not have."""
    unknown = [name for name in dataset.frame_joints() if name not in robot.joint_names]
    if not unknown:
        return None
    shown = ", ".join(f"'{name}'" for name in unknown)
    close = ", ".join(close_names(unknown[0], robot.joint_names, 3))
    return (
        f"{_joint_source(dataset)}: column(s) {shown} name no joint of {Path(robot.config.urdf).name}; "
        f"ignored (a typo? closest joints to '{unknown[0]}': {close})"
    )


def imu_skip_note(dataset: Dataset, track: OrientationTrack | None) -> str | None:
    """A note counting the imu.csv samples the EKF skipped (non-finite or out of range)."""
    if track is None or not track.n_skipped or dataset.imu is None:
        return None
    return (
        f"imu.csv: {track.n_skipped} of {len(dataset.imu.stamps)} samples skipped (a gyro or "
        f"accel value not finite or beyond any IMU's range; first: data row "
        f"{int(track.skipped_rows[0]) + 1})"
    )


class HeldPoseFunction:
    """A pose function of the free offsets only: the others are held at given values.

    ``free`` (K_free,) indices into the model's offsets; ``held_x`` (K,) the full
    offset vector [rad] whose free entries are replaced by the argument. The
    Jacobian keeps the free columns: held offsets are not estimated.
    """

    def __init__(self, poses: OffsetPoseFunction, free: np.ndarray, held_x: np.ndarray) -> None:
        self.poses = poses
        self.free = np.asarray(free, dtype=int)
        self.held_x = np.asarray(held_x, dtype=float)
        self.n_offsets = len(self.free)
        self.n_frames = poses.n_frames
        self.cameras = poses.cameras

    def full(self, x: np.ndarray | Sequence[float]) -> np.ndarray:
        """(K,) the model's offset vector for free values ``x`` (K_free,)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_offsets,):
            raise CalibrationError(f"offsets: expected {self.n_offsets} values, got {x.shape}")
        full = self.held_x.copy()
        full[self.free] = x
        return full

    def __call__(self, x: np.ndarray | Sequence[float]) -> CameraPoses:
        return self.poses(self.full(x))

    def with_jacobian(self, x: np.ndarray | Sequence[float]) -> tuple[CameraPoses, np.ndarray]:
        poses, jacobian = self.poses.with_jacobian(self.full(x))
        return poses, jacobian[:, self.free]


def hold(
    poses: OffsetPoseFunction, robot: RobotModel, held: Mapping[str, float] | None
) -> OffsetPoseFunction | HeldPoseFunction:
    """``poses`` with the offsets ``held`` (name -> [rad]) held at their values."""
    if not held:
        return poses
    unknown = sorted(set(held) - set(robot.offsets))
    if unknown:
        raise CalibrationError(
            f"held offsets {unknown} are not in the model's offset set {list(robot.offsets)}"
        )
    free = np.array([i for i, n in enumerate(robot.offsets) if n not in held], dtype=int)
    values = np.array([float(held.get(n, 0.0)) for n in robot.offsets])
    return HeldPoseFunction(poses, free, values)


@dataclass(frozen=True)
class BoundDataset:
    """A dataset with its robot: camera poses as a function of the offsets."""

    dataset: Dataset
    robot: RobotModel
    quaternions: np.ndarray  # (F, 4) measured IMU orientations
    poses: OffsetPoseFunction
    detection_frames: np.ndarray  # (N,) row into the frames of each detection
    track: OrientationTrack | None
    #: joint name -> (F,) the frames' joint values the poses use [rad or m]
    joints: dict[str, np.ndarray] | None = None
    #: [s] the joints (of a joint stream) and the EKF track are taken at stamp + this
    time_offset: float = 0.0
    #: (F,) index into ``robot.camera_names`` of each frame's camera (None: all the first)
    frame_cameras: np.ndarray | None = None
    #: offsets held at these values [rad], not estimated (camera-only mode); None: none
    held: dict[str, float] | None = None

    @property
    def offsets(self) -> tuple[str, ...]:
        """The offsets the poses are a function of: the model's, but the held ones."""
        held = self.held or {}
        return tuple(n for n in self.robot.offsets if n not in held)

    def full_offsets(self, values: Mapping[str, float]) -> dict[str, float]:
        """Every model offset [rad]: ``values`` of the free ones and the held ones, in
        the model's order."""
        merged = {**(self.held or {}), **values}
        return {n: float(merged[n]) for n in self.robot.offsets if n in merged}

    @property
    def camera_index(self) -> np.ndarray:
        """(F,) index into ``robot.camera_names`` of each frame's camera."""
        if self.frame_cameras is None:
            return np.zeros(len(self.dataset.frames), dtype=int)
        return self.frame_cameras

    @property
    def camera_models(self) -> list:
        """The intrinsics of each robot camera (index as ``robot.camera_names``), None for
        a camera this dataset does not have."""
        by_dataset = self.dataset.camera_models
        if len(by_dataset) == 1 and len(self.robot.camera_names) == 1:
            return list(by_dataset.values())
        return [by_dataset.get(name) for name in self.robot.camera_names]

    #: counted skips and oddities of the input, one line each (summary and report)
    notes: tuple[str, ...] = ()


def camera_index(dataset: Dataset, robot: RobotModel) -> np.ndarray | None:
    """(F,) index into ``robot.camera_names`` of each frame's camera, or None when robot
    and dataset have one camera each (whatever their names: that camera).

    Raises DatasetError for a dataset camera the robot config does not name.
    """
    names = dataset.camera_names
    robot_names = robot.camera_names
    if len(names) == 1 and len(robot_names) == 1:
        return None
    unknown = [n for n in names if n not in robot_names]
    if unknown:
        hint = (
            "; a one-camera dataset of a robot with several cameras names its camera "
            "(version 2, cameras: {NAME: ...})"
            if names == ("camera",)
            else ""
        )
        raise DatasetError(
            f"dataset.yaml: camera(s) {unknown} are not cameras of the robot config "
            f"{robot.config.source} ({', '.join(robot_names)}){hint}"
        )
    index = {n: i for i, n in enumerate(robot_names)}
    return np.array([index[str(c)] for c in dataset.frame_cameras()], dtype=int)


def bind(
    dataset: Dataset,
    robot: RobotModel,
    time_offset: float = 0.0,
    track: OrientationTrack | None = None,
    held: Mapping[str, float] | None = None,
    rebinding: bool = False,
) -> BoundDataset:
    """Check the dataset's joints against the robot and build the pose function.

    ``time_offset`` [s]: joints of the dataset's joint stream and the EKF
    orientation are taken at each frame's ``stamp + time_offset``;
    ``track``: the EKF track of this dataset when already computed.
    ``held``: offsets held at these values [rad] (not estimated);
    ``rebinding``: a dataset bound before (another time offset, another offset
    set): its notes were logged then.
    """
    dataset.require_joints(robot.joint_names, robot.config.fixed_joints)
    rebinding = rebinding or track is not None
    quaternions, track = frame_orientations(dataset, time_offset, track)
    joints = {k: v for k, v in dataset.frame_joints(time_offset).items() if k in robot.joint_names}
    notes = tuple(
        note
        for note in (
            unknown_joint_columns(dataset, robot),
            check_joint_limits(dataset, joints, robot),
            imu_skip_note(dataset, track),
        )
        if note is not None
    )
    for note in notes if not rebinding else ():  # at the default verbosity
        log.warning("%s", note)
    placement = dataset.placement
    cameras = camera_index(dataset, robot)
    poses = hold(
        robot.pose_function(
            joints, quaternions, (placement.x, placement.y, placement.yaw), cameras
        ),
        robot,
        held,
    )
    log.debug(
        "bound %d frames, %d detections to %d joints",
        len(dataset.frames), len(dataset.detections), len(joints),
    )  # fmt: skip
    return BoundDataset(
        dataset=dataset,
        robot=robot,
        quaternions=quaternions,
        poses=poses,
        detection_frames=dataset.detection_frame_index(),
        track=track,
        joints=joints,
        time_offset=float(time_offset),
        frame_cameras=cameras,
        notes=notes,
        held=None if not held else {k: float(v) for k, v in held.items()},
    )
