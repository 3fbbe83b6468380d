"""A simulated session of a point target: its dataset, the truth and what is false."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibrate.session.dataset import Dataset
from ipm.camera import CameraModel
from robot_description.model import CameraPoses


@dataclass(frozen=True)
class Simulation:
    """A simulated session: the dataset, the truth [rad], the true camera poses.

    ``false_mask`` (N,) bool and ``detection_kinds`` (N,) str (``"true"`` or a
    kind of FALSE_KINDS but ``"mix"``) are aligned with ``dataset.detections``;
    ``n_false = false_mask.sum()``. Neither is written to disk. ``true_cameras``:
    with a camera error, the true intrinsics by camera name (``camera`` for a
    one-camera dataset), written to truth.yaml; None: the dataset's are the true ones.
    """

    dataset: Dataset
    truth: dict[str, float]
    true_poses: CameraPoses
    images: list[np.ndarray] | None
    n_false: int
    false_mask: np.ndarray
    detection_kinds: np.ndarray
    true_cameras: dict[str, CameraModel] | None = None
