"""A camera's parameters checked: image size, camera matrix, distortion model and coefficients.

Every way into a ``CameraModel`` (its constructor, a dataset.yaml ``camera:`` mapping,
a camera file) goes through ``check_parameters``; its ``where(key)`` names the source
and key in every error message.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ipm.distortion import COEFFICIENT_COUNTS, DISTORTION_ALIASES, DISTORTION_MODELS, PLUMB_BOB
from ipm.exceptions import CameraModelError

MAX_IMAGE_SIDE = 20000
"""Largest accepted image width or height [px] (sensors stop near 15000 px)."""
MAX_IMAGE_PIXELS = 100_000_000
"""Largest accepted width x height [px] (100 Mpx)."""

MAPPING_KEYS = ("width", "height", "camera_matrix", "distortion_model", "distortion_coefficients")
"""The keys of a dataset.yaml ``camera:`` mapping."""


class CameraParameters(NamedTuple):
    """The checked fields of a ``CameraModel``, in its constructor's order."""

    width: int
    """Image width [px]."""
    height: int
    """Image height [px]."""
    camera_matrix: np.ndarray
    """(3, 3) read-only ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` [px]."""
    distortion_model: str
    """Canonical model name: ``plumb_bob`` or ``equidistant``."""
    distortion: np.ndarray
    """(n,) read-only coefficients in OpenCV order."""


def _as_int(value: Any, where: str) -> int:
    """A positive integer (an integral float too); booleans and text are refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise CameraModelError(f"{where}: expected a positive integer, got {value!r}")
    if not math.isfinite(float(value)) or not float(value).is_integer():
        raise CameraModelError(f"{where}: expected a positive integer, got {value!r}")
    if int(value) <= 0:
        raise CameraModelError(f"{where}: must be positive, got {int(value)}")
    return int(value)


def as_numbers(value: Any, where: str) -> np.ndarray:
    """A flat float64 array from a list (or nested list / array) of real numbers."""
    if isinstance(value, np.ndarray):
        arr = value
    else:
        if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
            raise CameraModelError(f"{where}: expected a list of numbers, got {value!r}")
        flat: list[Any] = []
        for item in value:
            if isinstance(item, Sequence) and not isinstance(item, str | bytes):
                flat.extend(item)
            else:
                flat.append(item)
        for item in flat:
            if isinstance(item, bool) or not isinstance(item, numbers.Real):
                raise CameraModelError(f"{where}: expected numbers, got {item!r}")
        arr = np.array(flat, dtype=np.float64)
    try:
        arr = np.array(arr, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise CameraModelError(f"{where}: expected numbers ({exc})") from exc
    if not np.isfinite(arr).all():
        raise CameraModelError(f"{where}: non-finite value in {arr.tolist()}")
    return arr


def canonical_model(name: Any, where: str) -> str:
    """The canonical distortion model of a name or alias (any case, spaces around)."""
    if not isinstance(name, str) or name.strip().lower() not in DISTORTION_ALIASES:
        valid = ", ".join(sorted(DISTORTION_ALIASES))
        raise CameraModelError(
            f"{where}: unknown distortion model {name!r}; valid: {valid} "
            f"(canonical: {', '.join(DISTORTION_MODELS)})"
        )
    return DISTORTION_ALIASES[name.strip().lower()]


def check_parameters(
    width: Any,
    height: Any,
    camera_matrix: Any,
    distortion_model: Any,
    distortion: Any,
    where: Callable[[str], str],
) -> CameraParameters:
    """Validate and normalize the fields; ``where(key)`` prefixes error messages."""
    w, h = _image_size(width, height, where)
    k = _camera_matrix(camera_matrix, where)
    model, d = _distortion(distortion_model, distortion, where)
    k.setflags(write=False)
    d.setflags(write=False)
    return CameraParameters(w, h, k, model, d)


def _image_size(width: Any, height: Any, where: Callable[[str], str]) -> tuple[int, int]:
    """(width, height) [px], each at most MAX_IMAGE_SIDE, together at most MAX_IMAGE_PIXELS."""
    w = _as_int(width, where("width"))
    h = _as_int(height, where("height"))
    for key, value in (("width", w), ("height", h)):
        if value > MAX_IMAGE_SIDE:
            raise CameraModelError(
                f"{where(key)}: {value} px is not an image size (1 .. {MAX_IMAGE_SIDE} px)"
            )
    if w * h > MAX_IMAGE_PIXELS:
        raise CameraModelError(
            f"{where('width')}: {w} x {h} px is not an image size (at most "
            f"{MAX_IMAGE_PIXELS // 1_000_000} Mpx)"
        )
    return w, h


def _camera_matrix(value: Any, where: Callable[[str], str]) -> np.ndarray:
    """(3, 3) ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` [px] from 9 numbers, no skew."""
    k = as_numbers(value, where("camera_matrix"))
    if k.size != 9:
        raise CameraModelError(
            f"{where('camera_matrix')}: expected 9 numbers (3x3 row-major), got {k.size}"
        )
    k = k.reshape(3, 3)
    if k[0, 0] <= 0.0 or k[1, 1] <= 0.0:
        raise CameraModelError(
            f"{where('camera_matrix')}: focal lengths must be positive, "
            f"got fx={k[0, 0]}, fy={k[1, 1]}"
        )
    if k[0, 1] != 0.0:
        raise CameraModelError(
            f"{where('camera_matrix')}: skew K[0][1]={k[0, 1]} is not supported "
            f"(OpenCV's projection ignores it); expected 0"
        )
    if k[1, 0] != 0.0 or not np.array_equal(k[2], [0.0, 0.0, 1.0]):
        raise CameraModelError(
            f"{where('camera_matrix')}: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "
            f"got {k.tolist()}"
        )
    return k


def _distortion(
    distortion_model: Any, distortion: Any, where: Callable[[str], str]
) -> tuple[str, np.ndarray]:
    """The canonical model name and its (n,) coefficients, n one of the model's counts."""
    model = canonical_model(distortion_model, where("distortion_model"))
    d = as_numbers(distortion, where("distortion_coefficients"))
    counts = COEFFICIENT_COUNTS[model]
    if d.size not in counts:
        names = "k1 k2 p1 p2 [k3 [k4 k5 k6]]" if model == PLUMB_BOB else "k1 k2 k3 k4"
        raise CameraModelError(
            f"{where('distortion_coefficients')}: {model} takes "
            f"{' or '.join(map(str, counts))} coefficients ({names}), got {d.size}"
        )
    return model, d


def parameters_from_mapping(
    mapping: Any, where: Callable[[str], str], source: str
) -> CameraParameters:
    """The parameters of a dataset.yaml ``camera:`` mapping (MAPPING_KEYS; others ignored).

    ``source`` names the mapping in the messages about its shape and keys.
    """
    if not isinstance(mapping, Mapping):
        raise CameraModelError(f"{source}: expected a mapping with keys {', '.join(MAPPING_KEYS)}")
    for key in MAPPING_KEYS:
        if key not in mapping:
            raise CameraModelError(
                f"{source}: missing key '{key}' (expected keys: {', '.join(MAPPING_KEYS)})"
            )
    return check_parameters(
        mapping["width"],
        mapping["height"],
        mapping["camera_matrix"],
        mapping["distortion_model"],
        mapping["distortion_coefficients"],
        where,
    )
