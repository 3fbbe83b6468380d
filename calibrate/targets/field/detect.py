"""White line points on green in raw field images -> ``line_points.csv``.

Per image (BGR, any exposure):

1. **field colour**: green pixels in HSV (hue 35..95 of 180, saturation and
   value above thresholds relative to the image's own green);
2. **field boundary**: the green pixels closed morphologically, the largest
   regions kept and their convex hull taken (lines, the ball and robots inside
   the field do not cut it; everything above it, such as the hall, the goal
   posts' upper parts, is outside);
3. **white**: brighter than its surroundings by a white top-hat of the value
   channel (wider than any line, narrower than the field), unsaturated, inside
   the field;
4. **line points**: scanlines every ``step`` px, rows and columns; each white
   run of 2..``max_width`` px with green just before and just after is a line
   crossing, its point the top-hat-weighted centroid of the run (sub-pixel,
   unbiased for a blurred symmetric line). A ball seen up close or a post's
   foot gives runs too wide or without green on both sides; what gets through
   lies off the field lines and is left to the robust loss and the gate of the
   problem.

5. **crossings** (with the camera model): L, T and X crossings of the frame's
   straight lines (:mod:`calibrate.targets.field.crossings`), kind L / T / X.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calibrate.exceptions import DetectionError
from calibrate.session.dataset import IMAGE_PATTERN
from calibrate.targets.field.crossings import frame_crossings
from calibrate.targets.field.session import (
    LINE_POINTS_FILE,
    LinePoints,
    load_field_session,
    write_line_points,
)
from ipm.camera import CameraModel

log = logging.getLogger(__name__)

#: Scanline spacing [px] at 640 px image width (scaled with the width).
STEP_PX = 6
#: Widest white run taken for a line, as a fraction of the image width.
MAX_WIDTH_FRACTION = 0.05
#: At most this many line points per image (evenly thinned).
MAX_POINTS = 250


def field_masks(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(green, field, white) bool masks (H, W) of a BGR image (module doc, steps 1-3)."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    hue, sat, val = hsv[..., 0], hsv[..., 1].astype(np.int16), hsv[..., 2].astype(np.int16)
    candidate = (hue >= 35) & (hue <= 95) & (sat >= 60) & (val >= 25)
    if candidate.sum() < 50:
        empty = np.zeros(image.shape[:2], bool)
        return empty, empty, empty
    # relative to this image's green: exposure changes move all of it
    sat_ref = float(np.median(sat[candidate]))
    green = candidate & (sat >= 0.45 * sat_ref)
    height, width = green.shape
    k = max(3, int(round(width / 40)) | 1)
    closed = cv2.morphologyEx(
        green.astype(np.uint8),
        cv2.MORPH_CLOSE,
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)),
    )
    count, labels, stats, _ = cv2.connectedComponentsWithStats(closed, connectivity=8)
    field = np.zeros_like(closed)
    if count > 1:
        # every sizeable region: a line across the image splits the green in two
        areas = stats[1:, cv2.CC_STAT_AREA]
        big = np.flatnonzero(areas >= 0.005 * height * width) + 1
        points = np.column_stack(np.nonzero(np.isin(labels, big)))[:, ::-1].astype(np.int32)
        if len(points) >= 3:  # no sizeable region (green in specks only): no field
            cv2.fillConvexPoly(field, cv2.convexHull(points), 1)
    field = field.astype(bool)
    kt = max(5, int(round(width * 2.5 * MAX_WIDTH_FRACTION)) | 1)
    tophat = cv2.morphologyEx(
        val.astype(np.uint8), cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_RECT, (kt, kt))
    )
    green_val = float(np.median(val[green])) if green.any() else 100.0
    white = field & (tophat >= max(25.0, 0.35 * green_val)) & (sat <= 0.6 * sat_ref)
    return green, field, white


def _runs(mask_line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of the True runs of a 1-D bool array."""
    padded = np.r_[False, mask_line, False].astype(np.int8)
    change = np.flatnonzero(np.diff(padded))
    return change[0::2], change[1::2]


def _scan(
    white: np.ndarray, green: np.ndarray, weight: np.ndarray, step: int, max_width: int, gap: int
) -> list[tuple[float, float]]:
    """Line points of the rows of (white, green, weight) every ``step`` (u, v) = (col, row)."""
    out: list[tuple[float, float]] = []
    length = white.shape[1]
    for row in range(step // 2, white.shape[0], step):
        starts, ends = _runs(white[row])
        for start, end in zip(starts, ends, strict=True):
            width = end - start
            if width < 2 or width > max_width:
                continue
            before, after = start - gap, end - 1 + gap
            if before < 0 or after >= length:
                continue
            if not (
                green[row, max(0, before - 1) : start].any() and green[row, end : after + 2].any()
            ):
                continue
            lo, hi = max(0, start - 1), min(length, end + 1)
            w = weight[row, lo:hi]
            if w.sum() <= 0:
                continue
            centre = float(np.sum(w * np.arange(lo, hi)) / w.sum())
            out.append((centre, float(row)))
    return out


def detect_lines(image: np.ndarray, *, step: int | None = None) -> np.ndarray:
    """(N, 2) line points (u, v) [px] in a BGR image (module doc)."""
    if image.ndim != 3 or image.shape[2] != 3:
        raise DetectionError(f"line detection needs a colour (BGR) image, got shape {image.shape}")
    green, _, white = field_masks(image)
    height, width = white.shape
    step = step or max(2, int(round(STEP_PX * width / 640)))
    max_width = max(3, int(round(MAX_WIDTH_FRACTION * width)))
    gap = max(2, width // 200)
    val = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)[..., 2].astype(np.float32)
    # weight: brightness above the local green level (the top-hat, on a finer kernel)
    kt = max(5, int(round(width * 2.5 * MAX_WIDTH_FRACTION)) | 1)
    weight = cv2.morphologyEx(
        val, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_RECT, (kt, kt))
    )
    weight = np.where(white | np.roll(white, 1, 1) | np.roll(white, -1, 1) | np.roll(white, 1, 0)
                      | np.roll(white, -1, 0), weight, 0.0)  # fmt: skip
    points = _scan(white, green, weight, step, max_width, gap)
    points += [(u, v) for v, u in _scan(white.T, green.T, weight.T, step, max_width, gap)]
    result = np.array(points, dtype=float).reshape(-1, 2)
    if len(result) > MAX_POINTS:
        result = result[np.round(np.linspace(0, len(result) - 1, MAX_POINTS)).astype(int)]
    return result


def detect_frame(
    image: np.ndarray, camera: CameraModel | None, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) pixels and (N,) kinds of one image: line points, then (with ``camera``)
    the crossings among them."""
    found = detect_lines(image)
    kinds = np.full(len(found), "line", "<U4")
    if camera is not None and len(found):
        crossings, crossing_kinds = frame_crossings(found, camera, rng)
        found = np.concatenate([found, crossings])
        kinds = np.concatenate([kinds, crossing_kinds])
    return found, kinds


def detect_line_points(
    images: list[np.ndarray], frame_ids: np.ndarray, camera: CameraModel | None = None
) -> LinePoints:
    """Line points (and with ``camera`` the crossings) of images, one per frame id."""
    rng = np.random.default_rng(0)  # RANSAC: the same points give the same crossings
    frames, pixels, kinds = [], [], []
    for frame_id, image in zip(frame_ids.tolist(), images, strict=True):
        found, kind = detect_frame(image, camera, rng)
        frames.append(np.full(len(found), frame_id, dtype=np.int64))
        pixels.append(found)
        kinds.append(kind)
    if not frames:
        return LinePoints.empty()
    return LinePoints(np.concatenate(frames), np.concatenate(pixels), np.concatenate(kinds))


@dataclass
class LineDetectionReport:
    frames: int = 0
    images: int = 0
    points: int = 0
    crossings: int = 0
    frames_with_points: int = 0
    seconds: float = 0.0

    def summary(self) -> str:
        return (
            f"{self.frames} frames, {self.images} images read\n"
            f"{self.points} line points and {self.crossings} L/T/X crossings in "
            f"{self.frames_with_points} frames ({self.seconds:.1f} s)"
        )

    def to_mapping(self) -> dict[str, object]:
        return {
            "frames": self.frames,
            "images": self.images,
            "line_points": self.points,
            "crossings": self.crossings,
            "frames_with_points": self.frames_with_points,
            "seconds": round(self.seconds, 3),
        }


def detect_field_dataset(
    dataset_dir: str | os.PathLike[str], *, write: bool = True
) -> tuple[LinePoints, LineDetectionReport]:
    """Detect the line points of every frame's image; write line_points.csv atomically."""
    start = time.perf_counter()
    session = load_field_session(dataset_dir, require_points=False, check_images=False)
    dataset = session.dataset
    if dataset.images is None:
        raise DetectionError(
            f"{dataset.root}: no images: expected an '{IMAGE_PATTERN.split('/')[0]}/' directory "
            f"({IMAGE_PATTERN} per frame id) or an 'image' column in frames.csv"
        )
    report = LineDetectionReport(frames=len(dataset.frames))
    rng = np.random.default_rng(0)
    frames, pixels, kinds = [], [], []
    # several cameras (dataset v2): each frame's image through its camera's intrinsics
    models = [dataset.camera_models[name] for name in dataset.frame_cameras()]
    for frame_id, camera in zip(dataset.frames.frame_ids.tolist(), models, strict=True):
        if int(frame_id) not in dataset.images:
            continue
        path = Path(dataset.resolve(dataset.images[int(frame_id)]))
        if not path.is_file():
            raise DetectionError(f"{path}: image not found")
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise DetectionError(f"{path}: cannot read the image (not an image file, or corrupt)")
        report.images += 1
        found, kind = detect_frame(image, camera, rng)
        if len(found):
            report.frames_with_points += 1
        frames.append(np.full(len(found), frame_id, dtype=np.int64))
        pixels.append(found)
        kinds.append(kind)
    points = LinePoints(
        np.concatenate(frames) if frames else np.zeros(0, np.int64),
        np.concatenate(pixels) if pixels else np.zeros((0, 2)),
        np.concatenate(kinds) if kinds else np.zeros(0, "<U4"),
    )
    report.points = int(np.sum(points.kinds == "line"))
    report.crossings = len(points) - report.points
    if write:
        write_line_points(points, dataset.resolve(LINE_POINTS_FILE))
    report.seconds = time.perf_counter() - start
    return points, report
