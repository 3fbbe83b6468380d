"""ArUco marker detection on carpet images -> dataset ``Detections``.

OpenCV's ArUco detector finds and decodes the markers (contour corner
refinement); ``refine_corners`` then fits each outer edge of the black square
to the grey-level gradient and intersects the edge lines. Centres are the
intersection of the two diagonals of the four refined corners (the projective
image of the square's centre, unlike the corner mean). Ids that are not on the
carpet are left out and counted.

Why not CORNER_REFINE_SUBPIX: on rendered 640x480 carpet images (markers of
16-30 px, modules of 2-4 px) cornerSubPix left 0.6-0.9 px corner errors
whatever its window (see docs/carpet.md); contour refinement plus the edge fit
gives about 0.15 px RMS centres.

Image of a frame (``detect_dataset``): the ``image`` column of frames.csv when
there is one (path relative to the dataset directory; empty = no image), else
``images/frame_%04d.png`` by frame id.
"""

from __future__ import annotations

import functools
import logging
import math
import multiprocessing
import os
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import cv2
import numpy as np

from calibrate.exceptions import DetectionError
from calibrate.session.dataset import (
    CAMERA_IMAGE_PATTERN,
    DETECTIONS_FILE,
    IMAGE_PATTERN,
    Detections,
)
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_detections
from calibrate.targets.carpet.layout import Carpet, aruco_dictionary
from robot_description.plumbing.progress import Progress

log = logging.getLogger(__name__)


def detector_parameters() -> cv2.aruco.DetectorParameters:
    """ArUco parameters for small markers (down to ~16 px) in 640x480 images."""
    params = cv2.aruco.DetectorParameters()
    params.adaptiveThreshWinSizeMin = 3
    params.adaptiveThreshWinSizeMax = 33
    params.adaptiveThreshWinSizeStep = 10
    params.adaptiveThreshConstant = 7
    params.minMarkerPerimeterRate = 0.02  # 0.02 * 640 = 13 px perimeter
    params.maxMarkerPerimeterRate = 4.0
    params.polygonalApproxAccuracyRate = 0.05
    params.minCornerDistanceRate = 0.05
    params.minDistanceToBorder = 2
    params.minMarkerDistanceRate = 0.05
    # Contour refinement is only the start for refine_corners (module docstring).
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
    params.cornerRefinementWinSize = 3
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    params.perspectiveRemovePixelPerCell = 6
    params.perspectiveRemoveIgnoredMarginPerCell = 0.2
    return params


@functools.cache
def _detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    return cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), detector_parameters())


@dataclass(frozen=True, eq=False)
class DetectedMarkers:
    """Markers found in one image.

    Attributes:
        ids: (K,) int64 marker ids (only ids on the carpet).
        centres: (K, 2) diagonal intersections [px], OpenCV pixel convention.
        corners: (K, 4, 2) corners in ArUco order (top-left, top-right,
            bottom-right, bottom-left of the marker) [px].
        unknown_ids: (J,) int64 decoded ids that are not on the carpet (left out).
    """

    ids: np.ndarray
    centres: np.ndarray
    corners: np.ndarray
    unknown_ids: np.ndarray

    def __len__(self) -> int:
        return int(self.ids.shape[0])


def diagonal_intersection(corners: np.ndarray) -> np.ndarray:
    """(K, 2) intersection of the diagonals 0-2 and 1-3 of (K, 4, 2) quadrilaterals."""
    corners = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
    p0, p1, p2, p3 = (corners[:, i] for i in range(4))
    d1 = p2 - p0
    d2 = p3 - p1
    r = p1 - p0
    denom = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    s = (r[:, 0] * d2[:, 1] - r[:, 1] * d2[:, 0]) / denom
    return p0 + s[:, None] * d1


EDGE_STEP_PX = 0.25  # sampling step along an edge's normal [px]
EDGE_REACH_PX = 4.0  # longest profile half-length [px]
EDGE_SAMPLES = 12  # profiles per edge
MAX_REFINE_MOVE_PX = 1.5  # larger moves mean a lost edge: keep the detector's corners


def refine_corners(
    image: np.ndarray, corners: np.ndarray, bits: int, iterations: int = 3
) -> np.ndarray:
    """(K, 4, 2) corners refined by fitting the four outer edges of each marker.

    For each edge, ``EDGE_SAMPLES`` grey-level profiles along the outward normal
    give the edge position as the centroid of the dark -> light gradient within
    0.8 module of the current edge (so the border module's inner edge and the
    data cells are never used); a weighted total-least-squares line is fitted
    and adjacent lines are intersected. A marker whose corners would move more
    than ``MAX_REFINE_MOVE_PX`` keeps its input corners.

    Args:
        image: (H, W) grey image.
        corners: (K, 4, 2) corners in ArUco order [px].
        bits: data bits per marker side (the square is bits + 2 modules wide).
    """
    grey = np.asarray(image, dtype=np.float32)
    start = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
    quads = start.copy()
    count = quads.shape[0]
    if count == 0:
        return quads
    half = int(math.ceil(EDGE_REACH_PX / EDGE_STEP_PX))
    offsets = np.arange(-half, half + 1) * EDGE_STEP_PX  # (P,)
    mids = 0.5 * (offsets[1:] + offsets[:-1])  # (P-1,) where the differences sit
    along = np.linspace(0.2, 0.8, EDGE_SAMPLES)  # skip the corners, where edges meet
    for _ in range(iterations):
        a = quads
        b = np.roll(quads, -1, axis=1)  # edge k runs from corner k to corner k+1
        length = np.linalg.norm(b - a, axis=2, keepdims=True)
        direction = (b - a) / length
        normal = np.stack([direction[..., 1], -direction[..., 0]], axis=-1)
        middle = 0.5 * (a + b)
        outward = np.sign(((middle - quads.mean(axis=1, keepdims=True)) * normal).sum(-1))
        normal = normal * outward[..., None]
        # Thickness across each edge (to the opposite edge) sets the module size.
        thickness = np.abs(((np.roll(middle, -2, axis=1) - middle) * normal).sum(-1))
        reach = np.clip(0.8 * thickness / (bits + 2), 0.75, EDGE_REACH_PX)  # (K, 4)
        base = a[:, :, None, :] + along[None, None, :, None] * (b - a)[:, :, None, :]
        points = base[..., None, :] + offsets[:, None] * normal[:, :, None, None, :]
        flat = points.reshape(-1, offsets.size, 2).astype(np.float32)
        values = cv2.remap(
            grey, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).reshape(points.shape[:-1])
        weight = np.clip(np.diff(values, axis=-1), 0.0, None)  # dark inside -> light outside
        weight *= (np.abs(mids)[None, None, :] <= reach[..., None])[:, :, None, :]
        strength = weight.sum(-1)  # (K, 4, S)
        shift = (weight * mids).sum(-1) / np.where(strength > 0, strength, 1.0)
        edge = base + shift[..., None] * normal[:, :, None, :]  # (K, 4, S, 2)
        total = strength.sum(-1, keepdims=True)
        w = strength / np.where(total > 0, total, 1.0)
        centre = (edge * w[..., None]).sum(2)  # (K, 4, 2) weighted centroid of the edge
        spread = edge - centre[:, :, None, :]
        scatter = np.einsum("kesi,kesj->keij", spread * w[..., None], spread)
        _, vectors = np.linalg.eigh(scatter)
        line = vectors[..., :, 1]  # main axis of each edge (K, 4, 2)
        # Corner k = edge k-1 intersected with edge k.
        p1, d1 = np.roll(centre, 1, axis=1), np.roll(line, 1, axis=1)
        denom = d1[..., 0] * line[..., 1] - d1[..., 1] * line[..., 0]
        r = centre - p1
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (r[..., 0] * line[..., 1] - r[..., 1] * line[..., 0]) / denom
        refined = p1 + s[..., None] * d1
        ok = (
            np.isfinite(refined).all(axis=(1, 2))
            & (total[..., 0] > 0).all(axis=1)
            & (np.abs(refined - start).max(axis=(1, 2)) < MAX_REFINE_MOVE_PX)
        )
        quads[ok] = refined[ok]
    return quads


def detect_markers(image: np.ndarray, carpet: Carpet) -> DetectedMarkers:
    """Detect the carpet's markers in ``image`` ((H, W) or (H, W, 3) BGR uint8)."""
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise DetectionError(
            f"detect_markers: expected an (H, W) or (H, W, 3) uint8 image, "
            f"got {image.dtype} {image.shape}"
        )
    if image.ndim == 3:
        if image.shape[2] != 3:
            raise DetectionError(f"detect_markers: expected 3 channels, got {image.shape[2]}")
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    corners, ids, _ = _detector(carpet.dictionary).detectMarkers(image)
    if ids is None or len(ids) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return DetectedMarkers(empty, np.zeros((0, 2)), np.zeros((0, 4, 2)), empty)
    ids = ids.reshape(-1).astype(np.int64)
    quads = np.array(corners, dtype=float).reshape(-1, 4, 2)
    on_carpet = carpet.index_of(ids, missing_ok=True) >= 0
    quads = refine_corners(image, quads[on_carpet], carpet.bits)
    return DetectedMarkers(
        ids=ids[on_carpet],
        centres=diagonal_intersection(quads),
        corners=quads,
        unknown_ids=ids[~on_carpet],
    )


@dataclass
class DetectionReport:
    """What ``detect_dataset`` did: counts of frames, images and detections."""

    frames: int = 0
    images: int = 0
    frames_without_image: int = 0
    frames_with_detections: int = 0
    detections: int = 0
    unknown_ids: Counter[int] = field(default_factory=Counter)
    seconds: float = 0.0

    def summary(self) -> str:
        """A few lines for the terminal."""
        lines = [
            f"{self.frames} frames, {self.images} images read "
            f"({self.frames_without_image} frames without an image)",
            f"{self.detections} detections in {self.frames_with_detections} frames "
            f"({self.seconds:.1f} s)",
        ]
        if self.unknown_ids:
            total = sum(self.unknown_ids.values())
            shown = ", ".join(f"{i} ({n}x)" for i, n in sorted(self.unknown_ids.items())[:10])
            lines.append(f"{total} detections of ids not on the carpet left out: {shown}")
        return "\n".join(lines)

    def to_mapping(self) -> dict[str, object]:
        """The counts as plain types (for ``--json``)."""
        return {
            "frames": self.frames,
            "images": self.images,
            "frames_without_image": self.frames_without_image,
            "frames_with_detections": self.frames_with_detections,
            "detections": self.detections,
            "unknown_ids": {str(i): n for i, n in sorted(self.unknown_ids.items())},
            "seconds": round(self.seconds, 3),
        }


def read_image(path: Path) -> np.ndarray:
    """(H, W) uint8 grey image at ``path``; raises DetectionError naming the file."""
    if not path.is_file():
        raise DetectionError(f"{path}: image not found")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise DetectionError(f"{path}: cannot read the image (not an image file, or corrupt)")
    return image


_worker_carpet: Carpet | None = None


def _init_worker(carpet: Carpet) -> None:
    global _worker_carpet
    cv2.setNumThreads(1)
    _worker_carpet = carpet


def _detect_file(path: str) -> tuple[str, DetectedMarkers | DetectionError]:
    carpet = _worker_carpet
    if carpet is None:
        return path, DetectionError("detection worker started without a carpet")
    try:
        return path, detect_markers(read_image(Path(path)), carpet)
    except DetectionError as error:
        return path, error


def _results(
    paths: list[str], carpet: Carpet, workers: int
) -> Iterator[tuple[str, DetectedMarkers | DetectionError]]:
    if workers <= 1 or len(paths) < 2:
        _init_worker(carpet)
        for path in paths:
            yield _detect_file(path)
        return
    # spawn, not fork: a forked child can inherit OpenCV's thread pool mid-state.
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, initializer=_init_worker, initargs=(carpet,)) as pool:
        yield from pool.imap(_detect_file, paths, chunksize=4)


def detect_dataset(
    dataset_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    write: bool = True,
    progress: bool = False,
    stream: TextIO | None = None,
) -> tuple[Detections, DetectionReport]:
    """Detect markers in every frame's image of a dataset; write detections.csv atomically.

    The dataset is loaded (and validated) without needing detections.csv.
    ``workers`` > 1 detects in that many processes. ``progress`` shows a progress
    line on ``stream`` (default stderr).

    Raises:
        DatasetError: the dataset is invalid.
        DetectionError: no images, or a missing / unreadable image (named).
    """
    if workers < 1:
        raise DetectionError(f"workers must be >= 1, got {workers}")
    start = time.perf_counter()
    dataset = load_dataset(dataset_dir, require_detections=False, check_images=False)
    if dataset.images is None:
        pattern = IMAGE_PATTERN
        if dataset.cameras is not None and len(dataset.cameras) > 1:
            pattern = CAMERA_IMAGE_PATTERN.replace("{frame:04d}", "%04d")  # several cameras
        raise DetectionError(
            f"{dataset.root}: no images: expected an '{IMAGE_PATTERN.split('/')[0]}/' directory "
            f"({pattern} per frame id) or an 'image' column in frames.csv"
        )
    report = DetectionReport(frames=len(dataset.frames))
    frame_ids = [int(i) for i in dataset.frames.frame_ids.tolist() if int(i) in dataset.images]
    report.frames_without_image = report.frames - len(frame_ids)
    paths = [str(dataset.resolve(dataset.images[i])) for i in frame_ids]
    log.info(
        "%s: %d frames, %d with an image; detecting with %d process(es)",
        dataset.root, report.frames, len(paths), workers,
    )  # fmt: skip
    bar = Progress(len(paths), "detect", stream, progress)
    parts_frames, parts_ids, parts_centres, parts_corners = [], [], [], []
    for done, (frame_id, (path, result)) in enumerate(
        zip(frame_ids, _results(paths, dataset.carpet, workers), strict=True), start=1
    ):
        if isinstance(result, DetectionError):
            raise DetectionError(f"{path}: {result}" if path not in str(result) else str(result))
        report.images += 1
        report.unknown_ids.update(result.unknown_ids.tolist())
        log.debug("frame %d: %d markers (%s)", frame_id, len(result), path)
        if len(result):
            report.frames_with_detections += 1
            parts_frames.append(np.full(len(result), frame_id, dtype=np.int64))
            parts_ids.append(result.ids)
            parts_centres.append(result.centres)
            parts_corners.append(result.corners)
        bar.update(done)
    if parts_ids:
        detections = Detections(
            frame_ids=np.concatenate(parts_frames),
            marker_ids=np.concatenate(parts_ids),
            pixels=np.concatenate(parts_centres),
            corners=np.concatenate(parts_corners),
        )
    else:
        detections = Detections.empty(with_corners=True)
    report.detections = len(detections)
    if write:
        write_detections(detections, dataset.resolve(DETECTIONS_FILE))
        log.info("wrote %s", dataset.resolve(DETECTIONS_FILE))
    report.seconds = time.perf_counter() - start
    log.info(
        "%d detections in %d of %d images (%.1f s)",
        report.detections, report.frames_with_detections, report.images, report.seconds,
    )  # fmt: skip
    return detections, report
