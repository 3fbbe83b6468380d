"""Camera files: ROS camera_info YAML and OpenCV FileStorage read into a camera's
parameters, and a camera written as a ROS camera_info YAML.

Auto-detected formats:

- ROS ``camera_calibration`` YAML: ``image_width``, ``image_height``,
  ``camera_matrix: {rows, cols, data}``, ``distortion_model``,
  ``distortion_coefficients: {data}``.
- a ``sensor_msgs/CameraInfo`` message dumped as YAML: ``width``, ``height``,
  ``distortion_model``, ``K``/``k`` (9 numbers), ``D``/``d``.
- the dataset.yaml ``camera:`` mapping (``camera_matrix`` as a list of 9 numbers).
- OpenCV FileStorage (``%YAML:1.0`` with ``!!opencv-matrix``, or XML), read with
  ``cv2.FileStorage``: ``image_width``/``image_height`` (or ``width``/``height``),
  ``camera_matrix``, ``distortion_coefficients``, optional ``distortion_model``
  (default plumb_bob) or ``fisheye_model``.

Errors name the file, and for YAML the line and key.

:func:`write_camera_info` writes the ROS ``camera_calibration`` YAML that
``camera_calibration_parsers`` reads (and ``CameraModel.from_file`` reads back
exactly).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import yaml

from ipm.camera_parameters import (
    CameraParameters,
    as_numbers,
    canonical_model,
    check_parameters,
    parameters_from_mapping,
)
from ipm.distortion import EQUIDISTANT, PLUMB_BOB
from ipm.exceptions import CameraModelError
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.safe_yaml import parse_yaml
from robot_description.plumbing.text import TextDecodeError, decode_text

if TYPE_CHECKING:
    from ipm.camera import CameraModel

_ROS_CALIBRATION_KEYS = (
    "image_width",
    "image_height",
    "camera_matrix",
    "distortion_model",
    "distortion_coefficients",
)


def read_camera_file(path: Path) -> CameraParameters:
    """The parameters in a camera file of any of the formats above; ``CameraModelError``."""
    text = _read_text(path)
    head = text.lstrip()
    if head.startswith("%YAML:") or "!!opencv-matrix" in text or head.startswith("<?xml"):
        _check_storage_text(text, path)
        return _read_opencv_storage(path)
    return _read_yaml(text, path)


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CameraModelError(f"{path}: cannot read camera file ({exc.strerror})") from exc
    try:
        return decode_text(raw)
    except TextDecodeError as exc:
        raise CameraModelError(f"{path}: {exc}") from None


# -- YAML: ROS camera_calibration, a CameraInfo message, a dataset camera mapping --------


class _YamlKeys:
    """The top-level mapping of a YAML camera file, with the line of every key."""

    def __init__(self, data: Mapping[str, Any], text: str, path: Path) -> None:
        self.data = data
        self.path = path
        self.lines = _yaml_key_lines(text)

    def where(self, key: str) -> str:
        """``path:line: key`` (``path: key`` when the line is unknown)."""
        line = self.lines.get(key)
        return f"{self.path}:{line}: {key}" if line else f"{self.path}: {key}"

    def need(self, key: str, expected: Sequence[str]) -> Any:
        """The value of ``key``; a missing key is an error listing the ``expected`` ones."""
        if key not in self.data:
            raise CameraModelError(
                f"{self.path}: missing key '{key}' (expected keys: {', '.join(expected)})"
            )
        return self.data[key]


def _read_yaml(text: str, path: Path) -> CameraParameters:
    # the one YAML reader: plain YAML, unique keys, aliases and nesting bounded
    data = parse_yaml(text, CameraModelError, str(path), fast=True)
    if not isinstance(data, Mapping):
        raise CameraModelError(
            f"{path}: expected a ROS camera_info YAML mapping "
            f"(image_width, image_height, camera_matrix, distortion_model, "
            f"distortion_coefficients) or an OpenCV FileStorage file"
        )
    keys = _YamlKeys(data, text, path)
    camera_matrix = data.get("camera_matrix")
    if isinstance(camera_matrix, Sequence) and not isinstance(camera_matrix, str):
        return parameters_from_mapping(data, keys.where, str(path))
    if "camera_matrix" in data:
        return _ros_calibration(keys)
    if "K" in data or "k" in data:
        return _camera_info_message(keys)
    raise CameraModelError(
        f"{path}: missing key 'camera_matrix' (expected ROS camera_info keys: image_width, "
        f"image_height, camera_matrix, distortion_model, distortion_coefficients)"
    )


def _ros_calibration(keys: _YamlKeys) -> CameraParameters:
    """ROS camera_calibration YAML: matrices as ``{rows, cols, data}``."""
    expected = _ROS_CALIBRATION_KEYS
    width = keys.need("image_width", expected)
    height = keys.need("image_height", expected)
    k = _matrix_data(keys.need("camera_matrix", expected), "camera_matrix", keys.where)
    model = _ros_model(keys.data)
    d = _matrix_data(
        keys.need("distortion_coefficients", expected), "distortion_coefficients", keys.where
    )
    ros_names = {"width": "image_width", "height": "image_height"}
    return check_parameters(
        width, height, k, model, d, lambda key: keys.where(ros_names.get(key, key))
    )


def _camera_info_message(keys: _YamlKeys) -> CameraParameters:
    """A CameraInfo message: ``K``/``D`` (ROS 1) or ``k``/``d`` (ROS 2) as flat lists."""
    matrix_key = "K" if "K" in keys.data else "k"
    dist_key = "D" if matrix_key == "K" else "d"
    expected = ("width", "height", matrix_key, "distortion_model", dist_key)
    renamed = {"camera_matrix": matrix_key, "distortion_coefficients": dist_key}
    return check_parameters(
        keys.need("width", expected),
        keys.need("height", expected),
        keys.need(matrix_key, expected),
        _ros_model(keys.data),
        keys.need(dist_key, expected),
        lambda key: keys.where(renamed.get(key, key)),
    )


def _yaml_key_lines(text: str) -> dict[str, int]:
    """1-based line of each top-level key and each 'key.subkey' of nested mappings."""
    try:
        root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError:
        return {}
    lines: dict[str, int] = {}
    if not isinstance(root, yaml.MappingNode):
        return lines
    for key_node, value_node in root.value:
        key = str(key_node.value)
        lines[key] = key_node.start_mark.line + 1
        if isinstance(value_node, yaml.MappingNode):
            for sub_key, _ in value_node.value:
                lines[f"{key}.{sub_key.value}"] = sub_key.start_mark.line + 1
    return lines


def _ros_model(data: Mapping[str, Any]) -> Any:
    """``distortion_model`` of a ROS camera_info; absent or empty means plumb_bob, as
    ROS's camera_calibration_parsers and image_geometry assume."""
    model = data.get("distortion_model")
    return PLUMB_BOB if model is None or model == "" else model


def _matrix_data(node: Any, key: str, where: Callable[[str], str]) -> np.ndarray:
    """The ``data`` list of a ROS ``{rows, cols, data}`` matrix, checked against rows*cols."""
    if not isinstance(node, Mapping) or "data" not in node:
        raise CameraModelError(f"{where(key)}: expected a mapping with 'rows', 'cols', 'data'")
    data = as_numbers(node["data"], where(f"{key}.data"))
    rows, cols = node.get("rows"), node.get("cols")
    if rows is not None and cols is not None:
        if (
            isinstance(rows, bool)
            or isinstance(cols, bool)
            or not isinstance(rows, int)
            or not isinstance(cols, int)
            or rows * cols != data.size
        ):
            raise CameraModelError(
                f"{where(key + '.data')}: rows x cols = {rows} x {cols} does not match "
                f"{data.size} numbers"
            )
    if key == "camera_matrix" and data.size != 9:
        raise CameraModelError(
            f"{where(key + '.data')}: expected 9 numbers (3x3 row-major), got {data.size}"
        )
    return data


_STORAGE_TAG = re.compile(r"!![^\s\[\]{},]*")


def _check_storage_text(text: str, path: Path) -> None:
    """Refuse what OpenCV's FileStorage parser cannot take safely: base64 data
    (``!!binary``, ``type_id="binary"``; its decoder loops forever on some bytes) and
    tags other than ``!!opencv-matrix`` (no camera file has them)."""
    for number, line in enumerate(text.split("\n"), start=1):
        if "binary" in line or "base64" in line:
            raise CameraModelError(
                f"{path}:{number}: base64 (binary) data is not supported in a camera file"
            )
        if text.lstrip().startswith("<"):
            continue  # XML: no YAML tags
        for tag in _STORAGE_TAG.findall(line.split("#", 1)[0]):
            if tag not in ("!!opencv-matrix", "!!opencv-nd-matrix"):
                raise CameraModelError(
                    f"{path}:{number}: tag '{tag}' is not allowed in a camera file "
                    f"(valid: !!opencv-matrix)"
                )


def _check_opencv_matrix(node: Any, where: str) -> None:
    """Check an ``!!opencv-matrix`` node before ``node.mat()`` reads it: OpenCV frees
    memory twice (the process dies) on e.g. ``cols: -1``."""
    if not node.isMap():
        return  # mat() of a non-map node returns None
    fields = {key: node.getNode(key) for key in ("rows", "cols", "dt", "data")}
    missing = [key for key, n in fields.items() if n.empty()]
    if missing:
        raise CameraModelError(f"{where}: !!opencv-matrix lacks {', '.join(missing)}")
    size = []
    for key in ("rows", "cols"):
        n = fields[key]
        value = n.real() if n.isInt() else None
        if value is None or not 1 <= value <= 64:
            raise CameraModelError(
                f"{where}: {key}: expected an integer 1 .. 64, got "
                f"{n.string() or (n.real() if n.isReal() else '?')!r}"
            )
        size.append(int(value))
    if not fields["dt"].isString() or fields["dt"].string() not in ("d", "f", "i", "u", "s", "c"):
        raise CameraModelError(f"{where}: dt: expected d or f, got {fields['dt'].string()!r}")
    data = fields["data"]
    count = data.size() if data.isSeq() else 1
    if count != size[0] * size[1]:
        raise CameraModelError(
            f"{where}: rows x cols = {size[0]} x {size[1]} does not match {count} numbers"
        )


def _storage_model(fs: cv2.FileStorage, path: Path) -> str:
    """The distortion model of a FileStorage file: ``distortion_model`` (a name), or
    ``fisheye_model: 1`` as OpenCV's calibration sample writes it; else plumb_bob."""
    model_node = fs.getNode("distortion_model")
    fisheye_node = fs.getNode("fisheye_model")
    model = None if model_node.empty() else model_node.string()
    if model is not None and not model_node.isString():
        raise CameraModelError(f"{path}: distortion_model: expected a name (plumb_bob, fisheye)")
    if fisheye_node.empty():
        return PLUMB_BOB if model is None else model
    value = fisheye_node.real() if fisheye_node.isInt() or fisheye_node.isReal() else None
    if value not in (0.0, 1.0):
        raise CameraModelError(
            f"{path}: fisheye_model: expected 0 (plumb_bob) or 1 (equidistant), got "
            f"{fisheye_node.string() or value!r}"
        )
    from_flag = EQUIDISTANT if value == 1.0 else PLUMB_BOB
    if model is not None and canonical_model(model, f"{path}: distortion_model") != from_flag:
        raise CameraModelError(
            f"{path}: distortion_model '{model}' contradicts fisheye_model: {int(value)}"
        )
    return from_flag


class _StorageReader:
    """Nodes of an open FileStorage, each looked up under one of its names."""

    def __init__(self, fs: cv2.FileStorage, path: Path) -> None:
        self.fs = fs
        self.path = path
        self.used: dict[str, str] = {}  # generic key -> the key found in the file

    def where(self, key: str) -> str:
        """``path: key`` with the key as the file spells it."""
        return f"{self.path}: {self.used.get(key, key)}"

    def node(self, *names: str) -> Any:
        """The first present node of ``names`` (the last is the generic key)."""
        for name in names:
            n = self.fs.getNode(name)
            if not n.empty():
                self.used[names[-1]] = name
                return n
        keys = ("image_width", "image_height", "camera_matrix", "distortion_coefficients")
        raise CameraModelError(
            f"{self.path}: missing key '{names[0]}' (expected keys: {', '.join(keys)}; "
            f"optional: distortion_model)"
        )

    def number(self, *names: str) -> float:
        """A numeric node."""
        n = self.node(*names)
        if not (n.isInt() or n.isReal()):
            raise CameraModelError(f"{self.where(names[-1])}: expected a number")
        return n.real()

    def matrix(self, name: str) -> np.ndarray:
        """An ``!!opencv-matrix`` node, or a sequence of numbers, as float64."""
        n = self.node(name)
        if n.isSeq():
            items = [n.at(i) for i in range(n.size())]
            if not all(i.isInt() or i.isReal() for i in items):
                raise CameraModelError(f"{self.path}: {name}: expected a sequence of numbers")
            return np.array([i.real() for i in items], dtype=np.float64)
        _check_opencv_matrix(n, f"{self.path}: {name}")
        m = n.mat()
        if m is None:
            raise CameraModelError(f"{self.path}: {name}: expected an !!opencv-matrix")
        return np.asarray(m, dtype=np.float64)


def _read_opencv_storage(path: Path) -> CameraParameters:
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # a parse error surfaces as SystemError
        raise CameraModelError(f"{path}: not a readable OpenCV FileStorage file ({exc})") from exc
    if not fs.isOpened():
        raise CameraModelError(f"{path}: not a readable OpenCV FileStorage file")
    try:
        return _storage_parameters(_StorageReader(fs, path))
    except (cv2.error, SystemError) as exc:
        raise CameraModelError(f"{path}: cannot parse OpenCV FileStorage ({exc})") from exc
    finally:
        fs.release()


def _storage_parameters(reader: _StorageReader) -> CameraParameters:
    path = reader.path
    width = reader.number("image_width", "width")
    height = reader.number("image_height", "height")
    k = reader.matrix("camera_matrix")
    if k.shape != (3, 3):
        raise CameraModelError(f"{path}: camera_matrix: expected a 3x3 matrix, got {k.shape}")
    d = reader.matrix("distortion_coefficients")
    if d.ndim == 2 and min(d.shape) > 1:
        raise CameraModelError(
            f"{path}: distortion_coefficients: expected a vector, got shape {d.shape}"
        )
    model = _storage_model(reader.fs, path)
    return check_parameters(width, height, k, model, d, reader.where)


# -- writing: a ROS camera_info YAML -------------------------------------------------------

#: ROS's name of OpenCV's 8-coefficient plumb_bob (``k1 k2 p1 p2 k3 k4 k5 k6``).
_RATIONAL_POLYNOMIAL = "rational_polynomial"


def _ros_distortion_model(camera: CameraModel) -> str:
    """The ``distortion_model`` ROS's image_geometry expects for ``camera``'s coefficients."""
    if camera.distortion_model == PLUMB_BOB and camera.distortion.size == 8:
        return _RATIONAL_POLYNOMIAL
    return camera.distortion_model


def _ros_matrix(values: np.ndarray, rows: int, cols: int) -> dict[str, Any]:
    return {"rows": rows, "cols": cols, "data": [float(v) for v in np.ravel(values)]}


def camera_info_mapping(camera: CameraModel, name: str) -> dict[str, Any]:
    """``camera`` as a ROS ``camera_calibration`` mapping: image size [px], ``camera_name``,
    the camera matrix K [px], the distortion, the rectification (identity: one camera) and
    the projection ``P = [K | 0]`` [px] (the rectified image keeps the raw camera matrix).

    The numbers are the model's float64 values (YAML writes them exactly).
    """
    k = camera.camera_matrix
    return {
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": name,
        "camera_matrix": _ros_matrix(k, 3, 3),
        "distortion_model": _ros_distortion_model(camera),
        "distortion_coefficients": _ros_matrix(camera.distortion, 1, camera.distortion.size),
        "rectification_matrix": _ros_matrix(np.eye(3), 3, 3),
        "projection_matrix": _ros_matrix(np.hstack([k, np.zeros((3, 1))]), 3, 4),
    }


def camera_info_text(camera: CameraModel, name: str) -> str:
    """The YAML text of :func:`camera_info_mapping` (matrices' data as flow lists)."""
    return yaml.safe_dump(
        camera_info_mapping(camera, name), sort_keys=False, default_flow_style=None
    )


def write_camera_info(path: str | Path, camera: CameraModel, name: str) -> Path:
    """Write ``camera`` (named ``name``) as a ROS camera_info YAML to ``path`` atomically
    (the old file or the new one, never a part); ``CameraModel.from_file(path)`` reads
    it back equal. Returns the path."""
    target = Path(path)
    atomic_write_text(target, camera_info_text(camera, name))
    return target
