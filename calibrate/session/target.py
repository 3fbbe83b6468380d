"""What a dataset calibrates against: ``target`` in dataset.yaml (default carpet).

A ``field`` dataset (calibrate/targets/field/) has no carpet and no
detections.csv: its ``field`` key names the field.yaml and line_points.csv
holds its detections. Every choice the dataset reader and writer make on the
target is taken here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from calibrate.exceptions import CarpetError, DatasetError
from calibrate.session.dataset import DATASET_FILE, Dataset
from calibrate.targets.carpet.layout import Carpet, load_carpet

#: The values of ``target`` in dataset.yaml.
TARGETS = ("carpet", "field")


def no_carpet() -> Carpet:
    """The empty carpet of a ``target: field`` dataset (no markers)."""
    return Carpet(dictionary="DICT_4X4_1000", size=(1.0, 1.0), markers=())


@dataclass(frozen=True)
class DatasetTarget:
    """The target of a dataset as dataset.yaml gives it.

    Attributes:
        carpet: the marker layout (:func:`no_carpet` for a field dataset).
        carpet_name: where the layout comes from, as messages name it.
        has_detections: whether the dataset has a detections.csv of markers.
    """

    carpet: Carpet
    carpet_name: str
    has_detections: bool


def read_target(root: Path, mapping: Mapping[str, Any]) -> DatasetTarget:
    """The target of dataset.yaml ``mapping`` (files relative to ``root``)."""
    target = mapping.get("target", "carpet")
    if target not in TARGETS:
        raise DatasetError(
            f"{DATASET_FILE}: target: expected one of {', '.join(TARGETS)}, got {target!r}"
        )
    if target == "field":  # no carpet: the field and its line points (calibrate/targets/field/)
        return DatasetTarget(no_carpet(), f"{DATASET_FILE}: (no carpet, target: field)", False)
    if "carpet" not in mapping:
        raise DatasetError(f"{DATASET_FILE}: missing key 'carpet' (carpet.yaml or inline layout)")
    carpet, carpet_name = _load_carpet(root, mapping["carpet"])
    return DatasetTarget(carpet, carpet_name, True)


def writes_carpet(dataset: Dataset) -> bool:
    """Whether ``dataset`` is written with ``carpet:``, carpet.yaml and detections.csv
    (a field dataset's line points are written by calibrate/targets/field/)."""
    return dataset.metadata.get("target") != "field"


def _load_carpet(root: Path, value: Any) -> tuple[Carpet, str]:
    if isinstance(value, str):
        path = root / value
        if not path.is_file():
            raise DatasetError(f"{DATASET_FILE}: carpet: file '{value}' not found (in {root})")
        try:
            return load_carpet(path), Path(value).name
        except CarpetError as error:
            raise DatasetError(str(error)) from None
    if isinstance(value, Mapping):
        try:
            return Carpet.from_mapping(value, f"{DATASET_FILE}: carpet"), f"{DATASET_FILE}: carpet"
        except CarpetError as error:
            raise DatasetError(str(error)) from None
    raise DatasetError(
        f"{DATASET_FILE}: carpet: expected a file name (carpet.yaml) or an inline layout, "
        f"got {value!r}"
    )
