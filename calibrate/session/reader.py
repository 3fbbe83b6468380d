"""Read and validate a dataset: :func:`load_dataset`.

dataset.yaml is read here (robot, cameras, placement, orientation; the target
in :mod:`calibrate.session.target`), the CSV tables by
:mod:`calibrate.session.csv_reader`, imu.csv by :mod:`estimation.imu_log`; the
rules across files are :mod:`calibrate.session.checks`. Every error is a
DatasetError naming the file and line (CSV) or key (YAML).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from calibrate.exceptions import DatasetError
from calibrate.session.checks import (
    check_orientation,
    validate_cameras,
    validate_detections,
    validate_frames,
    validate_imu,
    validate_joint_stream,
)
from calibrate.session.csv_reader import FramesFile, read_detections, read_frames, read_joints
from calibrate.session.dataset import (
    CAMERA_IMAGE_PATTERN,
    DATASET_FILE,
    DATASET_FORMAT,
    DATASET_VERSIONS,
    DETECTIONS_FILE,
    FRAMES_FILE,
    IMAGE_COLUMN,
    IMAGE_PATTERN,
    IMAGES_DIR,
    IMU_FILE,
    JOINTS_FILE,
    TOP_LEVEL_KEYS,
    Dataset,
    Detections,
    Orientation,
    Placement,
    default_image_paths,
    looks_like_path,
)
from calibrate.session.joint_stream import JointStream
from calibrate.session.target import DatasetTarget, read_target
from estimation.exceptions import ImuDataError
from estimation.imu_log import ImuSamples, read_imu_csv
from ipm.camera import CameraModel
from robot_description.config import CAMERA_NAME
from robot_description.plumbing.errors import IpmcalError
from robot_description.plumbing.safe_yaml import read_yaml
from robot_description.plumbing.values import finite_number, shown_value

log = logging.getLogger(__name__)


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
    root, yaml_path = _locate(Path(path))
    mapping = _read_mapping(yaml_path)
    version = _version(mapping)
    robot_urdf, robot_config = _robot(root, mapping)
    camera, cameras = _load_cameras(root, mapping, version)
    target = read_target(root, mapping)
    placement = _load_placement(mapping.get("placement"))
    frames = _read_checked_frames(root, version)
    cameras = _named_cameras(frames, camera, cameras, version)
    imu = _read_imu(root, frames)
    joint_stream = _read_joint_stream(root, frames, version)
    orientation = _orientation(mapping, frames, imu)
    detections = _read_checked_detections(
        root, frames, target, camera, cameras, required=require_detections
    )
    images = _images(root, frames, check_images, several=cameras is not None and len(cameras) > 1)
    metadata = {str(k): v for k, v in mapping.items() if k not in TOP_LEVEL_KEYS}
    return Dataset(
        root=root,
        robot_urdf=robot_urdf,
        robot_config=robot_config,
        camera=camera,
        carpet=target.layout,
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


# ------------------------------------------------------------------------ dataset.yaml


def _locate(path: Path) -> tuple[Path, Path]:
    """The dataset directory and its dataset.yaml, from either."""
    root = path.parent if path.suffix in (".yaml", ".yml") else path
    yaml_path = path if path.suffix in (".yaml", ".yml") else path / DATASET_FILE
    if not root.is_dir():
        raise DatasetError(f"{root}: no such dataset directory")
    return root, yaml_path


def _read_mapping(path: Path) -> Mapping[str, Any]:
    """dataset.yaml as a mapping of the dataset format."""
    if not path.exists():
        raise DatasetError(f"{path}: file not found (a dataset needs {DATASET_FILE})")
    # one reader for all YAML: unique keys, aliases and nesting bounded, one-line errors
    mapping = read_yaml(path, DatasetError, name=path.name, fast=True)
    if not isinstance(mapping, Mapping):
        raise DatasetError(f"{DATASET_FILE}: expected a mapping with format: {DATASET_FORMAT}")
    if mapping.get("format") != DATASET_FORMAT:
        raise DatasetError(
            f"{DATASET_FILE}: format: expected '{DATASET_FORMAT}', got {mapping.get('format')!r}"
        )
    return mapping


def _version(mapping: Mapping[str, Any]) -> int:
    version = mapping.get("version")
    if isinstance(version, bool) or version not in DATASET_VERSIONS:
        raise DatasetError(
            f"{DATASET_FILE}: version: expected one of "
            f"{', '.join(map(str, DATASET_VERSIONS))}, got {version!r}"
        )
    return version


def _robot(root: Path, mapping: Mapping[str, Any]) -> tuple[str | None, str | None]:
    """``robot.urdf`` and ``robot.config``: file paths (checked) or bundled robot names."""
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
    return robot_urdf, robot_config


def _robot_reference(root: Path, value: Any, key: str, required: bool) -> str | None:
    where = f"{DATASET_FILE}: {key}"
    if value is None:
        if required:
            raise DatasetError(f"{where}: missing (a URDF path or a bundled robot name)")
        return None
    if not isinstance(value, str) or not value.strip():
        raise DatasetError(f"{where}: expected a file path or a bundled robot name, got {value!r}")
    if looks_like_path(value) and not (root / value).is_file():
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
            raise DatasetError(f"{DATASET_FILE}: give either '{key}' or 'cameras', not both")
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


def _number(value: Any, where: str) -> float:
    number = finite_number(value)
    if number is None:
        raise DatasetError(f"{where}: expected a finite number, got {shown_value(value)}")
    return number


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


def _orientation(
    mapping: Mapping[str, Any], frames: FramesFile, imu: ImuSamples | None
) -> Orientation:
    """``orientation`` of dataset.yaml; unset: ``frames`` with quaternion columns, else ``imu``."""
    orientation = mapping.get("orientation")
    if orientation is None:
        orientation = "frames" if frames.table.imu_quaternions is not None else "imu"
    return check_orientation(orientation, frames.table, imu is not None)


# ------------------------------------------------------------------------------ tables


def _read_checked_frames(root: Path, version: int) -> FramesFile:
    frames = read_frames(root / FRAMES_FILE, camera_column=version >= 2)
    validate_frames(frames.table, frames.lines)
    return frames


def _named_cameras(
    frames: FramesFile,
    camera: CameraModel,
    cameras: dict[str, CameraModel] | None,
    version: int,
) -> dict[str, CameraModel] | None:
    """The dataset's named cameras, checked against frames.csv's ``camera`` column."""
    if version >= 2 and cameras is None and frames.table.cameras is not None:
        # a one-camera version-2 dataset that keeps 'camera:' may still name it
        cameras = {str(frames.table.cameras[0]): camera}
    validate_cameras(frames.table, frames.lines, cameras)
    return cameras


def _read_imu(root: Path, frames: FramesFile) -> ImuSamples | None:
    """imu.csv when present, covering every frame."""
    imu_path = root / IMU_FILE
    if not imu_path.is_file():
        return None
    try:
        imu = read_imu_csv(imu_path)
    except ImuDataError as error:
        raise DatasetError(str(error).replace(str(imu_path), IMU_FILE)) from None
    validate_imu(imu, frames.table, frames.lines)
    return imu


def _read_joint_stream(root: Path, frames: FramesFile, version: int) -> JointStream | None:
    """joints.csv when present (version 2), covering every frame."""
    if not (root / JOINTS_FILE).is_file():
        return None
    if version < 2:
        raise DatasetError(
            f"{DATASET_FILE}: version: {JOINTS_FILE} is a version-2 file; set 'version: 2' "
            f"(or remove {JOINTS_FILE})"
        )
    joint_stream = read_joints(root / JOINTS_FILE)
    validate_joint_stream(joint_stream, frames.table, frames.lines)
    shadowed = [j for j in frames.table.joints if j in joint_stream.joints]
    if shadowed:
        log.info(
            "%s: joint column(s) %s come from %s (interpolated at each frame's time)",
            FRAMES_FILE, ", ".join(shadowed), JOINTS_FILE,
        )  # fmt: skip
    return joint_stream


def _read_checked_detections(
    root: Path,
    frames: FramesFile,
    target: DatasetTarget,
    camera: CameraModel,
    cameras: dict[str, CameraModel] | None,
    required: bool,
) -> Detections:
    """detections.csv, checked against the frames, the carpet and the cameras' images
    (none when absent and not ``required``, or the target has no marker detections)."""
    detections_path = root / DETECTIONS_FILE
    if not (required and target.has_detections) and not detections_path.exists():
        return Detections.empty()
    detections, det_lines = read_detections(detections_path)
    validate_detections(
        detections, frames.table, target.layout, det_lines, target.layout_name,
        camera=camera, warn=True, cameras=cameras,
    )  # fmt: skip
    return detections


def _images(
    root: Path, frames: FramesFile, check: bool, several: bool = False
) -> dict[int, str] | None:
    """Frame id -> image path: the ``image`` column, else the default names when there is
    an images/ directory (None: no images); with ``check`` every image must exist."""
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
