"""Calibration dataset: ``dataset.yaml`` + ``frames.csv`` + ``detections.csv`` [+ ``imu.csv``]
[+ ``joints.csv``, version 2]: its types and the names of its files and columns.

The contract is docs/dataset-format.md. Version 2 adds several cameras: a
``cameras:`` map of intrinsics in dataset.yaml and a ``camera`` column in
frames.csv naming the camera of each image; version 1 reads unchanged (one
camera named ``camera``). :mod:`calibrate.session.reader` reads and validates a
dataset (DatasetError naming the file and line (CSV) or key (YAML)),
:mod:`calibrate.session.writer` writes every file atomically with ``repr``
floats, so a dataset round-trips bit-exactly; the rules are
:mod:`calibrate.session.checks`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from calibrate.exceptions import CarpetError, DatasetError
from calibrate.registry import DEFAULT_TARGET
from calibrate.session.joint_stream import JointStream
from estimation.imu_log import ImuSamples
from ipm.camera import CameraModel

DATASET_FORMAT = "ipm-calibration-dataset"
DATASET_VERSION = 1
#: The versions this reader reads (a version-2 reader reads version 1 unchanged).
DATASET_VERSIONS = (1, 2)
#: The name of the one camera of a dataset with ``camera:`` (as in the robot config v1).
SINGLE_CAMERA = "camera"
#: frames.csv column naming the camera of each frame (version 2).
CAMERA_COLUMN = "camera"
#: Image of a frame of a several-camera dataset without an ``image`` column.
CAMERA_IMAGE_PATTERN = "images/{camera}/frame_{frame:04d}.png"
DATASET_FILE = "dataset.yaml"
FRAMES_FILE = "frames.csv"
DETECTIONS_FILE = "detections.csv"
IMU_FILE = "imu.csv"
JOINTS_FILE = "joints.csv"
CARPET_FILE = "carpet.yaml"
IMAGES_DIR = "images"
#: Image of a frame when frames.csv has no ``image`` column (``frame`` id).
IMAGE_PATTERN = "images/frame_{:04d}.png"
QUATERNION_COLUMNS = ("imu_qx", "imu_qy", "imu_qz", "imu_qw")
IMAGE_COLUMN = "image"
#: frames.csv columns starting with this are kept in ``FrameTable.extra_columns``.
EXTRA_PREFIX = "extra_"
DETECTION_COLUMNS = ("frame", "marker_id", "u", "v")
CORNER_COLUMNS = ("u0", "v0", "u1", "v1", "u2", "v2", "u3", "v3")
ORIENTATIONS = ("frames", "imu")
#: dataset.yaml keys ipmcal interprets; every other key is kept in ``Dataset.metadata``.
TOP_LEVEL_KEYS = (
    "format",
    "version",
    "robot",
    "camera",
    "camera_info",
    "cameras",
    "carpet",
    "placement",
    "orientation",
)

Orientation = Literal["frames", "imu"]


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _ids(values: Any, name: str) -> np.ndarray:
    """(N,) int64 copy of integer ids; DatasetError for fractional or non-finite values."""
    array = np.asarray(values)
    if array.dtype.kind == "f" and not (
        np.isfinite(array).all() and (array == np.round(array)).all()
    ):
        raise DatasetError(f"{name}: ids must be integers")
    if array.dtype.kind not in "iuf" and array.size:
        raise DatasetError(f"{name}: ids must be integers, got {array.dtype}")
    return np.array(array, dtype=np.int64, copy=True).reshape(-1)


class PointLayout(Protocol):
    """Points with ids at known ground positions (the carpet's markers)."""

    @property
    def ids(self) -> np.ndarray:
        """(M,) the points' ids."""
        ...

    @property
    def positions(self) -> np.ndarray:
        """(M, 2) their positions (x, y) on the ground [m]."""
        ...

    def index_of(self, ids: np.ndarray, missing_ok: bool = False) -> np.ndarray:
        """(N,) the row of each id (-1 for an unknown one with ``missing_ok``)."""
        ...


@dataclass(frozen=True)
class Placement:
    """Feet centre of the robot on the carpet: ``x``, ``y`` [m] and heading ``yaw`` [rad]."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, eq=False)
class FrameTable:
    """``frames.csv``: one row per captured image (arrays are read-only copies).

    Attributes:
        frame_ids: (F,) int64 frame ids, unique.
        stamps: (F,) capture times [s].
        joints: joint name -> (F,) joint positions [rad], in column order.
        imu_quaternions: (F, 4) measured IMU orientation (x, y, z, w), or None.
        extra_columns: ``extra_*`` column name -> (F,) float values (kept, not used).
        cameras: (F,) name of the camera that took each frame (version 2), or None
            (every frame the dataset's one camera).
    """

    frame_ids: np.ndarray
    stamps: np.ndarray
    joints: dict[str, np.ndarray]
    imu_quaternions: np.ndarray | None = None
    extra_columns: dict[str, np.ndarray] = field(default_factory=dict)
    cameras: np.ndarray | None = None

    def __post_init__(self) -> None:
        frame_ids = _ids(self.frame_ids, "FrameTable.frame_ids")
        count = frame_ids.shape[0]
        set_ = object.__setattr__
        set_(self, "frame_ids", _frozen(frame_ids))
        set_(self, "stamps", _frozen(_column(self.stamps, count, "stamps")))
        set_(
            self, "joints", {str(k): _frozen(_column(v, count, k)) for k, v in self.joints.items()}
        )
        set_(
            self,
            "extra_columns",
            {str(k): _frozen(_column(v, count, k)) for k, v in self.extra_columns.items()},
        )
        if self.imu_quaternions is not None:
            quaternions = np.array(self.imu_quaternions, dtype=float, copy=True)
            if quaternions.shape != (count, 4):
                raise DatasetError(
                    f"FrameTable: imu_quaternions must have shape ({count}, 4), "
                    f"got {quaternions.shape}"
                )
            set_(self, "imu_quaternions", _frozen(quaternions))
        if self.cameras is not None:
            names = np.array([str(c) for c in np.asarray(self.cameras).reshape(-1)], dtype=object)
            if names.shape != (count,):
                raise DatasetError(
                    f"FrameTable: cameras must have shape ({count},), got {names.shape}"
                )
            set_(self, "cameras", _frozen(names))
        for name in self.extra_columns:
            if not name.startswith(EXTRA_PREFIX):
                raise DatasetError(
                    f"FrameTable: extra column '{name}' must start with '{EXTRA_PREFIX}'"
                )

    def __len__(self) -> int:
        return int(self.frame_ids.shape[0])

    @property
    def joint_names(self) -> list[str]:
        """Joint column names, in column order."""
        return list(self.joints)

    def row_of(self, frame_ids: Iterable[int] | np.ndarray) -> np.ndarray:
        """(N,) int64 row of each frame id in this table, -1 for unknown ids."""
        query = np.asarray(frame_ids, dtype=np.int64).reshape(-1)
        if len(self) == 0:
            return np.full(query.shape, -1, dtype=np.int64)
        order = np.argsort(self.frame_ids, kind="stable")
        sorted_ids = self.frame_ids[order]
        slot = np.clip(np.searchsorted(sorted_ids, query), 0, sorted_ids.size - 1)
        return np.where(sorted_ids[slot] == query, order[slot], -1).astype(np.int64)


def _column(values: Any, count: int, name: str) -> np.ndarray:
    array = np.array(values, dtype=float, copy=True)
    if array.shape != (count,):
        raise DatasetError(
            f"FrameTable: column '{name}' must have shape ({count},), got {array.shape}"
        )
    return array


@dataclass(frozen=True, eq=False)
class Detections:
    """``detections.csv``: one row per marker detection (arrays are read-only copies).

    Attributes:
        frame_ids: (N,) int64 frame of each detection.
        marker_ids: (N,) int64 marker id.
        pixels: (N, 2) marker centre (u, v) in raw image pixels (OpenCV convention).
        corners: (N, 4, 2) corners in ArUco order [px], or None.
    """

    frame_ids: np.ndarray
    marker_ids: np.ndarray
    pixels: np.ndarray
    corners: np.ndarray | None = None

    def __post_init__(self) -> None:
        frame_ids = _ids(self.frame_ids, "Detections.frame_ids")
        count = frame_ids.shape[0]
        marker_ids = _ids(self.marker_ids, "Detections.marker_ids")
        pixels = np.array(self.pixels, dtype=float, copy=True).reshape(-1, 2)
        if marker_ids.shape != (count,) or pixels.shape != (count, 2):
            raise DatasetError(
                f"Detections: frame_ids {frame_ids.shape}, marker_ids {marker_ids.shape} and "
                f"pixels {pixels.shape} must have shapes (N,), (N,) and (N, 2)"
            )
        set_ = object.__setattr__
        set_(self, "frame_ids", _frozen(frame_ids))
        set_(self, "marker_ids", _frozen(marker_ids))
        set_(self, "pixels", _frozen(pixels))
        if self.corners is not None:
            corners = np.array(self.corners, dtype=float, copy=True)
            if corners.shape != (count, 4, 2):
                raise DatasetError(
                    f"Detections: corners must have shape ({count}, 4, 2), got {corners.shape}"
                )
            set_(self, "corners", _frozen(corners))

    def __len__(self) -> int:
        return int(self.frame_ids.shape[0])

    @classmethod
    def empty(cls, with_corners: bool = False) -> Detections:
        """No detections."""
        return cls(
            frame_ids=np.zeros(0, dtype=np.int64),
            marker_ids=np.zeros(0, dtype=np.int64),
            pixels=np.zeros((0, 2)),
            corners=np.zeros((0, 4, 2)) if with_corners else None,
        )


@dataclass(frozen=True, eq=False)
class Dataset:
    """A calibration dataset (dataset v1), validated.

    ``root`` is the dataset directory (None for an in-memory dataset);
    ``robot_urdf`` / ``robot_config`` are the strings of dataset.yaml (a path
    relative to ``root`` or a bundled robot name); ``images`` maps frame id to
    an image path relative to ``root`` (None: no images); ``metadata`` holds
    the dataset.yaml keys ipmcal does not interpret.

    ``cameras`` (version 2) maps camera name -> intrinsics, in dataset.yaml
    order; None means the one camera ``camera`` (named :data:`SINGLE_CAMERA`).
    With several cameras ``camera`` is the first of them, and
    ``frames.cameras`` names each frame's camera.
    """

    root: Path | None
    robot_urdf: str
    robot_config: str | None
    camera: CameraModel
    #: the target's points at known positions (the carpet's markers; None: a target
    #: without them, the field)
    carpet: PointLayout | None
    placement: Placement
    orientation: Orientation
    frames: FrameTable
    detections: Detections
    imu: ImuSamples | None = None
    images: dict[int, str] | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    cameras: dict[str, CameraModel] | None = None
    #: dataset v2 ``joints.csv``: the source of every frame's joints it names
    joint_stream: JointStream | None = None

    @property
    def target(self) -> str:
        """What the dataset calibrates against (``target`` in dataset.yaml)."""
        return str(self.metadata.get("target", DEFAULT_TARGET))

    @property
    def version(self) -> int:
        """The dataset version this dataset needs (2 with a joint stream or ``cameras``,
        else 1)."""
        if self.joint_stream is not None or self.cameras is not None:
            return 2
        return DATASET_VERSION

    def frame_joints(self, time_offset: float = 0.0) -> dict[str, np.ndarray]:
        """Joint name -> (F,) joint positions of every frame [rad or m].

        Joints of the stream (joints.csv) are its trajectory (smoothed over
        50 ms, :mod:`calibrate.session.joint_stream`) interpolated at ``stamp +
        time_offset`` [s]; joints only in frames.csv are taken as recorded
        there (frames.csv columns of joints the stream has are not used).
        """
        joints = dict(self.frames.joints)
        if self.joint_stream is not None:
            times = self.frames.stamps + float(time_offset)
            joints.update(self.joint_stream.trajectory.at(times))
        return joints

    @property
    def camera_models(self) -> dict[str, CameraModel]:
        """Camera name -> intrinsics (``{"camera": camera}`` for a one-camera dataset)."""
        return dict(self.cameras) if self.cameras else {SINGLE_CAMERA: self.camera}

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(self.camera_models)

    def frame_cameras(self) -> np.ndarray:
        """(F,) object array: the name of each frame's camera."""
        if self.frames.cameras is not None:
            return self.frames.cameras
        return np.full(len(self.frames), self.camera_names[0], dtype=object)

    def detection_cameras(self) -> np.ndarray:
        """(N,) object array: the name of the camera of each detection's frame."""
        return self.frame_cameras()[self.detection_frame_index()]

    def detection_frame_index(self) -> np.ndarray:
        """(N,) int64 row in ``frames`` of each detection."""
        rows = self.frames.row_of(self.detections.frame_ids)
        if (rows < 0).any():
            bad = int(self.detections.frame_ids[np.flatnonzero(rows < 0)[0]])
            raise DatasetError(f"{DETECTIONS_FILE}: frame {bad} is not in {FRAMES_FILE}")
        return rows

    def marker_positions(self) -> np.ndarray:
        """(N, 2) true carpet position (x, y) [m] of each detection's marker."""
        try:
            rows = self.carpet.index_of(self.detections.marker_ids)
        except CarpetError as error:
            raise DatasetError(f"{DETECTIONS_FILE}: {error}") from None
        return self.carpet.positions[rows]

    def resolve(self, path_in_yaml: str | os.PathLike[str]) -> Path:
        """``path_in_yaml`` (relative to dataset.yaml, or absolute) as a filesystem path."""
        path = Path(path_in_yaml)
        if path.is_absolute():
            return path
        if self.root is None:
            raise DatasetError(
                f"cannot resolve '{path_in_yaml}': this dataset has no directory (root is None)"
            )
        return self.root / path

    def require_joints(self, names: Iterable[str], fixed: Mapping[str, float]) -> None:
        """Raise DatasetError unless every joint in ``names`` has a column or a fixed value."""
        names = list(names)
        have = set(self.frames.joints)
        where = FRAMES_FILE
        if self.joint_stream is not None:
            have |= set(self.joint_stream.joints)
            where = f"{JOINTS_FILE} (and {FRAMES_FILE})"
        missing = [n for n in names if n not in have and n not in fixed]
        if missing:
            raise DatasetError(
                f"{where}: missing joint column(s) {', '.join(missing)}; the robot has "
                f"joints {', '.join(names)}; fix them with fixed_joints in the robot config"
            )


def default_image_paths(table: FrameTable, several: bool) -> dict[int, str]:
    """Each frame's image path when frames.csv has no ``image`` column:
    ``images/frame_0007.png``, or ``images/<camera>/frame_0007.png`` with several cameras."""
    ids = table.frame_ids.tolist()
    if not several or table.cameras is None:
        return {int(i): IMAGE_PATTERN.format(int(i)) for i in ids}
    return {
        int(i): CAMERA_IMAGE_PATTERN.format(camera=c, frame=int(i))
        for i, c in zip(ids, table.cameras.tolist(), strict=True)
    }


def looks_like_path(text: str) -> bool:
    """Whether a robot reference of dataset.yaml is a file path (else a bundled robot name)."""
    return "/" in text or "\\" in text or Path(text).suffix != ""
