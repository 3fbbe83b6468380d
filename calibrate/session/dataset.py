"""Calibration dataset: ``dataset.yaml`` + ``frames.csv`` + ``detections.csv`` [+ ``imu.csv``]
[+ ``joints.csv``, version 2].

The contract is docs/dataset-format.md. Version 2 adds several cameras: a
``cameras:`` map of intrinsics in dataset.yaml and a ``camera`` column in
frames.csv naming the camera of each image; version 1 reads unchanged (one
camera named ``camera``). ``load_dataset`` validates everything
on load and raises DatasetError naming the file and line (CSV) or key (YAML);
``write_dataset`` writes every file atomically with ``repr`` floats, so a
dataset round-trips bit-exactly.
"""

from __future__ import annotations

import csv
import io
import logging
import os
import shutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from calibrate.exceptions import CarpetError, DatasetError
from calibrate.session.joint_stream import JointStream
from calibrate.targets import registry
from calibrate.targets.carpet.layout import Carpet, carpet_yaml, load_carpet
from estimation.exceptions import ImuDataError
from estimation.imu_log import ImuSamples, read_imu_csv, write_imu_csv
from ipm.camera import CameraModel
from robot_description.config import CAMERA_NAME
from robot_description.plumbing.errors import IpmcalError
from robot_description.plumbing.files import atomic_path, atomic_write_text, output_error
from robot_description.plumbing.safe_yaml import read_yaml
from robot_description.plumbing.text import read_text
from robot_description.plumbing.values import finite_number, shown_value

log = logging.getLogger(__name__)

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
#: Longest joints.csv sample interval [s] a frame's joints may be interpolated across.
MAX_JOINT_GAP_S = 0.25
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
#: Largest accepted |joint reading| in frames.csv [rad or m]: beyond it, a broken logger.
MAX_JOINT_VALUE = 1e3
#: How far [px] a detected marker centre may lie beyond the image border.
IMAGE_TOLERANCE_PX = 1.0
#: Largest |frame| / |marker_id| (exact in a float64 column).
MAX_ID = 2**53
#: Largest accepted | |q| - 1 | of an imu_q* quaternion.
QUATERNION_TOLERANCE = 1e-3
ORIENTATIONS = ("frames", "imu")
#: What a dataset calibrates against (``target`` in dataset.yaml; default carpet).
#: A ``field`` dataset (calibrate/targets/field/) has no carpet and no detections.csv:
#: its ``field`` key names the field.yaml and line_points.csv holds its detections.
TARGETS = ("carpet", "field")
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
    carpet: Carpet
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


# ----------------------------------------------------------------------------- YAML


def _read_yaml(path: Path) -> Any:
    if not path.exists():
        raise DatasetError(f"{path}: file not found (a dataset needs {DATASET_FILE})")
    # one reader for all YAML: unique keys, aliases and nesting bounded, one-line errors
    return read_yaml(path, DatasetError, name=path.name, fast=True)


def _number(value: Any, where: str) -> float:
    number = finite_number(value)
    if number is None:
        raise DatasetError(f"{where}: expected a finite number, got {shown_value(value)}")
    return number


def _looks_like_path(text: str) -> bool:
    return "/" in text or "\\" in text or Path(text).suffix != ""


def _robot_reference(root: Path, value: Any, key: str, required: bool) -> str | None:
    where = f"{DATASET_FILE}: {key}"
    if value is None:
        if required:
            raise DatasetError(f"{where}: missing (a URDF path or a bundled robot name)")
        return None
    if not isinstance(value, str) or not value.strip():
        raise DatasetError(f"{where}: expected a file path or a bundled robot name, got {value!r}")
    if _looks_like_path(value) and not (root / value).is_file():
        raise DatasetError(f"{where}: file '{value}' not found (looked in {root})")
    return value


def _load_camera(root: Path, mapping: Mapping[str, Any]) -> CameraModel:
    camera = mapping.get("camera")
    info = mapping.get("camera_info")
    if camera is not None and info is not None:
        raise DatasetError(f"{DATASET_FILE}: give either 'camera' or 'camera_info', not both")
    if camera is None and info is None:
        raise DatasetError(
            f"{DATASET_FILE}: missing key 'camera' (inline intrinsics or camera_info: FILE)"
        )
    key = "camera_info"
    if isinstance(camera, Mapping) and set(camera) == {"camera_info"}:
        info, key = camera["camera_info"], "camera.camera_info"
    elif isinstance(camera, str):
        info, key = camera, "camera"
    if info is not None:
        if not isinstance(info, str):
            raise DatasetError(f"{DATASET_FILE}: {key}: expected a file name, got {info!r}")
        path = root / info
        if not path.is_file():
            raise DatasetError(f"{DATASET_FILE}: {key}: file '{info}' not found (in {root})")
        try:
            return CameraModel.from_file(path)
        except IpmcalError as error:
            raise DatasetError(f"{DATASET_FILE}: {key}: {error}") from None
    if not isinstance(camera, Mapping):
        raise DatasetError(f"{DATASET_FILE}: camera: expected a mapping of intrinsics")
    try:
        return CameraModel.from_mapping(camera, f"{DATASET_FILE}: camera")
    except IpmcalError as error:
        raise DatasetError(str(error)) from None


def _load_cameras(
    root: Path, mapping: Mapping[str, Any], version: int
) -> tuple[CameraModel, dict[str, CameraModel] | None]:
    """The first (or only) camera, and the ``cameras:`` map of a version-2 dataset (or None)."""
    value = mapping.get("cameras")
    if value is None:
        return _load_camera(root, mapping), None
    if version < 2:
        raise DatasetError(
            f"{DATASET_FILE}: cameras: several cameras need 'version: 2' (got version {version})"
        )
    for key in ("camera", "camera_info"):
        if key in mapping:
            raise DatasetError(
                f"{DATASET_FILE}: give either '{key}' or 'cameras', not both"
            )
    if not isinstance(value, Mapping) or not value:
        raise DatasetError(
            f"{DATASET_FILE}: cameras: expected a map camera name -> intrinsics, got {value!r}"
        )
    cameras: dict[str, CameraModel] = {}
    for name, entry in value.items():
        if not isinstance(name, str) or not CAMERA_NAME.match(name):
            raise DatasetError(
                f"{DATASET_FILE}: cameras: {name!r} is not a camera name (letters, digits, "
                "'_', '-', '.'; as in the robot config's cameras)"
            )
        key = f"cameras.{name}"
        # the same forms as the top-level camera key: inline, {camera_info: FILE} or FILE
        try:
            cameras[name] = _load_camera(root, {"camera": entry})
        except DatasetError as error:
            raise DatasetError(
                str(error).replace(f"{DATASET_FILE}: camera", f"{DATASET_FILE}: {key}", 1)
            ) from None
    return next(iter(cameras.values())), cameras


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


def dataset_target(path: str | os.PathLike[str]) -> str:
    """The ``target:`` a dataset's dataset.yaml names (``carpet`` when it names none, or
    when the file cannot be read: the carpet's loader then says why); a name that no
    target has raises :class:`DatasetError`."""
    path = Path(path)
    yaml_path = path if path.suffix in (".yaml", ".yml") else path / DATASET_FILE
    if not yaml_path.is_file():
        return registry.DEFAULT_TARGET
    try:
        mapping = read_yaml(yaml_path, DatasetError, DATASET_FILE)
    except DatasetError:
        return registry.DEFAULT_TARGET
    if not isinstance(mapping, dict):
        return registry.DEFAULT_TARGET
    target = mapping.get("target", registry.DEFAULT_TARGET)
    if target not in registry.names():
        raise DatasetError(
            f"{DATASET_FILE}: target: expected one of {', '.join(registry.names())}, "
            f"got {target!r}"
        )
    return target


def no_carpet() -> Carpet:
    """The empty carpet of a ``target: field`` dataset (no markers)."""
    return Carpet(dictionary="DICT_4X4_1000", size=(1.0, 1.0), markers=())


def _load_placement(value: Any) -> Placement:
    if value is None:
        return Placement()
    if not isinstance(value, Mapping):
        raise DatasetError(f"{DATASET_FILE}: placement: expected {{x, y, yaw}} [m, m, rad]")
    unknown = sorted(str(k) for k in value if k not in ("x", "y", "yaw"))
    if unknown:
        raise DatasetError(
            f"{DATASET_FILE}: placement: unknown key(s) {', '.join(unknown)}; valid: x, y, yaw"
        )
    return Placement(
        **{
            k: _number(value[k], f"{DATASET_FILE}: placement.{k}")
            for k in ("x", "y", "yaw")
            if k in value
        }
    )


# ------------------------------------------------------------------------------ CSV


def _read_text(path: Path) -> str:
    if not path.exists():
        raise DatasetError(f"{path.name}: file not found in {path.parent}")
    return read_text(path, DatasetError, name=path.name)


def _header(name: str, fields: list[str]) -> list[str]:
    columns = [c.strip() for c in fields]
    if columns:
        columns[0] = columns[0].lstrip("\ufeff").strip()
    if not any(columns):
        raise DatasetError(f"{name}:1: empty header line")
    duplicates = sorted({c for c in columns if columns.count(c) > 1})
    if duplicates:
        raise DatasetError(f"{name}:1: duplicate column(s) {', '.join(duplicates)}")
    if "" in columns:
        raise DatasetError(f"{name}:1: empty column name (column {columns.index('') + 1})")
    return columns


def _parse_numbers(
    name: str, column: str, fields: list[str], lines: list[int], integer: bool
) -> np.ndarray:
    """Parse one column; on failure find the first bad line (slow path)."""
    dtype = np.int64 if integer else np.float64
    try:
        # Python's float() reads "1_0" as 10; a CSV number has no underscores
        if not any("_" in f for f in fields):
            return np.array([f.strip() for f in fields], dtype=dtype)
    except (ValueError, OverflowError):
        pass
    for text, line in zip(fields, lines, strict=True):
        if not _number_text(text, dtype):
            kind = "an integer" if integer else "a number"
            raise DatasetError(
                f"{name}:{line}: column '{column}': expected {kind}, got {text.strip()!r}"
            ) from None
    raise DatasetError(f"{name}: column '{column}': cannot parse")  # pragma: no cover


def _number_text(text: str, dtype: type = np.float64) -> bool:
    """Whether ``text`` is one CSV number of ``dtype`` (no underscores: "1_0" is not 10)."""
    if "_" in text:
        return False
    try:
        np.array([text.strip()], dtype=dtype)
    except (ValueError, OverflowError):
        return False
    return True


def _check_finite(name: str, column: str, values: np.ndarray, lines: Any) -> None:
    if values.size == 0:
        return
    bad = np.flatnonzero(~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1))
    if bad.size:
        row = int(bad[0])
        raise DatasetError(
            f"{name}:{lines[row]}: column '{column}': non-finite value "
            f"{values[row].tolist()!r}; every number must be finite"
        )


@dataclass
class _FramesFile:
    table: FrameTable
    lines: list[int]
    image_paths: list[str] | None


def _read_frames(path: Path, camera_column: bool = False) -> _FramesFile:
    """frames.csv; with ``camera_column`` (version 2) a ``camera`` column is names, not a joint."""
    name = path.name
    text = _read_text(path)
    reader = csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except csv.Error as error:
        # e.g. a field over csv.field_size_limit() (131072 characters): no frames.csv has one
        raise DatasetError(f"{name}:{reader.line_num}: not a CSV row: {error}") from None
    if not rows:
        raise DatasetError(f"{name}:1: empty file; expected a header frame,stamp,<joints...>")
    columns = _header(name, rows[0])
    for required in ("frame", "stamp"):
        if required not in columns:
            raise DatasetError(
                f"{name}:1: missing required column '{required}' "
                f"(header: frame,stamp,<joint columns...>,imu_qx,imu_qy,imu_qz,imu_qw)"
            )
    present = [q for q in QUATERNION_COLUMNS if q in columns]
    if present and len(present) != 4:
        missing = [q for q in QUATERNION_COLUMNS if q not in columns]
        raise DatasetError(
            f"{name}:1: incomplete quaternion: missing column(s) {', '.join(missing)} "
            f"(need all of {','.join(QUATERNION_COLUMNS)})"
        )
    data = [(i + 1, r) for i, r in enumerate(rows) if i > 0 and any(f.strip() for f in r)]
    lines = [line for line, _ in data]
    for line, row in data:
        if len(row) != len(columns):
            raise DatasetError(
                f"{name}:{line}: {len(row)} fields, expected {len(columns)} (as in the header)"
            )
    if not data:
        raise DatasetError(f"{name}: no frames after the header")
    cells = {c: [r[i] for _, r in data] for i, c in enumerate(columns)}
    frame_ids = _parse_numbers(name, "frame", cells["frame"], lines, integer=True)
    stamps = _parse_numbers(name, "stamp", cells["stamp"], lines, integer=False)
    _check_finite(name, "stamp", stamps, lines)
    reserved = {"frame", "stamp", IMAGE_COLUMN, *QUATERNION_COLUMNS}
    cameras = None
    if camera_column and CAMERA_COLUMN in cells:
        reserved.add(CAMERA_COLUMN)
        cameras = np.array([c.strip() for c in cells[CAMERA_COLUMN]], dtype=object)
        empty = [line for line, c in zip(lines, cameras, strict=True) if not c]
        if empty:
            raise DatasetError(
                f"{name}:{empty[0]}: column '{CAMERA_COLUMN}': empty; every frame names its camera"
            )
    joints: dict[str, np.ndarray] = {}
    extras: dict[str, np.ndarray] = {}
    for column in columns:
        if column in reserved:
            continue
        values = _parse_numbers(name, column, cells[column], lines, integer=False)
        if column.startswith(EXTRA_PREFIX):
            extras[column] = values  # not interpreted: may be non-finite
        else:
            _check_finite(name, column, values, lines)
            joints[column] = values
    quaternions = None
    if present:
        quaternions = np.column_stack(
            [_parse_numbers(name, q, cells[q], lines, integer=False) for q in QUATERNION_COLUMNS]
        )
        _check_finite(name, "imu_q*", quaternions, lines)
    image_paths = [c.strip() for c in cells[IMAGE_COLUMN]] if IMAGE_COLUMN in cells else None
    table = FrameTable(frame_ids, stamps, joints, quaternions, extras, cameras)
    return _FramesFile(table, lines, image_paths)


def _read_detections(path: Path) -> tuple[Detections, np.ndarray]:
    """Detections and the (N,) file line number of each."""
    name = path.name
    text = _read_text(path)
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DatasetError(f"{name}:1: empty header; expected {','.join(DETECTION_COLUMNS)}")
    columns = _header(name, lines[0].split(","))
    for required in DETECTION_COLUMNS:
        if required not in columns:
            raise DatasetError(
                f"{name}:1: missing required column '{required}' "
                f"(header: {','.join(DETECTION_COLUMNS)}[,{','.join(CORNER_COLUMNS)}])"
            )
    corner_present = [c for c in CORNER_COLUMNS if c in columns]
    if corner_present and len(corner_present) != len(CORNER_COLUMNS):
        missing = [c for c in CORNER_COLUMNS if c not in columns]
        raise DatasetError(
            f"{name}:1: incomplete corners: missing column(s) {', '.join(missing)} "
            f"(corners need all of {','.join(CORNER_COLUMNS)})"
        )
    unknown = [c for c in columns if c not in DETECTION_COLUMNS and c not in CORNER_COLUMNS]
    if unknown:
        raise DatasetError(
            f"{name}:1: unknown column(s) {', '.join(unknown)}; valid columns: "
            f"{','.join(DETECTION_COLUMNS + CORNER_COLUMNS)}"
        )
    numbers = [i + 1 for i in range(1, len(lines)) if lines[i].strip()]
    line_numbers = np.array(numbers, dtype=np.int64)
    with_corners = bool(corner_present)
    if not numbers:
        return Detections.empty(with_corners), line_numbers
    try:
        table = np.loadtxt(
            [lines[n - 1] for n in numbers],
            delimiter=",",
            dtype=np.float64,
            ndmin=2,
            comments=None,
        )
    except ValueError:
        raise _detections_parse_error(name, lines, numbers, columns) from None
    if table.shape[1] != len(columns):
        raise _detections_parse_error(name, lines, numbers, columns)
    col = {c: table[:, i] for i, c in enumerate(columns)}
    for key in ("frame", "marker_id"):
        values = col[key]
        bad = np.flatnonzero(
            (values != np.round(values)) | ~np.isfinite(values) | (np.abs(values) > MAX_ID)
        )
        if bad.size:
            raise DatasetError(
                f"{name}:{numbers[bad[0]]}: column '{key}': expected an integer, "
                f"got {float(values[bad[0]])!r}"
            )
    pixels = np.column_stack([col["u"], col["v"]])
    _check_finite(name, "u/v", pixels, numbers)
    corners = None
    if with_corners:
        corners = np.column_stack([col[c] for c in CORNER_COLUMNS]).reshape(-1, 4, 2)
        _check_finite(name, "u0..v3", corners, numbers)
    detections = Detections(
        frame_ids=col["frame"].astype(np.int64),
        marker_ids=col["marker_id"].astype(np.int64),
        pixels=pixels,
        corners=corners,
    )
    return detections, line_numbers


def _read_joints(path: Path) -> JointStream:
    """``joints.csv``: ``stamp,<joint columns...>``, validated (names file and line)."""
    name = path.name
    text = _read_text(path)
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DatasetError(f"{name}:1: empty header; expected stamp,<joint columns...>")
    columns = _header(name, lines[0].split(","))
    if columns[0] != "stamp":
        raise DatasetError(
            f"{name}:1: the first column must be 'stamp', got {columns[0]!r} "
            f"(header: stamp,<joint columns...>)"
        )
    if len(columns) < 2:
        raise DatasetError(f"{name}:1: no joint columns (header: stamp,<joint columns...>)")
    numbers = [i + 1 for i in range(1, len(lines)) if lines[i].strip()]
    if len(numbers) < 2:
        raise DatasetError(
            f"{name}: {len(numbers)} sample(s) after the header; a joint stream needs at least 2"
        )
    try:
        table = np.loadtxt(
            [lines[n - 1] for n in numbers], delimiter=",", dtype=np.float64, ndmin=2,
            comments=None,
        )  # fmt: skip
    except ValueError:
        raise _detections_parse_error(name, lines, numbers, columns) from None
    if table.shape[1] != len(columns):
        raise _detections_parse_error(name, lines, numbers, columns)
    stamps = table[:, 0]
    _check_finite(name, "stamp", stamps, numbers)
    step = np.flatnonzero(np.diff(stamps) <= 0)
    if step.size:
        k = int(step[0]) + 1
        raise DatasetError(
            f"{name}:{numbers[k]}: stamp {float(stamps[k])!r} is not after the previous one "
            f"{float(stamps[k - 1])!r}; joint stamps must be strictly increasing"
        )
    joints = {}
    for i, column in enumerate(columns[1:], start=1):
        values = table[:, i]
        _check_finite(name, column, values, numbers)
        huge = np.flatnonzero(np.abs(values) > MAX_JOINT_VALUE)
        if huge.size:
            row = int(huge[0])
            raise DatasetError(
                f"{name}:{numbers[row]}: column '{column}': joint reading {float(values[row])!r} "
                f"is not a joint position (|q| <= {MAX_JOINT_VALUE:g} rad or m)"
            )
        joints[column] = values
    return JointStream(stamps, joints)


def _validate_joint_stream(stream: JointStream, frames: FrameTable, frame_lines: Any) -> None:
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


def joints_csv(stream: JointStream) -> str:
    """The ``joints.csv`` text (``repr`` floats)."""
    header = ["stamp", *stream.joints]
    columns = [stream.stamps.tolist(), *(v.tolist() for v in stream.joints.values())]
    rows = (_row_text(list(row)) for row in zip(*columns, strict=True))
    return ",".join(header) + "\n" + "".join(row + "\n" for row in rows)


def _detections_parse_error(
    name: str, lines: list[str], numbers: list[int], columns: list[str]
) -> DatasetError:
    for number in numbers:
        fields = lines[number - 1].split(",")
        if len(fields) != len(columns):
            return DatasetError(
                f"{name}:{number}: {len(fields)} fields, expected {len(columns)} "
                f"({','.join(columns)})"
            )
        for column, text in zip(columns, fields, strict=True):
            if not _number_text(text):
                return DatasetError(
                    f"{name}:{number}: column '{column}': expected a number, got {text.strip()!r}"
                )
    return DatasetError(f"{name}: cannot parse the detections")


# ------------------------------------------------------------------------- validation


def _validate_frames(table: FrameTable, lines: Any, name: str = FRAMES_FILE) -> None:
    order = np.argsort(table.frame_ids, kind="stable")
    sorted_ids = table.frame_ids[order]
    dup = np.flatnonzero(sorted_ids[1:] == sorted_ids[:-1])
    if dup.size:
        first, second = sorted([int(order[dup[0]]), int(order[dup[0] + 1])])
        raise DatasetError(
            f"{name}:{lines[second]}: duplicate frame id {int(table.frame_ids[second])} "
            f"(also on line {lines[first]}); frame ids must be unique"
        )
    _check_finite(name, "stamp", table.stamps, lines)
    for joint, values in table.joints.items():
        _check_finite(name, joint, values, lines)
        huge = np.flatnonzero(np.abs(values) > MAX_JOINT_VALUE)
        if huge.size:
            row = int(huge[0])
            raise DatasetError(
                f"{name}:{lines[row]}: column '{joint}': joint reading {float(values[row])!r} is "
                f"not a joint position (|q| <= {MAX_JOINT_VALUE:g} rad or m)"
            )
    if table.imu_quaternions is not None:
        _check_finite(name, "imu_q*", table.imu_quaternions, lines)
        with np.errstate(over="ignore"):  # 1e300 is refused below as norm inf, quietly
            norms = np.linalg.norm(table.imu_quaternions, axis=1)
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


def _validate_detections(
    detections: Detections,
    frames: FrameTable,
    carpet: Carpet,
    lines: Any,
    carpet_name: str,
    name: str = DETECTIONS_FILE,
    camera: CameraModel | None = None,
    warn: bool = False,
    cameras: Mapping[str, CameraModel] | None = None,
) -> None:
    """``cameras`` (several cameras): each detection is checked against the image of
    its frame's camera (``frames.cameras``) instead of ``camera``."""
    _check_finite(name, "u/v", detections.pixels, lines)
    if detections.corners is not None:
        _check_finite(name, "u0..v3", detections.corners, lines)
    if cameras is not None and frames.cameras is not None:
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
        camera = None
    if camera is not None:
        outside, line = _check_in_image(detections, camera, lines, name)
        if outside and warn:
            log.warning(
                "%s: %d of %d detection(s) lie outside the %d x %d image (first: line %d); "
                "they are kept: check the camera intrinsics",
                name, outside, len(detections), camera.width, camera.height, line,
            )  # fmt: skip
    known = carpet.index_of(detections.marker_ids, missing_ok=True)
    bad = np.flatnonzero(known < 0)
    if bad.size:
        row = int(bad[0])
        raise DatasetError(
            f"{name}:{lines[row]}: marker_id {int(detections.marker_ids[row])} is not in "
            f"{carpet_name} ({bad.size} detection(s) with unknown markers)"
        )
    rows = frames.row_of(detections.frame_ids)
    bad = np.flatnonzero(rows < 0)
    if bad.size:
        row = int(bad[0])
        raise DatasetError(
            f"{name}:{lines[row]}: frame {int(detections.frame_ids[row])} is not in "
            f"{FRAMES_FILE} ({bad.size} detection(s) with unknown frames)"
        )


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


def _validate_imu(imu: ImuSamples, frames: FrameTable, frame_lines: Any) -> None:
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


def _check_orientation(orientation: Any, frames: FrameTable, has_imu: bool) -> Orientation:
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


def _validate_cameras(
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


class _RowLines:
    """Line numbers of rows as ``write_dataset`` would write them (header on line 1)."""

    def __getitem__(self, row: int) -> int:
        return int(row) + 2


def validate_dataset(dataset: Dataset) -> None:
    """Check an in-memory dataset against the dataset rules (as load_dataset would).

    Line numbers in messages are those of the files ``write_dataset`` writes.
    """
    lines = _RowLines()
    _validate_frames(dataset.frames, lines)
    _validate_cameras(dataset.frames, lines, dataset.cameras)
    _validate_detections(
        dataset.detections,
        dataset.frames,
        dataset.carpet,
        lines,
        CARPET_FILE,
        camera=dataset.camera,
        cameras=dataset.cameras,
    )
    _check_orientation(dataset.orientation, dataset.frames, dataset.imu is not None)
    if dataset.imu is not None:
        _validate_imu(dataset.imu, dataset.frames, lines)
    if dataset.joint_stream is not None:
        _validate_joint_stream(dataset.joint_stream, dataset.frames, lines)
    if dataset.images is not None:
        unknown = set(dataset.images) - set(dataset.frames.frame_ids.tolist())
        if unknown:
            raise DatasetError(f"images: frame(s) {sorted(unknown)[:10]} are not in {FRAMES_FILE}")
    for key in dataset.metadata:
        if key in TOP_LEVEL_KEYS:
            raise DatasetError(f"{DATASET_FILE}: metadata key '{key}' is reserved")


# ------------------------------------------------------------------------------ load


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


def _images(
    root: Path, frames: _FramesFile, check: bool, several: bool = False
) -> dict[int, str] | None:
    ids = frames.table.frame_ids.tolist()
    if frames.image_paths is not None:
        images = {}
        for frame_id, image, line in zip(ids, frames.image_paths, frames.lines, strict=True):
            if not image:
                continue  # this frame has no image
            if check and not (root / image).is_file():
                raise DatasetError(
                    f"{FRAMES_FILE}:{line}: image '{image}' of frame {frame_id} not found "
                    f"(in {root})"
                )
            images[int(frame_id)] = image
        return images
    if not (root / IMAGES_DIR).is_dir():
        return None
    images = default_image_paths(frames.table, several)
    pattern = CAMERA_IMAGE_PATTERN if several else IMAGE_PATTERN
    pairs = zip(images.items(), frames.lines, strict=True)
    missing = [(i, p, line) for (i, p), line in pairs if check and not (root / p).is_file()]
    if missing:
        frame_id, image, line = missing[0]
        raise DatasetError(
            f"{FRAMES_FILE}:{line}: image '{image}' of frame {frame_id} not found "
            f"({len(missing)} of {len(images)} frames lack their image; with an '{IMAGES_DIR}/' "
            f"directory and no '{IMAGE_COLUMN}' column every frame needs {pattern})"
        )
    return images


def load_dataset(
    path: str | os.PathLike[str], *, require_detections: bool = True, check_images: bool = True
) -> Dataset:
    """Read and validate a dataset (its directory or its dataset.yaml).

    With ``require_detections=False`` a missing detections.csv gives no
    detections, and with ``check_images=False`` image files are not looked
    for (both for ``ipmcal detect``, which writes detections.csv and reports
    missing images itself).

    Raises:
        DatasetError: anything that breaks the dataset v1 contract; the message
            names the file and line (CSV) or key (YAML) and what was expected.
    """
    path = Path(path)
    root = path.parent if path.suffix in (".yaml", ".yml") else path
    yaml_path = path if path.suffix in (".yaml", ".yml") else path / DATASET_FILE
    if not root.is_dir():
        raise DatasetError(f"{root}: no such dataset directory")
    mapping = _read_yaml(yaml_path)
    if not isinstance(mapping, Mapping):
        raise DatasetError(f"{DATASET_FILE}: expected a mapping with format: {DATASET_FORMAT}")
    if mapping.get("format") != DATASET_FORMAT:
        raise DatasetError(
            f"{DATASET_FILE}: format: expected '{DATASET_FORMAT}', got {mapping.get('format')!r}"
        )
    version = mapping.get("version")
    if isinstance(version, bool) or version not in DATASET_VERSIONS:
        raise DatasetError(
            f"{DATASET_FILE}: version: expected one of "
            f"{', '.join(map(str, DATASET_VERSIONS))}, got {version!r}"
        )
    robot = mapping.get("robot")
    if not isinstance(robot, Mapping):
        raise DatasetError(f"{DATASET_FILE}: robot: expected a mapping with 'urdf' (and 'config')")
    unknown = sorted(str(k) for k in robot if k not in ("urdf", "config"))
    if unknown:
        raise DatasetError(
            f"{DATASET_FILE}: robot: unknown key(s) {', '.join(unknown)}; valid: urdf, config"
        )
    robot_urdf = _robot_reference(root, robot.get("urdf"), "robot.urdf", required=True)
    robot_config = _robot_reference(root, robot.get("config"), "robot.config", required=False)
    camera, cameras = _load_cameras(root, mapping, version)
    target = mapping.get("target", "carpet")
    if target not in TARGETS:
        raise DatasetError(
            f"{DATASET_FILE}: target: expected one of {', '.join(TARGETS)}, got {target!r}"
        )
    if target == "field":  # no carpet: the field and its line points (calibrate/targets/field/)
        carpet, carpet_name = no_carpet(), f"{DATASET_FILE}: (no carpet, target: field)"
        require_detections = False
    elif "carpet" not in mapping:
        raise DatasetError(f"{DATASET_FILE}: missing key 'carpet' (carpet.yaml or inline layout)")
    else:
        carpet, carpet_name = _load_carpet(root, mapping["carpet"])
    placement = _load_placement(mapping.get("placement"))

    frames = _read_frames(root / FRAMES_FILE, camera_column=version >= 2)
    _validate_frames(frames.table, frames.lines)
    if version >= 2 and cameras is None and frames.table.cameras is not None:
        # a one-camera version-2 dataset that keeps 'camera:' may still name it
        cameras = {str(frames.table.cameras[0]): camera}
    _validate_cameras(frames.table, frames.lines, cameras)
    imu_path = root / IMU_FILE
    imu = None
    if imu_path.is_file():
        try:
            imu = read_imu_csv(imu_path)
        except ImuDataError as error:
            raise DatasetError(str(error).replace(str(imu_path), IMU_FILE)) from None
        _validate_imu(imu, frames.table, frames.lines)
    joint_stream = None
    if (root / JOINTS_FILE).is_file():
        if version < 2:
            raise DatasetError(
                f"{DATASET_FILE}: version: {JOINTS_FILE} is a version-2 file; set 'version: 2' "
                f"(or remove {JOINTS_FILE})"
            )
        joint_stream = _read_joints(root / JOINTS_FILE)
        _validate_joint_stream(joint_stream, frames.table, frames.lines)
        shadowed = [j for j in frames.table.joints if j in joint_stream.joints]
        if shadowed:
            log.info(
                "%s: joint column(s) %s come from %s (interpolated at each frame's time)",
                FRAMES_FILE, ", ".join(shadowed), JOINTS_FILE,
            )  # fmt: skip
    orientation = mapping.get("orientation")
    if orientation is None:
        orientation = "frames" if frames.table.imu_quaternions is not None else "imu"
    orientation = _check_orientation(orientation, frames.table, imu is not None)

    detections_path = root / DETECTIONS_FILE
    if require_detections or detections_path.exists():
        detections, det_lines = _read_detections(detections_path)
        _validate_detections(
            detections, frames.table, carpet, det_lines, carpet_name,
            camera=camera, warn=True, cameras=cameras,
        )  # fmt: skip
    else:
        detections = Detections.empty()
    images = _images(root, frames, check_images, several=cameras is not None and len(cameras) > 1)
    metadata = {str(k): v for k, v in mapping.items() if k not in TOP_LEVEL_KEYS}
    return Dataset(
        root=root,
        robot_urdf=robot_urdf,
        robot_config=robot_config,
        camera=camera,
        carpet=carpet,
        placement=placement,
        orientation=orientation,
        frames=frames.table,
        detections=detections,
        imu=imu,
        images=images,
        metadata=metadata,
        joint_stream=joint_stream,
        cameras=cameras,
    )


# ----------------------------------------------------------------------------- write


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


def write_detections(detections: Detections, path: str | os.PathLike[str]) -> None:
    """Write ``detections.csv`` atomically."""
    atomic_write_text(path, detections_csv(detections))


def _relocate(dataset: Dataset, reference: str | None, target: Path) -> str | None:
    """``reference`` rewritten relative to ``target`` when it is a file of the old root."""
    if reference is None or dataset.root is None or not _looks_like_path(reference):
        return reference
    source = dataset.resolve(reference)
    if Path(reference).is_absolute() or not source.is_file():
        return reference
    if source.resolve() == (target / reference).resolve():
        return reference
    return Path(os.path.relpath(source.resolve(), target.resolve())).as_posix()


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
    robot: dict[str, Any] = {"urdf": _relocate(dataset, dataset.robot_urdf, target)}
    if dataset.robot_config is not None:
        robot["config"] = _relocate(dataset, dataset.robot_config, target)
    placement = dataset.placement
    cameras: dict[str, Any] = {"camera": dataset.camera.to_mapping()}
    if dataset.cameras is not None:  # version 2: several cameras, or one named
        cameras = {"cameras": {k: v.to_mapping() for k, v in dataset.cameras.items()}}
    field_target = dataset.metadata.get("target") == "field"
    mapping: dict[str, Any] = {
        "format": DATASET_FORMAT,
        "version": dataset.version,
        "robot": robot,
        **cameras,
        **({} if field_target else {"carpet": CARPET_FILE}),
        "placement": {
            "x": float(placement.x),
            "y": float(placement.y),
            "yaw": float(placement.yaw),
        },
        "orientation": dataset.orientation,
    }
    mapping.update(dataset.metadata)
    images = dataset.images
    image_column = None
    if images is not None:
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
    if not field_target:  # a field dataset's line points are written by calibrate/targets/field/
        atomic_write_text(target / CARPET_FILE, carpet_yaml(dataset.carpet))
        write_detections(dataset.detections, target / DETECTIONS_FILE)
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
