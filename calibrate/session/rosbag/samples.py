"""The checked non-image data of a bag: the camera model, the joints the URDF knows, the
joint series and IMU stream on one time origin, and the samples dropped on the way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import BagJointError, BagMessageError
from calibrate.session.rosbag.messages import camera_model_of
from calibrate.session.rosbag.recording import Recording
from calibrate.session.rosbag.series import (
    ImuLog,
    JointSeries,
    SampleStream,
    imu_log,
    joint_series,
    orientation_source,
)
from calibrate.session.rosbag.stamps import NS
from ipm.camera import CameraModel
from robot_description.model import RobotModel
from robot_description.plumbing.errors import close_names


@dataclass(frozen=True, eq=False)
class BagSamples:
    """The checked non-image data: time origin [ns], joint series, IMU log and stream."""

    robot: RobotModel
    camera: CameraModel
    joint_names: list[str]
    ignored: tuple[str, ...]
    series: list[JointSeries]
    imu: ImuLog
    mode: str  # 'field' or 'ekf'
    imu_usable: np.ndarray  # (M,) IMU rows that pair
    imu_stream: SampleStream
    origin: int
    dropped: dict[str, int]

    @property
    def streams(self) -> list[SampleStream]:
        """Every series an image must pair with: each joint series, then the IMU."""
        return [s.stream for s in self.series] + [self.imu_stream]

    def seconds(self, stamps_ns: np.ndarray | int) -> np.ndarray:
        """[s] after the origin of ROS-time stamps [ns]."""
        return (np.asarray(stamps_ns, dtype=np.int64) - self.origin) / NS


def checked_samples(
    recording: Recording,
    selected: dict[str, str | None],
    robot: RobotModel,
    camera: CameraModel | None,
    orientation: str,
    ignore_unknown: bool,
    source: str,
) -> BagSamples:
    """The samples of ``recording`` checked against ``robot``, on a whole-second origin.

    ``selected``: role -> topic; ``camera`` None: the intrinsics of the CameraInfo
    messages; ``orientation``: ``--orientation`` (auto, field, ekf).
    """
    joint_topic, imu_topic = str(selected["joints"]), str(selected["imu"])
    if camera is None:
        camera = camera_model_of(recording.camera_infos, f"{source}: {selected['camera_info']}")
    if recording.joint_messages == 0:
        raise BagMessageError(f"{source}: {joint_topic} has no JointState message")
    names, ignored = _check_joint_names(
        robot, recording, f"{source}: {joint_topic}", ignore_unknown
    )
    imu = imu_log(recording)
    if imu.stamps_ns.size == 0:
        raise BagMessageError(f"{source}: {imu_topic} has no Imu message")
    mode = orientation_source(orientation, imu, f"{source}: {imu_topic}")
    usable = imu.orientation_valid if mode == "field" else imu.raw_valid
    origin = _time_origin(recording, names, imu)
    series, repeated, non_finite = joint_series(recording, names, origin, joint_topic)
    label = "IMU orientation" if mode == "field" else "IMU gyro / accel sample"
    imu_stream = SampleStream(f"{label} on {imu_topic}", (imu.stamps_ns[usable] - origin) / NS)
    dropped = {
        "joint samples with a repeated stamp": repeated,
        "non-finite joint positions": sum(non_finite.values()),
        "Imu messages with a repeated stamp": imu.repeated,
        f"Imu messages without {'an orientation' if mode == 'field' else 'gyro / accel'}": int(
            (~usable).sum()
        ),
    }
    return BagSamples(
        robot, camera, names, ignored, series, imu, mode, usable, imu_stream, origin, dropped
    )


def _time_origin(recording: Recording, names: list[str], imu: ImuLog) -> int:
    """[ns] the whole second of ROS time at or before the first sample: stamps stay readable."""
    first = [min(recording.joint_stamps[n]) for n in names] + [int(imu.stamps_ns[0])]
    return (min(first) // NS) * NS


def _check_joint_names(
    robot: RobotModel, recording: Recording, where: str, ignore_unknown: bool
) -> tuple[list[str], tuple[str, ...]]:
    """URDF joints the JointStates carry (URDF order), and the ignored unknown names."""
    recorded = list(recording.joint_stamps)
    known = set(robot.joint_names)
    unknown = tuple(n for n in recorded if n not in known)
    if unknown and not ignore_unknown:
        hints = "; ".join(
            f"'{n}' (close: {', '.join(close_names(n, robot.joint_names, 3))})" for n in unknown[:5]
        )
        raise BagJointError(
            f"{where}: {len(unknown)} JointState name(s) are not moving joints of the URDF "
            f"{robot.config.urdf}: {hints}{' ...' if len(unknown) > 5 else ''}; rename them, use "
            f"the robot's URDF, or leave them out with --ignore-unknown-joints"
        )
    fixed = robot.config.fixed_joints
    missing = [n for n in robot.joint_names if n not in recording.joint_stamps and n not in fixed]
    if missing:
        raise BagJointError(
            f"{where}: the JointStates lack the URDF joint(s) {', '.join(missing)} (they carry "
            f"{', '.join(recorded) or 'no joints'}); record them, or fix them with fixed_joints "
            f"in the robot config"
        )
    return [n for n in robot.joint_names if n in recording.joint_stamps], unknown
