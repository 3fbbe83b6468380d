"""A simulated session's dataset, assembled from the robot's recording and what a
target's simulator saw: the frames, the detections, the metadata."""

from __future__ import annotations

from typing import Any

import numpy as np

from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement, PointLayout
from calibrate.simulation.recording import RobotRecording
from calibrate.simulation.settings import SimulationSettings


def frame_table(recording: RobotRecording) -> FrameTable:
    """``frames.csv`` of the recording: one row per camera image, the image stamps late by
    the settings' latency (exposure at ``recording.stamps``)."""
    settings, state = recording.settings, recording.state
    stamps = recording.stamps
    recorded, quaternions = recording.recorded, recording.frame_quaternions
    return FrameTable(
        frame_ids=recording.frame_ids,
        stamps=(stamps if settings.latency is None else stamps + settings.latency)[state],
        joints={k: recorded[k][state] for k in recording.robot.joint_names if k in recorded},
        imu_quaternions=None if quaternions is None else quaternions[state],
        cameras=(
            None
            if recording.cameras is None
            else np.array(recording.camera_names, dtype=object)[recording.row_camera]
        ),
    )


def simulated_dataset(
    recording: RobotRecording,
    *,
    carpet: PointLayout | None,
    placement: Placement,
    detections: Detections,
    metadata: dict[str, Any],
    robot_reference: str,
    robot_config_reference: str | None,
) -> Dataset:
    """The in-memory dataset of ``recording`` with the target's ``detections``.

    ``carpet``: the target's points at known positions (None: a target without them);
    ``placement``: where the dataset says the robot stands (a field session's nominal
    placement, not the true one); ``robot_reference`` / ``robot_config_reference``:
    what dataset.yaml names as the robot (a bundled name or a URDF path) and its config.
    """
    return Dataset(
        root=None,
        robot_urdf=robot_reference,
        robot_config=robot_config_reference,
        camera=recording.camera,
        carpet=carpet,
        placement=placement,
        orientation=recording.settings.orientation,
        frames=frame_table(recording),
        detections=detections,
        imu=recording.imu,
        images=None,
        cameras=None if recording.cameras is None else dict(recording.cameras),
        metadata=metadata,
        joint_stream=recording.joint_stream,
    )


def lean_metadata(settings: SimulationSettings) -> dict[str, Any]:
    """The lean protocol's entry of ``dataset.yaml``'s ``simulated`` metadata (empty without it)."""
    if settings.lean_sweep_deg is None:
        return {}
    return {"lean_deg": [float(v) for v in settings.lean_sweep_deg]}
