"""A simulated session's truth, read back from the ``truth.yaml`` beside its dataset.

The simulator writes the true offsets (and a target's own truths, such as the
field's placement error) there, never into the dataset; reports and summaries
show a comparison column when it is present.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from robot_description.offsets import OffsetError, read_offsets
from robot_description.plumbing.errors import IpmcalError
from robot_description.plumbing.safe_yaml import read_yaml

log = logging.getLogger(__name__)

#: The simulator's truth beside a simulated dataset (not part of the dataset contract).
TRUTH_FILE = "truth.yaml"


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
