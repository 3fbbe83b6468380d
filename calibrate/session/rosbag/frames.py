"""The dataset's tables of an import: frames.csv (each image's joints interpolated, its
orientation SLERPed), imu.csv (raw samples for the EKF) and joints.csv (the joint stream)."""

from __future__ import annotations

import numpy as np

from calibrate.exceptions import BagMessageError
from calibrate.session.dataset import FrameTable
from calibrate.session.joint_stream import JointStream
from calibrate.session.rosbag.images import KeptImages
from calibrate.session.rosbag.pairing import Pairing, interpolate, pair_stamps, slerp
from calibrate.session.rosbag.report import PairingReport
from calibrate.session.rosbag.samples import BagSamples
from estimation.imu_log import ImuSamples


def frame_table(
    samples: BagSamples,
    images: KeptImages,
    max_gap: float,
    cameras_of: dict[int, str] | None = None,
) -> tuple[FrameTable, ImuSamples | None, PairingReport]:
    """frames.csv (interpolated joints, SLERPed orientation, gap columns), imu.csv, report.

    ``cameras_of``: frame id -> camera name (several cameras: the ``camera`` column)."""
    kept = sorted(images.kept, key=lambda item: item[1])
    frame_ids = np.array([k[0] for k in kept], dtype=np.int64)
    stamps = samples.seconds(np.array([k[1] for k in kept], dtype=np.int64))
    joints, joint_gap = _interpolated_joints(samples, stamps, max_gap)
    imu_pairing = pair_stamps(samples.imu_stream.stamps, stamps, max_gap)
    quaternions, imu_samples = _orientation_data(samples, imu_pairing)
    frames = FrameTable(
        frame_ids=frame_ids,
        stamps=stamps,
        joints={name: joints[name] for name in samples.joint_names},
        imu_quaternions=quaternions,
        extra_columns={"extra_joint_gap": joint_gap, "extra_imu_gap": imu_pairing.nearest},
        cameras=None if cameras_of is None else np.array([cameras_of[k[0]] for k in kept], object),
    )
    report = PairingReport(joint_gap, imu_pairing.nearest, max_gap, dict(images.left_out))
    return frames, imu_samples, report


def _interpolated_joints(
    samples: BagSamples, stamps: np.ndarray, max_gap: float
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Joint name -> (F,) positions at the image ``stamps`` [s], and (F,) [s] the largest
    distance over the joint series to the nearest joint state."""
    joints: dict[str, np.ndarray] = {}
    joint_gap = np.zeros(len(stamps))
    for group in samples.series:
        pairing = pair_stamps(group.stream.stamps, stamps, max_gap)
        values = interpolate(pairing, group.values)
        joints.update({name: values[:, j] for j, name in enumerate(group.names)})
        joint_gap = np.maximum(joint_gap, pairing.nearest)
    return joints, joint_gap


def _orientation_data(
    samples: BagSamples, imu_pairing: Pairing
) -> tuple[np.ndarray | None, ImuSamples | None]:
    """(F, 4) orientations SLERPed at the images (the Imu orientation field), or the raw
    samples for the EKF (unusable rows NaN)."""
    rows = samples.imu.rows
    if samples.mode == "field":
        q = rows[samples.imu_usable, :4]
        return slerp(imu_pairing, q / np.linalg.norm(q, axis=1, keepdims=True)), None
    raw = np.where(samples.imu_usable[:, None], rows, np.nan)  # the EKF skips NaN rows
    return None, ImuSamples(samples.seconds(samples.imu.stamps_ns), raw[:, 5:8], raw[:, 9:12])


def joint_stream_of(samples: BagSamples) -> JointStream:
    """joints.csv: the JointState samples at their own stamps [s after the origin].

    Joints published together (one stamp series, the usual /joint_states) are
    written as recorded. Joints on several series are written on the union of
    their stamps within the span they all cover, each series interpolated
    linearly there (what pairing does for an image).
    """
    series = samples.series
    if len(series) == 1:
        group = series[0]
        stamps, columns = group.stream.stamps, dict(zip(group.names, group.values.T, strict=True))
    else:
        start = max(g.stream.stamps[0] for g in series)
        end = min(g.stream.stamps[-1] for g in series)
        stamps = np.unique(np.concatenate([g.stream.stamps for g in series]))
        stamps = stamps[(stamps >= start) & (stamps <= end)]
        columns = {
            name: np.interp(stamps, g.stream.stamps, g.values[:, j])
            for g in series
            for j, name in enumerate(g.names)
        }
    if len(stamps) < 2:
        raise BagMessageError(
            "the JointState series do not overlap in time: no joint stream to write "
            "(pass --no-joint-stream)"
        )
    return JointStream(stamps, {name: columns[name] for name in samples.joint_names})
