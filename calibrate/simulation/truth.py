"""A simulated session's truth: the true offsets it is simulated with (the paper's, or
drawn at random), and read back from the ``truth.yaml`` beside its dataset.

The simulator writes the true offsets (and a target's own truths, such as the
field's placement error) there, never into the dataset; reports and summaries
show a comparison column when it is present.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from robot_description.offsets import OffsetError, read_offsets, split_camera
from robot_description.plumbing.errors import IpmcalError
from robot_description.plumbing.safe_yaml import read_yaml

log = logging.getLogger(__name__)

#: The simulator's truth beside a simulated dataset (not part of the dataset contract).
TRUTH_FILE = "truth.yaml"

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
