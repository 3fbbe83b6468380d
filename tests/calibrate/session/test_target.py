"""The target of a dataset: a carpet (a file or inline), or a field without points at
known positions and without detections.csv; the target writes its own files."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calibrate.exceptions import DatasetError
from calibrate.session.target import read_target, target_keys, write_target
from calibrate.targets.carpet.layout import default_carpet
from tests.calibrate.session.datasets import make_dataset


def test_a_field_dataset_has_no_carpet_and_no_detections(tmp_path: Path) -> None:
    target = read_target(tmp_path, {"target": "field"})
    assert target.name == "field" and target.layout is None
    assert not target.has_detections
    assert target.layout_name == "dataset.yaml: (no carpet, target: field)"


def test_a_carpet_dataset_names_its_carpet(written: Path) -> None:
    target = read_target(written, {"carpet": "carpet.yaml"})
    assert target.layout == default_carpet() and target.layout_name == "carpet.yaml"
    assert target.has_detections
    with pytest.raises(DatasetError, match=r"^dataset.yaml: missing key 'carpet'"):
        read_target(written, {"target": "carpet"})
    with pytest.raises(DatasetError, match=r"^dataset.yaml: target: expected one of carpet, field"):
        read_target(written, {"target": "moon", "carpet": "carpet.yaml"})


def test_only_a_carpet_dataset_writes_its_carpet(rng: np.random.Generator, tmp_path: Path) -> None:
    dataset = make_dataset(rng, frames=2, detections=2)
    assert target_keys(dataset) == {"carpet": "carpet.yaml"}
    write_target(dataset, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["carpet.yaml", "detections.csv"]
    field = replace(dataset, metadata={"target": "field"}, carpet=None)
    assert target_keys(field) == {}
    write_target(field, tmp_path / "field")
    assert not (tmp_path / "field").exists()
