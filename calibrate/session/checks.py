"""The dataset rules (docs/dataset-format.md), checked on load and before writing.

Every check raises DatasetError naming the file, the line and what was
expected. ``lines`` maps a table row to its line in the file: the lines read
(:mod:`calibrate.session.reader`), or those :func:`write_dataset` would write
(:func:`validate_dataset`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from calibrate.exceptions import DatasetError
from calibrate.session.dataset import (
    CAMERA_COLUMN,
    CARPET_FILE,
    DATASET_FILE,
    DETECTIONS_FILE,
    FRAMES_FILE,
    IMU_FILE,
    JOINTS_FILE,
    ORIENTATIONS,
    QUATERNION_COLUMNS,
    SINGLE_CAMERA,
    TOP_LEVEL_KEYS,
    Dataset,
    Detections,
    FrameTable,
    Orientation,
    PointLayout,
)
from calibrate.session.joint_stream import JointStream
from estimation.imu_log import ImuSamples
from ipm.camera import CameraModel

log = logging.getLogger(__name__)

#: Longest joints.csv sample interval [s] a frame's joints may be interpolated across.
MAX_JOINT_GAP_S = 0.25
#: Largest accepted |joint reading| in frames.csv [rad or m]: beyond it, a broken logger.
MAX_JOINT_VALUE = 1e3
#: How far [px] a detected marker centre may lie beyond the image border.
IMAGE_TOLERANCE_PX = 1.0
#: Largest accepted | |q| - 1 | of an imu_q* quaternion.
QUATERNION_TOLERANCE = 1e-3


def check_finite(name: str, column: str, values: np.ndarray, lines: Any) -> None:
    """Every row of ``values`` (N, ...) finite, else the first bad row's line is named."""
    if values.size == 0:
        return
    bad = np.flatnonzero(~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1))
    if bad.size:
        row = int(bad[0])
        raise DatasetError(
            f"{name}:{lines[row]}: column '{column}': non-finite value "
            f"{values[row].tolist()!r}; every number must be finite"
        )


def check_joint_values(name: str, column: str, values: np.ndarray, lines: Any) -> None:
    """No joint reading beyond MAX_JOINT_VALUE (a broken logger, not a joint position)."""
    huge = np.flatnonzero(np.abs(values) > MAX_JOINT_VALUE)
    if huge.size:
        row = int(huge[0])
        raise DatasetError(
            f"{name}:{lines[row]}: column '{column}': joint reading {float(values[row])!r} is "
            f"not a joint position (|q| <= {MAX_JOINT_VALUE:g} rad or m)"
        )


# ---------------------------------------------------------------------------- frames


def validate_frames(table: FrameTable, lines: Any, name: str = FRAMES_FILE) -> None:
    """Unique frame ids, finite stamps, joint readings and unit IMU quaternions."""
    _check_unique_frames(table, lines, name)
    check_finite(name, "stamp", table.stamps, lines)
    for joint, values in table.joints.items():
        check_finite(name, joint, values, lines)
        check_joint_values(name, joint, values, lines)
    if table.imu_quaternions is not None:
        _check_quaternions(table.imu_quaternions, lines, name)


def _check_unique_frames(table: FrameTable, lines: Any, name: str) -> None:
    order = np.argsort(table.frame_ids, kind="stable")
    sorted_ids = table.frame_ids[order]
    dup = np.flatnonzero(sorted_ids[1:] == sorted_ids[:-1])
    if dup.size:
        first, second = sorted([int(order[dup[0]]), int(order[dup[0] + 1])])
        raise DatasetError(
            f"{name}:{lines[second]}: duplicate frame id {int(table.frame_ids[second])} "
            f"(also on line {lines[first]}); frame ids must be unique"
        )


def _check_quaternions(quaternions: np.ndarray, lines: Any, name: str) -> None:
    """(F, 4) quaternions finite and of unit norm within QUATERNION_TOLERANCE."""
    check_finite(name, "imu_q*", quaternions, lines)
    with np.errstate(over="ignore"):  # 1e300 is refused below as norm inf, quietly
        norms = np.linalg.norm(quaternions, axis=1)
    zero = np.flatnonzero(norms < 1e-12)
    if zero.size:
        raise DatasetError(
            f"{name}:{lines[int(zero[0])]}: imu_qx..imu_qw is the zero quaternion; "
            f"expected a unit quaternion (x, y, z, w)"
        )
    off = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_TOLERANCE)
    if off.size:
        row = int(off[0])
        raise DatasetError(
            f"{name}:{lines[row]}: imu_qx..imu_qw has norm {norms[row]:.6g}; expected a "
            f"unit quaternion (| |q| - 1 | <= {QUATERNION_TOLERANCE:g})"
        )


def validate_cameras(
    frames: FrameTable, lines: Any, cameras: Mapping[str, CameraModel] | None
) -> None:
    """Every frame's camera is one of dataset.yaml's ``cameras``; several need the column."""
    names = list(cameras) if cameras else [SINGLE_CAMERA]
    if frames.cameras is None:
        if len(names) > 1:
            raise DatasetError(
                f"{FRAMES_FILE}:1: missing column '{CAMERA_COLUMN}' (dataset.yaml has cameras "
                f"{', '.join(names)}: each frame names the camera that took it)"
            )
        return
    if cameras is None:
        raise DatasetError(
            f"{FRAMES_FILE}: column '{CAMERA_COLUMN}' needs 'version: 2' and 'cameras:' in "
            f"{DATASET_FILE}"
        )
    unknown = np.flatnonzero(~np.isin(frames.cameras, names))
    if unknown.size:
        row = int(unknown[0])
        raise DatasetError(
            f"{FRAMES_FILE}:{lines[row]}: column '{CAMERA_COLUMN}': camera "
            f"'{frames.cameras[row]}' is not in {DATASET_FILE} cameras ({', '.join(names)})"
        )


def check_orientation(orientation: Any, frames: FrameTable, has_imu: bool) -> Orientation:
    """``orientation`` of dataset.yaml, with the columns or the file it needs."""
    if orientation not in ORIENTATIONS:
        raise DatasetError(
            f"{DATASET_FILE}: orientation: expected one of {', '.join(ORIENTATIONS)}, "
            f"got {orientation!r}"
        )
    if orientation == "frames" and frames.imu_quaternions is None:
        raise DatasetError(
            f"{FRAMES_FILE}:1: 'orientation: frames' needs the columns "
            f"{','.join(QUATERNION_COLUMNS)} (or use 'orientation: imu' with {IMU_FILE})"
        )
    if orientation == "imu" and not has_imu:
        raise DatasetError(
            f"{DATASET_FILE}: orientation: 'imu' needs {IMU_FILE} in the dataset directory"
        )
    return orientation


# --------------------------------------------------------------- imu.csv, joints.csv


def validate_imu(imu: ImuSamples, frames: FrameTable, frame_lines: Any) -> None:
    """IMU stamps strictly increasing and covering every frame."""
    stamps = imu.stamps
    if stamps.size == 0:
        raise DatasetError(f"{IMU_FILE}: no samples")
    step = np.flatnonzero(np.diff(stamps) <= 0)
    if step.size:
        k = int(step[0]) + 1
        raise DatasetError(
            f"{IMU_FILE}:{k + 2}: stamp {float(stamps[k])!r} is not after the previous one "
            f"{float(stamps[k - 1])!r}; IMU stamps must be sorted (strictly increasing)"
        )
    outside = np.flatnonzero((frames.stamps < stamps[0]) | (frames.stamps > stamps[-1]))
    if outside.size:
        row = int(outside[0])
        raise DatasetError(
            f"{FRAMES_FILE}:{frame_lines[row]}: stamp {float(frames.stamps[row])!r} is outside the "
            f"IMU samples ({float(stamps[0])!r} .. {float(stamps[-1])!r} s in {IMU_FILE}); the IMU log must "
            f"cover every frame"
        )


def validate_joint_stream(stream: JointStream, frames: FrameTable, frame_lines: Any) -> None:
    """Every frame's stamp inside the stream, between samples at most MAX_JOINT_GAP_S apart."""
    stamps = stream.stamps
    outside = np.flatnonzero(stream.outside(frames.stamps))
    if outside.size:
        row = int(outside[0])
        raise DatasetError(
            f"{FRAMES_FILE}:{frame_lines[row]}: stamp {float(frames.stamps[row])!r} is outside "
            f"the joint stream ({float(stamps[0])!r} .. {float(stamps[-1])!r} s in {JOINTS_FILE}; "
            f"{outside.size} frame(s) outside); {JOINTS_FILE} must cover every frame"
        )
    k = np.clip(np.searchsorted(stamps, frames.stamps, side="right") - 1, 0, len(stamps) - 2)
    gaps = stamps[k + 1] - stamps[k]
    wide = np.flatnonzero(gaps > MAX_JOINT_GAP_S)
    if wide.size:
        row = int(wide[0])
        raise DatasetError(
            f"{FRAMES_FILE}:{frame_lines[row]}: stamp {float(frames.stamps[row])!r} falls in a gap "
            f"of {gaps[row]:.3g} s of {JOINTS_FILE} ({float(stamps[k[row]])!r} .. "
            f"{float(stamps[k[row] + 1])!r} s); "
            f"joints are interpolated across at most {MAX_JOINT_GAP_S:g} s"
        )


# ------------------------------------------------------------------------ detections


def validate_detections(
    detections: Detections,
    frames: FrameTable,
    carpet: PointLayout | None,
    lines: Any,
    carpet_name: str,
    *,
    camera: CameraModel | None = None,
    cameras: Mapping[str, CameraModel] | None = None,
    warn: bool = False,
) -> None:
    """Finite pixels within reach of the image, known markers and frames.

    ``cameras`` (several cameras): each detection is checked against the image of
    its frame's camera (``frames.cameras``) instead of ``camera``; ``warn``: log the
    marker centres found outside the image (they are kept).
    """
    name = DETECTIONS_FILE
    check_finite(name, "u/v", detections.pixels, lines)
    if detections.corners is not None:
        check_finite(name, "u0..v3", detections.corners, lines)
    if cameras is not None and frames.cameras is not None:
        _check_in_camera_images(detections, frames, cameras, lines, warn)
    elif camera is not None:
        _check_in_the_image(detections, camera, lines, warn)
    _check_known_markers(detections, carpet, lines, carpet_name)
    _check_known_frames(detections, frames, lines)


def _check_in_camera_images(
    detections: Detections,
    frames: FrameTable,
    cameras: Mapping[str, CameraModel],
    lines: Any,
    warn: bool,
) -> None:
    """Each camera's detections against its own image."""
    name = DETECTIONS_FILE
    rows = frames.row_of(detections.frame_ids)
    seen = np.where(rows >= 0, frames.cameras[np.maximum(rows, 0)], None)
    for camera_name, model in cameras.items():
        picked = np.flatnonzero((rows >= 0) & (seen == camera_name))
        if not picked.size:
            continue
        subset = Detections(
            detections.frame_ids[picked],
            detections.marker_ids[picked],
            detections.pixels[picked],
            None if detections.corners is None else detections.corners[picked],
        )
        outside, line = _check_in_image(subset, model, [lines[i] for i in picked], name)
        if outside and warn:
            log.warning(
                "%s: %d of %d detection(s) of camera %s lie outside the %d x %d image "
                "(first: line %d); they are kept: check the camera intrinsics",
                name, outside, len(subset), camera_name, model.width, model.height, line,
            )  # fmt: skip


def _check_in_the_image(
    detections: Detections, camera: CameraModel, lines: Any, warn: bool
) -> None:
    """Every detection against the one camera's image."""
    name = DETECTIONS_FILE
    outside, line = _check_in_image(detections, camera, lines, name)
    if outside and warn:
        log.warning(
            "%s: %d of %d detection(s) lie outside the %d x %d image (first: line %d); "
            "they are kept: check the camera intrinsics",
            name, outside, len(detections), camera.width, camera.height, line,
        )  # fmt: skip


def _check_in_image(
    detections: Detections, camera: CameraModel, lines: Any, name: str
) -> tuple[int, int | None]:
    """Refuse pixels (centres and corners) more than one image size off the image:
    absurd numbers (1e308) or the wrong camera file, which would enter the cost silently.

    Returns the number of marker centres outside the image (by more than
    IMAGE_TOLERANCE_PX) but within that band, and the file line of the first.
    """
    w, h = camera.width, camera.height
    points = [("u/v", detections.pixels)]
    if detections.corners is not None:
        points.append(("u0..v3", detections.corners.reshape(-1, 8)))
    for column, values in points:
        u, v = values[:, 0::2], values[:, 1::2]
        far = ((u < -w) | (u > 2 * w) | (v < -h) | (v > 2 * h)).any(axis=1)
        bad = np.flatnonzero(far)
        if bad.size:
            row = int(bad[0])
            raise DatasetError(
                f"{name}:{lines[row]}: column '{column}': pixel {values[row].tolist()!r} is far "
                f"outside the {w} x {h} image of the camera ({bad.size} detection(s); valid: "
                f"within one image size of it; wrong camera intrinsics?)"
            )
    uv, tol = detections.pixels, IMAGE_TOLERANCE_PX
    outside = (uv[:, 0] < -0.5 - tol) | (uv[:, 0] > w - 0.5 + tol)
    outside |= (uv[:, 1] < -0.5 - tol) | (uv[:, 1] > h - 0.5 + tol)
    rows = np.flatnonzero(outside)
    return int(rows.size), (int(lines[int(rows[0])]) if rows.size else None)


def _check_known_markers(
    detections: Detections, carpet: PointLayout | None, lines: Any, carpet_name: str
) -> None:
    if carpet is None:  # a target without points (the field): no detections of them
        if len(detections):
            raise DatasetError(
                f"{DETECTIONS_FILE}:{lines[0]}: {carpet_name}: this target has no points to detect"
            )
        return
    known = carpet.index_of(detections.marker_ids, missing_ok=True)
    bad = np.flatnonzero(known < 0)
    if bad.size:
        row = int(bad[0])
        raise DatasetError(
            f"{DETECTIONS_FILE}:{lines[row]}: marker_id {int(detections.marker_ids[row])} is not "
            f"in {carpet_name} ({bad.size} detection(s) with unknown markers)"
        )


def _check_known_frames(detections: Detections, frames: FrameTable, lines: Any) -> None:
    rows = frames.row_of(detections.frame_ids)
    bad = np.flatnonzero(rows < 0)
    if bad.size:
        row = int(bad[0])
        raise DatasetError(
            f"{DETECTIONS_FILE}:{lines[row]}: frame {int(detections.frame_ids[row])} is not in "
            f"{FRAMES_FILE} ({bad.size} detection(s) with unknown frames)"
        )


# --------------------------------------------------------------- in-memory datasets


class _RowLines:
    """Line numbers of rows as ``write_dataset`` would write them (header on line 1)."""

    def __getitem__(self, row: int) -> int:
        return int(row) + 2


def validate_dataset(dataset: Dataset) -> None:
    """Check an in-memory dataset against the dataset rules (as load_dataset would).

    Line numbers in messages are those of the files ``write_dataset`` writes.
    """
    lines = _RowLines()
    validate_frames(dataset.frames, lines)
    validate_cameras(dataset.frames, lines, dataset.cameras)
    validate_detections(
        dataset.detections,
        dataset.frames,
        dataset.carpet,
        lines,
        CARPET_FILE,
        camera=dataset.camera,
        cameras=dataset.cameras,
    )
    check_orientation(dataset.orientation, dataset.frames, dataset.imu is not None)
    if dataset.imu is not None:
        validate_imu(dataset.imu, dataset.frames, lines)
    if dataset.joint_stream is not None:
        validate_joint_stream(dataset.joint_stream, dataset.frames, lines)
    if dataset.images is not None:
        unknown = set(dataset.images) - set(dataset.frames.frame_ids.tolist())
        if unknown:
            raise DatasetError(f"images: frame(s) {sorted(unknown)[:10]} are not in {FRAMES_FILE}")
    for key in dataset.metadata:
        if key in TOP_LEVEL_KEYS:
            raise DatasetError(f"{DATASET_FILE}: metadata key '{key}' is reserved")
