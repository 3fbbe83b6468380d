"""A simulated session's truth: the true offsets it is simulated with (the paper's, or
drawn at random), and read back from the ``truth.yaml`` beside its dataset.

The simulator writes the true offsets (and a target's own truths, such as the
field's placement error) there, never into the dataset; reports and summaries
show a comparison column when it is present. A session with a camera error
(:mod:`calibrate.simulation.camera_error`) also has ``intrinsics:``: each
camera's name (``camera`` for a one-camera dataset) -> its true intrinsics in
the keys of a dataset's camera entry (``width``, ``height``, ``camera_matrix``,
``distortion_model``, ``distortion_coefficients``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ipm.camera import CameraModel
from robot_description.offsets import OffsetError, read_offsets, split_camera
from robot_description.plumbing.errors import IpmcalError
from robot_description.plumbing.safe_yaml import read_yaml

log = logging.getLogger(__name__)

#: The simulator's truth beside a simulated dataset (not part of the dataset contract).
TRUTH_FILE = "truth.yaml"
#: truth.yaml's key of the true intrinsics (present only with a camera error).
INTRINSICS_KEY = "intrinsics"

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


def random_truth(
    offsets: tuple[str, ...], max_deg: float, rng: np.random.Generator
) -> dict[str, float]:
    """Offsets drawn uniformly in +-max_deg [deg] -> [rad]."""
    return {name: math.radians(rng.uniform(-max_deg, max_deg)) for name in offsets}


def paper_truth(offsets: tuple[str, ...]) -> dict[str, float]:
    """The paper-like truth for the named offsets [rad] (0 for offsets it does not name)."""
    # a camera's mount offsets (top/camera_roll) take the camera_* values
    return {name: math.radians(PAPER_TRUTH_DEG.get(split_camera(name)[1], 0.0)) for name in offsets}


def truth_path(root: str | Path | None) -> Path | None:
    """``root/truth.yaml`` when the dataset folder ``root`` has one, else None."""
    if root is None or not (Path(root) / TRUTH_FILE).is_file():
        return None
    return Path(root) / TRUTH_FILE


def read_truth(root: str | Path | None) -> dict[str, float] | None:
    """The true offsets [rad] beside a simulated dataset, if present (a bad file: warned,
    None: it is optional)."""
    path = truth_path(root)
    if path is None:
        return None
    try:
        return read_offsets(path)
    except IpmcalError as error:  # optional and not part of the dataset contract
        log.warning("ignoring %s: %s", TRUTH_FILE, error)
    return None


def read_truth_mapping(root: str | Path | None) -> dict[str, Any] | None:
    """The whole parsed ``truth.yaml`` (a target's own truths beside the offsets)."""
    path = truth_path(root)
    return None if path is None else read_yaml(path, OffsetError)


def intrinsics_entry(true_cameras: Mapping[str, CameraModel] | None) -> dict[str, Any]:
    """truth.yaml's ``intrinsics:`` entry of the true cameras (name -> intrinsics); empty
    for None (a session without a camera error: the dataset's cameras are the true ones)."""
    if true_cameras is None:
        return {}
    return {INTRINSICS_KEY: {name: camera.to_mapping() for name, camera in true_cameras.items()}}


def true_intrinsics(
    mapping: Mapping[str, Any] | None, source: str = TRUTH_FILE
) -> dict[str, CameraModel] | None:
    """The true intrinsics by camera name in a parsed truth.yaml (``read_truth_mapping``);
    None when it has none (the dataset's cameras are the true ones). A bad entry raises
    one line naming ``source`` and the camera."""
    if mapping is None or INTRINSICS_KEY not in mapping:
        return None
    entry = mapping[INTRINSICS_KEY]
    if not isinstance(entry, dict) or not entry:
        raise OffsetError(f"{source}: key '{INTRINSICS_KEY}' must map camera names to intrinsics")
    cameras = {}
    for name, value in entry.items():
        where = f"{source}: {INTRINSICS_KEY}.{name}"
        if not isinstance(value, dict):
            raise OffsetError(
                f"{where}: must be a camera entry (width, height, camera_matrix, ...)"
            )
        cameras[str(name)] = CameraModel.from_mapping(value, where)
    return cameras


def read_true_intrinsics(root: str | Path | None) -> dict[str, CameraModel] | None:
    """The true intrinsics beside a simulated dataset (truth.yaml's ``intrinsics:``), or None
    (no truth.yaml, none in it, or a bad one: warned, as it is optional)."""
    try:
        return true_intrinsics(read_truth_mapping(root), str(truth_path(root)))
    except IpmcalError as error:
        log.warning("ignoring %s's intrinsics: %s", TRUTH_FILE, error)
    return None
