"""The ArUco carpet: marker layout, validation, ``carpet.yaml`` I/O and marker geometry.

Carpet (= world) frame: origin at the robot's start point, the centre of the
carpet's near edge; x forward into the carpet (0 .. depth), y left
(-width/2 .. width/2), z up. Markers lie flat, axis-aligned, their image "up"
pointing to +x and their image "right" to -y, so a robot at the origin looking
forward sees them upright. ``Marker.size`` is the side of the black square
(the full ArUco marker including its one-module black border) [m]; every marker
needs a white quiet zone of one module (size / (bits + 2)) around it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from calibrate.exceptions import CarpetError, DatasetError
from calibrate.session.dataset import DATASET_FILE
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.safe_yaml import read_yaml
from robot_description.plumbing.values import finite_number, shown_value

CARPET_FORMAT = "ipm-calibration-carpet"
CARPET_VERSION = 1
DEFAULT_DICTIONARY = "DICT_5X5_250"
#: libyaml's parser when PyYAML has it (about 6x faster on a 120-marker layout).
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def dictionary_names() -> list[str]:
    """Names of the predefined OpenCV ArUco dictionaries (``DICT_...``)."""
    return sorted(
        name
        for name in dir(cv2.aruco)
        if name.startswith("DICT_") and isinstance(getattr(cv2.aruco, name), int)
    )


@functools.cache
def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined ArUco dictionary ``name``; raises CarpetError for unknown names."""
    valid = dictionary_names()
    if name not in valid:
        raise CarpetError(f"unknown ArUco dictionary '{name}'; valid names: {', '.join(valid)}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def dictionary_size(name: str) -> int:
    """Number of marker ids in dictionary ``name`` (valid ids are 0 .. size-1)."""
    return int(aruco_dictionary(name).bytesList.shape[0])


def marker_bits(dictionary: str, marker_id: int) -> np.ndarray:
    """(B+2, B+2) bool cells of marker ``marker_id`` with its black border; True = white.

    Row 0 is the marker's top (+x on the carpet), column 0 its left (+y).
    """
    aruco = aruco_dictionary(dictionary)
    cells = aruco.markerSize + 2
    image = aruco.generateImageMarker(int(marker_id), cells, borderBits=1)
    return image > 127


@dataclass(frozen=True)
class Marker:
    """One marker: ``id`` in the carpet's dictionary, centre ``x``, ``y`` [m], side ``size`` [m]."""

    id: int
    x: float
    y: float
    size: float


@dataclass(frozen=True, eq=True)
class Carpet:
    """A marker layout: ArUco ``dictionary`` name, ``size`` = (width_y, depth_x) [m], ``markers``.

    The carpet covers x in [0, depth_x] and y in [-width_y / 2, width_y / 2].
    Construction validates the layout (raises CarpetError).
    """

    dictionary: str
    size: tuple[float, float]
    markers: tuple[Marker, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", (float(self.size[0]), float(self.size[1])))
        object.__setattr__(self, "markers", tuple(self.markers))
        validate_layout(self.dictionary, self.size, self.markers, "carpet")

    @property
    def width(self) -> float:
        """Carpet extent along y [m]."""
        return self.size[0]

    @property
    def depth(self) -> float:
        """Carpet extent along x [m]."""
        return self.size[1]

    # cached_property writes the instance __dict__ directly, so it works on a frozen class.
    @functools.cached_property
    def ids(self) -> np.ndarray:
        """(M,) int64 marker ids, in layout order (read-only)."""
        return _read_only(np.array([m.id for m in self.markers], dtype=np.int64))

    @functools.cached_property
    def positions(self) -> np.ndarray:
        """(M, 2) marker centres (x, y) in the carpet frame [m], layout order (read-only)."""
        return _read_only(np.array([(m.x, m.y) for m in self.markers], dtype=float).reshape(-1, 2))

    @functools.cached_property
    def sizes(self) -> np.ndarray:
        """(M,) marker sides [m], layout order (read-only)."""
        return _read_only(np.array([m.size for m in self.markers], dtype=float))

    @functools.cached_property
    def _id_order(self) -> np.ndarray:
        return _read_only(np.argsort(self.ids, kind="stable"))

    @property
    def bits(self) -> int:
        """Data bits per marker side of the dictionary (5 for DICT_5X5_*)."""
        return int(aruco_dictionary(self.dictionary).markerSize)

    def index_of(self, ids: Iterable[int] | np.ndarray, *, missing_ok: bool = False) -> np.ndarray:
        """(N,) int64 row of each id in ``markers``.

        Unknown ids raise CarpetError, or give -1 with ``missing_ok=True``.
        """
        query = np.asarray(ids, dtype=np.int64).reshape(-1)
        order = self._id_order
        sorted_ids = self.ids[order]
        if sorted_ids.size == 0:
            slot = np.zeros(query.shape, dtype=np.int64)
            found = np.zeros(query.shape, dtype=bool)
        else:
            slot = np.clip(np.searchsorted(sorted_ids, query), 0, sorted_ids.size - 1)
            found = sorted_ids[slot] == query
        if not missing_ok and not found.all():
            unknown = sorted(set(query[~found].tolist()))
            shown = ", ".join(str(i) for i in unknown[:10])
            more = f" (and {len(unknown) - 10} more)" if len(unknown) > 10 else ""
            raise CarpetError(f"marker id(s) {shown}{more} not on the carpet")
        return np.where(found, order[slot] if sorted_ids.size else -1, -1).astype(np.int64)

    def marker(self, marker_id: int) -> Marker:
        """The marker with id ``marker_id`` (raises CarpetError if absent)."""
        return self.markers[int(self.index_of([marker_id])[0])]

    def to_mapping(self) -> dict[str, Any]:
        """The ``carpet.yaml`` content as plain Python data."""
        return {
            "format": CARPET_FORMAT,
            "version": CARPET_VERSION,
            "dictionary": self.dictionary,
            "size": [self.size[0], self.size[1]],
            "markers": [{"id": m.id, "x": m.x, "y": m.y, "size": m.size} for m in self.markers],
        }

    @classmethod
    def from_mapping(cls, mapping: Any, source: str = "carpet") -> Carpet:
        """Parse a carpet mapping (``carpet.yaml`` content); ``source`` names it in errors.

        ``format`` and ``version`` are optional (an inline carpet in dataset.yaml
        may omit them) but must be right when given.
        """
        if not isinstance(mapping, Mapping):
            raise CarpetError(f"{source}: expected a mapping, got {type(mapping).__name__}")
        known = {"format", "version", "dictionary", "size", "markers"}
        unknown = sorted(str(k) for k in mapping if k not in known)
        if unknown:
            valid_keys = ", ".join(sorted(known))
            raise CarpetError(
                f"{source}: unknown key(s) {', '.join(unknown)}; valid keys: {valid_keys}"
            )
        if "format" in mapping and mapping["format"] != CARPET_FORMAT:
            raise CarpetError(
                f"{source}: format: expected '{CARPET_FORMAT}', got {mapping['format']!r}"
            )
        version = mapping.get("version", CARPET_VERSION)
        if version != CARPET_VERSION or isinstance(version, bool):
            raise CarpetError(
                f"{source}: version: expected {CARPET_VERSION}, got {mapping['version']!r}"
            )
        for key in ("dictionary", "size", "markers"):
            if key not in mapping:
                raise CarpetError(f"{source}: missing key '{key}'")
        dictionary = mapping["dictionary"]
        if not isinstance(dictionary, str):
            raise CarpetError(f"{source}: dictionary: expected a name such as {DEFAULT_DICTIONARY}")
        size = mapping["size"]
        if not isinstance(size, list | tuple) or len(size) != 2:
            raise CarpetError(
                f"{source}: size: expected [width_y, depth_x] in metres, got {size!r}"
            )
        size_values = (
            _number(size[0], f"{source}: size[0]"),
            _number(size[1], f"{source}: size[1]"),
        )
        raw_markers = mapping["markers"]
        if not isinstance(raw_markers, list):
            raise CarpetError(f"{source}: markers: expected a list of {{id, x, y, size}}")
        markers = []
        for index, entry in enumerate(raw_markers):
            where = f"{source}: markers[{index}]"
            if not isinstance(entry, Mapping):
                raise CarpetError(f"{where}: expected a mapping {{id, x, y, size}}")
            extra = sorted(str(k) for k in entry if k not in ("id", "x", "y", "size"))
            if extra:
                raise CarpetError(
                    f"{where}: unknown key(s) {', '.join(extra)}; valid: id, x, y, size"
                )
            for key in ("id", "x", "y", "size"):
                if key not in entry:
                    raise CarpetError(f"{where}: missing key '{key}'")
            marker_id = entry["id"]
            if isinstance(marker_id, bool) or not isinstance(marker_id, int):
                raise CarpetError(f"{where}.id: expected an integer, got {marker_id!r}")
            markers.append(
                Marker(
                    id=marker_id,
                    x=_number(entry["x"], f"{where}.x"),
                    y=_number(entry["y"], f"{where}.y"),
                    size=_number(entry["size"], f"{where}.size"),
                )
            )
        validate_layout(dictionary, size_values, markers, source)
        return cls(dictionary=dictionary, size=size_values, markers=tuple(markers))


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _number(value: Any, where: str) -> float:
    number = finite_number(value)
    if number is None:
        kind = "number" if isinstance(value, bool) or not isinstance(value, int | float) else (
            "finite number"
        )
        raise CarpetError(f"{where}: expected a {kind}, got {shown_value(value)}")
    return number


def validate_layout(
    dictionary: str, size: tuple[float, float], markers: Iterable[Marker], source: str
) -> None:
    """Raise CarpetError (naming ``source`` and the marker index) for an invalid layout.

    Rules: known dictionary; positive finite carpet size; ids unique and in the
    dictionary; sizes positive; each marker with its one-module quiet zone inside
    the carpet; no marker inside another marker's square or quiet zone.
    """
    markers = list(markers)
    try:
        count = dictionary_size(dictionary)
    except CarpetError as error:
        raise CarpetError(f"{source}: dictionary: {error}") from None
    width, depth = size
    for name, value in (("size[0] (width_y)", width), ("size[1] (depth_x)", depth)):
        if not (math.isfinite(value) and value > 0):
            raise CarpetError(f"{source}: {name}: expected a positive length [m], got {value!r}")
    seen: dict[int, int] = {}
    for index, m in enumerate(markers):
        where = f"{source}: markers[{index}] (id {m.id})"
        if not 0 <= m.id < count:
            raise CarpetError(f"{where}: id not in {dictionary} (valid ids 0..{count - 1})")
        if m.id in seen:
            raise CarpetError(f"{where}: duplicate id, also markers[{seen[m.id]}]")
        seen[m.id] = index
        for key in ("x", "y", "size"):
            if not math.isfinite(getattr(m, key)):
                raise CarpetError(f"{where}: {key} must be finite, got {getattr(m, key)!r}")
        if m.size <= 0:
            raise CarpetError(f"{where}: size must be positive [m], got {m.size!r}")
    if not markers:
        return
    bits = int(aruco_dictionary(dictionary).markerSize)
    centres = np.array([(m.x, m.y) for m in markers], dtype=float)
    half = np.array([m.size for m in markers], dtype=float) / 2
    module = 2 * half / (bits + 2)
    reach = half + module
    eps = 1e-9
    outside = (
        (centres[:, 0] - reach < -eps)
        | (centres[:, 0] + reach > depth + eps)
        | (np.abs(centres[:, 1]) + reach > width / 2 + eps)
    )
    if outside.any():
        index = int(np.flatnonzero(outside)[0])
        m = markers[index]
        raise CarpetError(
            f"{source}: markers[{index}] (id {m.id}): marker at x={m.x}, y={m.y} size {m.size} "
            f"with its one-module quiet zone ({module[index]:.4g} m) is outside the carpet "
            f"(x in [0, {depth}], y in [{-width / 2}, {width / 2}])"
        )
    # Chebyshev gap between squares must leave the larger quiet zone free.
    gap = np.maximum(
        np.abs(centres[:, None, 0] - centres[None, :, 0]),
        np.abs(centres[:, None, 1] - centres[None, :, 1]),
    ) - (half[:, None] + half[None, :])
    need = np.maximum(module[:, None], module[None, :])
    clash = np.triu(gap < need - eps, k=1)
    if clash.any():
        i, j = (int(v) for v in np.argwhere(clash)[0])
        raise CarpetError(
            f"{source}: markers[{i}] (id {markers[i].id}) and markers[{j}] (id {markers[j].id}) "
            f"overlap or touch: their squares are {max(gap[i, j], 0.0):.4g} m apart, at least "
            f"{need[i, j]:.4g} m (one module of quiet zone) is needed"
        )


def marker_corners(marker: Marker) -> np.ndarray:
    """(4, 2) corners (x, y) [m] of ``marker`` in ArUco order (top-left, top-right, ...)."""
    h = marker.size / 2
    return np.array(
        [
            (marker.x + h, marker.y + h),
            (marker.x + h, marker.y - h),
            (marker.x - h, marker.y - h),
            (marker.x - h, marker.y + h),
        ]
    )


def marker_rectangles(carpet: Carpet) -> np.ndarray:
    """(K, 4) black rectangles (x_min, x_max, y_min, y_max) [m] drawing every marker.

    Black cells of one cell row are merged into runs, so no seams show between
    neighbours. The PDF, the PNG preview and the renderer's texture all draw these.
    """
    rects: list[tuple[float, float, float, float]] = []
    for m in carpet.markers:
        white = marker_bits(carpet.dictionary, m.id)
        cells = white.shape[0]
        cell = m.size / cells
        top = m.x + m.size / 2
        left = m.y + m.size / 2
        for row in range(cells):
            x_max = top - row * cell
            x_min = top - (row + 1) * cell
            col = 0
            while col < cells:
                if white[row, col]:
                    col += 1
                    continue
                start = col
                while col < cells and not white[row, col]:
                    col += 1
                rects.append((x_min, x_max, left - col * cell, left - start * cell))
    return np.array(rects, dtype=float).reshape(-1, 4)


def default_carpet() -> Carpet:
    """The paper's carpet: 3 m (y) x 1.5 m (x), 120 DICT_5X5_250 markers, ids 0..119.

    8 rows (x = 0.21 .. 1.40 m, 0.17 m apart) of 15 columns (y = 1.4 .. -1.4 m,
    0.2 m apart), every marker square at x >= 0.15 m (clear of the feet); ids
    row by row from the near row, left (+y) to right. Marker side grows with the
    distance d from the start point, size = 0.085 d clipped to 4 .. 12 cm (to the
    mm), so far markers still span enough pixels.
    """
    markers = []
    for row in range(8):
        x = round(0.21 + 0.17 * row, 6)
        for col in range(15):
            y = round(1.4 - 0.2 * col, 6)
            size = round(min(max(0.085 * math.hypot(x, y), 0.04), 0.12), 3)
            markers.append(Marker(id=row * 15 + col, x=x, y=y, size=size))
    return Carpet(dictionary=DEFAULT_DICTIONARY, size=(3.0, 1.5), markers=tuple(markers))


def load_carpet(path: str | Path) -> Carpet:
    """Read and validate a ``carpet.yaml`` (format ipm-calibration-carpet, version 1)."""
    path = Path(path)
    # the one YAML reader: unique keys, aliases and nesting bounded, one-line errors
    mapping = read_yaml(path, CarpetError, fast=True)
    if not isinstance(mapping, Mapping):
        raise CarpetError(f"{path}: expected a mapping with format: {CARPET_FORMAT}")
    if "format" not in mapping or "version" not in mapping:
        raise CarpetError(
            f"{path}: missing 'format: {CARPET_FORMAT}' / 'version: {CARPET_VERSION}' keys"
        )
    return Carpet.from_mapping(mapping, str(path))


def yaml_float(value: float) -> str:
    """``repr`` of ``value`` as a YAML 1.1 float (PyYAML reads ``1e-05`` as a string)."""
    text = repr(float(value))
    if "e" in text and "." not in text:
        text = text.replace("e", ".0e", 1)
    return text


def carpet_yaml(carpet: Carpet) -> str:
    """The ``carpet.yaml`` text of ``carpet`` (one flow mapping per marker, repr floats)."""
    lines = [
        f"format: {CARPET_FORMAT}",
        f"version: {CARPET_VERSION}",
        f"dictionary: {carpet.dictionary}",
        f"size: [{yaml_float(carpet.size[0])}, {yaml_float(carpet.size[1])}]"
        "  # width (y), depth (x) [m]",
        "markers:  # centre in the carpet frame, side of the black square [m]",
    ]
    for m in carpet.markers:
        lines.append(
            f"  - {{id: {m.id}, x: {yaml_float(m.x)}, y: {yaml_float(m.y)}, "
            f"size: {yaml_float(m.size)}}}"
        )
    if not carpet.markers:
        lines[-1] = "markers: []"
    return "\n".join(lines) + "\n"


def write_carpet(carpet: Carpet, path: str | Path) -> None:
    """Write ``carpet`` as ``carpet.yaml`` atomically."""
    atomic_write_text(path, carpet_yaml(carpet))


def read_carpet_reference(root: Path, value: Any) -> tuple[Carpet, str]:
    """dataset.yaml's ``carpet:``: a carpet.yaml beside it, or an inline layout; the carpet
    and how messages name it."""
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
