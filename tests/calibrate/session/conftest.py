"""Fixtures of the session tests: a seeded generator and a written dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calibrate.session.writer import write_dataset
from tests.calibrate.session.datasets import make_dataset


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240601)


@pytest.fixture
def written(tmp_path: Path, rng: np.random.Generator) -> Path:
    path = tmp_path / "ds"
    write_dataset(make_dataset(rng), path)
    return path
