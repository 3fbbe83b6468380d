"""Write a dataset: :func:`write_dataset` and the text of each table.

Every file is written atomically, floats as ``repr``, so a written dataset
reads back bit-exactly; a dataset is checked (:func:`validate_dataset`) before
anything is written.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.checks import validate_dataset
from calibrate.session.dataset import (
    CAMERA_COLUMN,
    CORNER_COLUMNS,
    DATASET_FILE,
    DATASET_FORMAT,
    DETECTION_COLUMNS,
    FRAMES_FILE,
    IMAGE_COLUMN,
    IMU_FILE,
    JOINTS_FILE,
    QUATERNION_COLUMNS,
    Dataset,
    Detections,
    FrameTable,
    default_image_paths,
    looks_like_path,
)
from calibrate.session.joint_stream import JointStream
from calibrate.session.target import target_keys, write_target
from estimation.imu_log import write_imu_csv
from robot_description.plumbing.files import atomic_path, atomic_write_text, output_error


def write_dataset(dataset: Dataset, path: str | os.PathLike[str]) -> None:
    """Write ``dataset`` into directory ``path`` (created if needed), every file atomically.

    Writes dataset.yaml (camera inline, ``carpet: carpet.yaml``), carpet.yaml,
    frames.csv, detections.csv, imu.csv and joints.csv (when present). Images are copied
    when the dataset lives elsewhere; robot file references are rewritten
    relative to the new directory.
    """
    validate_dataset(dataset)
    target = Path(path)
    if target.suffix in (".yaml", ".yml"):
        target = target.parent
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(target, exc) from None
    mapping = _dataset_yaml(dataset, target)
    image_column = _copy_images(dataset, target)
    write_target(dataset, target)
    atomic_write_text(target / FRAMES_FILE, frames_csv(dataset.frames, image_column))
    if dataset.imu is not None:
        write_imu_csv(target / IMU_FILE, dataset.imu)
    elif (target / IMU_FILE).exists():
        (target / IMU_FILE).unlink()  # a stale log would change the dataset
    if dataset.joint_stream is not None:
        atomic_write_text(target / JOINTS_FILE, joints_csv(dataset.joint_stream))
    elif (target / JOINTS_FILE).exists():
        (target / JOINTS_FILE).unlink()  # a stale stream would change the dataset
    text = yaml.safe_dump(mapping, sort_keys=False, default_flow_style=None, allow_unicode=True)
    atomic_write_text(target / DATASET_FILE, text)


def _dataset_yaml(dataset: Dataset, target: Path) -> dict[str, Any]:
    """The dataset.yaml mapping of ``dataset`` written into directory ``target``."""
    robot: dict[str, Any] = {"urdf": _relocate(dataset, dataset.robot_urdf, target)}
    if dataset.robot_config is not None:
        robot["config"] = _relocate(dataset, dataset.robot_config, target)
    placement = dataset.placement
    cameras: dict[str, Any] = {"camera": dataset.camera.to_mapping()}
    if dataset.cameras is not None:  # version 2: several cameras, or one named
        cameras = {"cameras": {k: v.to_mapping() for k, v in dataset.cameras.items()}}
    mapping: dict[str, Any] = {
        "format": DATASET_FORMAT,
        "version": dataset.version,
        "robot": robot,
        **cameras,
        **target_keys(dataset),
        "placement": {
            "x": float(placement.x),
            "y": float(placement.y),
            "yaw": float(placement.yaw),
        },
        "orientation": dataset.orientation,
    }
    mapping.update(dataset.metadata)
    return mapping


def _relocate(dataset: Dataset, reference: str | None, target: Path) -> str | None:
    """``reference`` rewritten relative to ``target`` when it is a file of the old root."""
    if reference is None or dataset.root is None or not looks_like_path(reference):
        return reference
    source = dataset.resolve(reference)
    if Path(reference).is_absolute() or not source.is_file():
        return reference
    if source.resolve() == (target / reference).resolve():
        return reference
    return Path(os.path.relpath(source.resolve(), target.resolve())).as_posix()


def _copy_images(dataset: Dataset, target: Path) -> dict[int, str] | None:
    """Copy the images into ``target`` (unless they are there already); the ``image``
    column to write (None: no images, or every image at its default name)."""
    images = dataset.images
    if images is None:
        return None
    several = dataset.cameras is not None and len(dataset.cameras) > 1
    default = default_image_paths(dataset.frames, several)
    image_column = None if images == default else images
    same_place = dataset.root is not None and dataset.root.resolve() == target.resolve()
    for relative in images.values() if not same_place else ():
        destination = target / relative
        if dataset.root is None:
            if not destination.is_file():
                raise DatasetError(
                    f"images: '{relative}' is not in {target} and the dataset has no "
                    f"directory to copy it from"
                )
            continue
        with atomic_path(destination) as tmp:
            shutil.copyfile(dataset.resolve(relative), tmp)
    return image_column


# ------------------------------------------------------------------------------ tables


def _row_text(values: list[Any]) -> str:
    return ",".join(repr(v) if isinstance(v, float) else str(v) for v in values)


def frames_csv(frames: FrameTable, images: dict[int, str] | None = None) -> str:
    """The ``frames.csv`` text (``repr`` floats); an ``image`` column if ``images`` is given."""
    header = ["frame", "stamp", *frames.joints]
    columns: list[list[Any]] = [frames.frame_ids.tolist(), frames.stamps.tolist()]
    columns += [v.tolist() for v in frames.joints.values()]
    if frames.imu_quaternions is not None:
        header += QUATERNION_COLUMNS
        columns += [frames.imu_quaternions[:, i].tolist() for i in range(4)]
    header += list(frames.extra_columns)
    columns += [v.tolist() for v in frames.extra_columns.values()]
    if frames.cameras is not None:
        header.append(CAMERA_COLUMN)
        columns.append(frames.cameras.tolist())
    if images is not None:
        for path in images.values():
            if any(c in path for c in ',"\n\r'):
                raise DatasetError(
                    f"image path {path!r}: must not contain commas, quotes or newlines"
                )
        header.append(IMAGE_COLUMN)
        columns.append([images.get(int(i), "") for i in frames.frame_ids.tolist()])
    rows = (_row_text(list(row)) for row in zip(*columns, strict=True))
    return ",".join(header) + "\n" + "".join(row + "\n" for row in rows)


def detections_csv(detections: Detections) -> str:
    """The ``detections.csv`` text (``repr`` floats; corners if present)."""
    header = list(DETECTION_COLUMNS)
    parts = [
        detections.frame_ids.reshape(-1, 1).astype(object),
        detections.marker_ids.reshape(-1, 1).astype(object),
        detections.pixels.astype(object),
    ]
    if detections.corners is not None:
        header += CORNER_COLUMNS
        parts.append(detections.corners.reshape(-1, 8).astype(object))
    table = np.hstack(parts) if len(detections) else np.zeros((0, len(header)), dtype=object)
    lines = [",".join(map(repr, row)) for row in table.tolist()]
    return ",".join(header) + "\n" + "".join(line + "\n" for line in lines)


def joints_csv(stream: JointStream) -> str:
    """The ``joints.csv`` text (``repr`` floats)."""
    header = ["stamp", *stream.joints]
    columns = [stream.stamps.tolist(), *(v.tolist() for v in stream.joints.values())]
    rows = (_row_text(list(row)) for row in zip(*columns, strict=True))
    return ",".join(header) + "\n" + "".join(row + "\n" for row in rows)


def write_detections(detections: Detections, path: str | os.PathLike[str]) -> None:
    """Write ``detections.csv`` atomically."""
    atomic_write_text(path, detections_csv(detections))
