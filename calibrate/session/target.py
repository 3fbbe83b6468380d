"""What a dataset calibrates against: ``target`` in dataset.yaml (default carpet).

The target's name picks its object in :mod:`calibrate.registry`; the
target reads and writes its own part of a dataset (the carpet: the ``carpet:``
key, carpet.yaml and detections.csv; the field: nothing here, its field.yaml
and line_points.csv are its own). A target of points at known positions gives
the dataset their layout (:class:`PointLayout`), which the detections are
checked against.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from calibrate import registry
from calibrate.exceptions import DatasetError
from calibrate.session.dataset import DATASET_FILE, Dataset, PointLayout
from robot_description.plumbing.safe_yaml import read_yaml


@dataclass(frozen=True)
class DatasetTarget:
    """The target of a dataset as dataset.yaml gives it.

    Attributes:
        name: ``target`` in dataset.yaml.
        layout: the known points the detections are of (None: a target without them).
        layout_name: where the layout comes from, as messages name it.
        has_detections: whether the dataset has a detections.csv of its points.
    """

    name: str
    layout: PointLayout | None
    layout_name: str
    has_detections: bool


def read_target(root: Path, mapping: Mapping[str, Any]) -> DatasetTarget:
    """The target of dataset.yaml ``mapping`` (files relative to ``root``)."""
    return registry.get(read_target_name(mapping)).read_layout(root, mapping)


def target_keys(dataset: Dataset) -> dict[str, Any]:
    """The dataset.yaml keys of ``dataset``'s target (the carpet: ``carpet: carpet.yaml``)."""
    return registry.get(dataset.target).layout_keys(dataset)


def write_target(dataset: Dataset, folder: Path) -> None:
    """Write the target's files of ``dataset`` into ``folder`` (the carpet: carpet.yaml
    and detections.csv)."""
    registry.get(dataset.target).write_layout(dataset, folder)


def dataset_target(path: str | Path) -> str:
    """The ``target:`` a dataset's dataset.yaml names (the default when it names none, or
    when the file cannot be read: the default target's loader then says why); a name
    that no target has raises :class:`DatasetError`."""
    path = Path(path)
    yaml_path = path if path.suffix in (".yaml", ".yml") else path / DATASET_FILE
    if not yaml_path.is_file():
        return registry.DEFAULT_TARGET
    try:
        mapping = read_yaml(yaml_path, DatasetError, DATASET_FILE)
    except DatasetError:
        return registry.DEFAULT_TARGET
    if not isinstance(mapping, dict):
        return registry.DEFAULT_TARGET
    return read_target_name(mapping)


def read_target_name(mapping: Mapping[str, Any]) -> str:
    """``target`` of a dataset.yaml mapping, checked against the registered targets."""
    name = mapping.get("target", registry.DEFAULT_TARGET)
    if name not in registry.names():
        raise DatasetError(
            f"{DATASET_FILE}: target: expected one of {', '.join(registry.names())}, got {name!r}"
        )
    return name
