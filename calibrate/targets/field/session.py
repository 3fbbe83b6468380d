"""A field dataset: the dataset (``target: field``), its field and its line points.

On disk (docs/dataset-format.md, "Field datasets"): dataset.yaml with
``target: field`` and ``field: field.yaml`` (no carpet, no detections.csv),
the field.yaml beside it, frames.csv / imu.csv / images as for the carpet, and
``line_points.csv`` (``ipmcal detect``): one row per detected line point,
``frame,u,v,kind`` with ``kind`` ``line`` (a point on a white line) or a
crossing / mark (``L``, ``T``, ``X``, ``mark``), (u, v) raw image pixels.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibrate.exceptions import DatasetError
from calibrate.session.dataset import DATASET_FILE, FRAMES_FILE, Dataset
from calibrate.session.reader import load_dataset
from calibrate.targets.field.model import FEATURE_KINDS, FieldModel, load_field
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.text import read_text

LINE_POINTS_FILE = "line_points.csv"
FIELD_FILE = "field.yaml"
LINE_POINT_COLUMNS = ("frame", "u", "v", "kind")
KINDS = ("line", *FEATURE_KINDS)


@dataclass(frozen=True, eq=False)
class LinePoints:
    """Detected line points: ``frame_ids`` (N,), ``pixels`` (N, 2) raw [px], ``kinds`` (N,)."""

    frame_ids: np.ndarray
    pixels: np.ndarray
    kinds: np.ndarray

    def __len__(self) -> int:
        return int(len(self.frame_ids))

    @classmethod
    def empty(cls) -> LinePoints:
        return cls(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, dtype="<U4"))


def line_points_csv(points: LinePoints) -> str:
    rows = [",".join(LINE_POINT_COLUMNS)]
    for f, (u, v), k in zip(
        points.frame_ids.tolist(), points.pixels.tolist(), points.kinds, strict=True
    ):
        rows.append(f"{f},{u!r},{v!r},{k}")
    return "\n".join(rows) + "\n"


def write_line_points(points: LinePoints, path: str | os.PathLike[str]) -> None:
    """Write line_points.csv atomically."""
    atomic_write_text(path, line_points_csv(points))


def read_line_points(path: str | os.PathLike[str], dataset: Dataset | None = None) -> LinePoints:
    """Read and check line_points.csv (one line naming file, line and column on errors)."""
    path = Path(path)
    name = path.name
    if not path.is_file():
        raise DatasetError(f"{path}: file not found (run `ipmcal detect` on the field dataset)")
    text = read_text(path, DatasetError, name)
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or [h.strip() for h in header] != list(LINE_POINT_COLUMNS):
        raise DatasetError(f"{name}:1: header must be {','.join(LINE_POINT_COLUMNS)}, got {header}")
    frames, pixels, kinds = [], [], []
    # each frame's image size (several cameras, dataset v2: its camera's)
    size = {}
    if dataset is not None:
        models = [dataset.camera_models[name] for name in dataset.frame_cameras()]
        size = {
            int(f): (m.width, m.height)
            for f, m in zip(dataset.frames.frame_ids.tolist(), models, strict=True)
        }
    known = None if dataset is None else set(size)
    for line, row in enumerate(reader, start=2):
        if not row:
            continue
        if len(row) != 4:
            raise DatasetError(f"{name}:{line}: expected 4 values (frame,u,v,kind), got {len(row)}")
        try:
            frame = int(row[0])
        except ValueError:
            raise DatasetError(
                f"{name}:{line}: frame: expected an integer, got {row[0]!r}"
            ) from None
        try:
            u, v = float(row[1]), float(row[2])
        except ValueError:
            raise DatasetError(f"{name}:{line}: u, v: expected numbers, got {row[1:3]}") from None
        if not (np.isfinite(u) and np.isfinite(v)):
            raise DatasetError(f"{name}:{line}: u, v must be finite, got {u}, {v}")
        kind = row[3].strip()
        if kind not in KINDS:
            raise DatasetError(
                f"{name}:{line}: kind: expected one of {', '.join(KINDS)}, got {kind!r}"
            )
        if known is not None and frame not in known:
            raise DatasetError(f"{name}:{line}: frame {frame} is not in {FRAMES_FILE}")
        width, height = size.get(frame, (None, None))
        if width is not None and not (-0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5):
            raise DatasetError(
                f"{name}:{line}: pixel ({u:g}, {v:g}) outside the {width}x{height} image"
            )
        frames.append(frame)
        pixels.append((u, v))
        kinds.append(kind)
    return LinePoints(
        np.array(frames, dtype=np.int64),
        np.array(pixels, dtype=float).reshape(-1, 2),
        np.array(kinds, dtype="<U4"),
    )


@dataclass(frozen=True, eq=False)
class FieldSession:
    """A field dataset: ``dataset`` (no carpet), ``field`` and ``points`` (may be empty)."""

    dataset: Dataset
    field: FieldModel
    points: LinePoints

    def point_frame_index(self) -> np.ndarray:
        """(N,) row in the dataset's frames of each line point."""
        return self.dataset.frames.row_of(self.points.frame_ids)


def load_field_session(
    path: str | os.PathLike[str], *, require_points: bool = True, check_images: bool = True
) -> FieldSession:
    """Load a ``target: field`` dataset with its field.yaml and line_points.csv."""
    dataset = load_dataset(path, require_detections=False, check_images=check_images)
    if dataset.metadata.get("target") != "field":
        raise DatasetError(f"{DATASET_FILE}: target: expected 'field' for a field dataset")
    reference = dataset.metadata.get("field")
    if not isinstance(reference, str):
        raise DatasetError(
            f"{DATASET_FILE}: field: expected a field.yaml file name or a bundled field name"
        )
    from calibrate.targets.field.model import BUNDLED_FIELDS

    path = dataset.root / reference
    if not path.is_file() and reference not in BUNDLED_FIELDS:
        raise DatasetError(
            f"{DATASET_FILE}: field: '{reference}' is not a file beside dataset.yaml nor a "
            f"bundled field ({', '.join(BUNDLED_FIELDS)})"
        )
    field = load_field(path if path.is_file() else reference)
    points_path = dataset.root / LINE_POINTS_FILE
    if require_points or points_path.exists():
        points = read_line_points(points_path, dataset)
    else:
        points = LinePoints.empty()
    return FieldSession(dataset, field, points)
