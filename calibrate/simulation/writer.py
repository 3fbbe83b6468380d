"""A simulated session written to disk: its dataset (and images) and ``truth.yaml``,
which every target's simulator writes the same way."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.dataset import Dataset, default_image_paths
from calibrate.session.writer import write_dataset
from calibrate.simulation.session import Simulation
from calibrate.simulation.truth import TRUTH_FILE, intrinsics_entry
from robot_description.offsets import write_offsets
from robot_description.plumbing.files import atomic_path, output_folder
from robot_description.urdf import BUNDLED_ROBOTS

#: What :func:`write_simulation` writes into its folder: all replaced at once on a rerun.
SIMULATION_FILES = (
    "dataset.yaml", "carpet.yaml", "frames.csv", "detections.csv", "imu.csv", "joints.csv",
    TRUTH_FILE, "images",
)  # fmt: skip

#: The truth file's note: it sits beside the dataset files but is not part of the dataset.
TRUTH_NOTE = "simulation truth; not part of the dataset"


def write_simulation(simulation: Simulation, out_dir: str | Path) -> Path:
    """Write the dataset (and images) to ``out_dir`` and the truth to ``out_dir/truth.yaml``.

    The truth goes to ``truth.yaml`` beside the dataset files but is never
    read by the dataset loader (it is not part of the contract). Everything
    is written to a fresh folder that replaces ``out_dir`` at the end: a rerun
    leaves no image of the previous one, an interrupted one the previous dataset.
    """
    out = Path(out_dir)
    with output_folder(out, SIMULATION_FILES) as folder:
        write_simulated_dataset(
            folder, simulation.dataset, simulation.images, simulation.truth,
            **intrinsics_entry(simulation.true_cameras),
        )  # fmt: skip
    return out


def write_simulated_dataset(
    out: Path,
    dataset: Dataset,
    images: list[np.ndarray] | None,
    truth: dict[str, float],
    **truth_extra: Any,
) -> None:
    """Write ``dataset`` with its ``images`` (one per frame, or None) and ``truth.yaml``
    (the true offsets [rad] and ``truth_extra`` keys) into the folder ``out``.

    Robot paths the simulator was given are relative to the working directory; they
    are written relative to ``out`` (a bundled robot's name stays).
    """
    if images is not None:
        dataset = _write_images(out, dataset, images)
    dataset = _relative_robot_paths(out, dataset)
    write_dataset(dataset, out)
    write_offsets(out / TRUTH_FILE, truth, note=TRUTH_NOTE, **truth_extra)


def _write_images(out: Path, dataset: Dataset, images: list[np.ndarray]) -> Dataset:
    """Write one image per frame (images/frame_0007.png, or images/<camera>/frame_0007.png
    with several cameras); the dataset that names them."""
    names: dict[int, str] = {}
    several = dataset.cameras is not None and len(dataset.cameras) > 1
    paths = default_image_paths(dataset.frames, several)
    for frame_id, image in zip(dataset.frames.frame_ids, images, strict=True):
        name = paths[int(frame_id)]
        with atomic_path(out / name) as tmp:
            if not cv2.imwrite(str(tmp), image):
                raise CalibrationError(f"{out / name}: cannot write image")
        names[int(frame_id)] = name
    return dataclasses.replace(dataset, root=out, images=names)


def _relative_robot_paths(out: Path, dataset: Dataset) -> Dataset:
    """``dataset`` with its robot URDF and config paths relative to ``out`` (``out`` is a
    sibling of the final folder: the same relative paths); a bundled name stays."""
    urdf, config = dataset.robot_urdf, dataset.robot_config
    if urdf in BUNDLED_ROBOTS and config is None:
        return dataset

    def relative(path: str) -> str:
        return os.path.relpath(Path(path).resolve(), out.resolve())

    return dataclasses.replace(
        dataset,
        root=out,
        robot_urdf=urdf if urdf in BUNDLED_ROBOTS else relative(urdf),
        robot_config=None if config is None else relative(config),
    )
