"""The soccer field: its lines as segments and circles, marks, crossings and goal posts.

A field is described by a ``field.yaml`` (format ``ipm-calibration-field`` v1)
holding the standard dimensions of the rule books (``dimensions``, [m]) and
whether they are measured to the outer edges of the lines (Humanoid League)
or to their centres (SPL). :func:`load_field` validates the file (one line
naming the file and key on any problem, :class:`FieldError`) and builds the
geometry on the lines' centres, in the *field frame*: origin at the centre
mark, x towards the goal at +x, y to the left, z up [m].

Bundled fields (``calibrate/targets/field/fields/*.yaml``): ``kidsize``, ``adultsize``,
``spl``; each file cites where its numbers come from.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibrate.exceptions import DatasetError
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.safe_yaml import read_yaml

FIELD_FORMAT = "ipm-calibration-field"
FIELD_VERSION = 1
FIELDS_DIR = Path(__file__).resolve().parent / "fields"
BUNDLED_FIELDS = ("kidsize", "adultsize", "spl")
MEASURED_TO = ("outer_edges", "line_centres")
#: The dimensions a field.yaml gives [m], with what they are.
DIMENSIONS: dict[str, str] = {
    "field_length": "touchline length, goal line to goal line (A)",
    "field_width": "goal line length (B)",
    "goal_depth": "depth of the goal behind the goal line (C)",
    "goal_width": "between the goal posts (D)",
    "goal_area_length": "goal area, from the goal line (E)",
    "goal_area_width": "goal area, across (F)",
    "penalty_mark_distance": "goal line to the penalty mark's centre (G)",
    "centre_circle_diameter": "centre circle (H)",
    "border_strip_width": "green border outside the lines (I)",
    "penalty_area_length": "penalty area, from the goal line (J)",
    "penalty_area_width": "penalty area, across (K)",
    "line_width": "width of every white line",
    "penalty_mark_size": "arm length of the penalty and centre marks",
    "goal_post_diameter": "goal post diameter",
    "goal_height": "goal post height",
}
#: Kinds of point feature (crossings and marks).
FEATURE_KINDS = ("L", "T", "X", "mark")
TOP_KEYS = ("format", "version", "name", "source", "measured_to", "dimensions")


class FieldError(DatasetError):
    """A field.yaml that is malformed or describes an impossible field."""


@dataclass(frozen=True, eq=False)
class FieldModel:
    """A soccer field's geometry on the lines' centres, field frame [m].

    Attributes:
        name, source: the field's name and where its numbers come from.
        dimensions: the field.yaml dimensions [m] (as given).
        measured_to: ``outer_edges`` or ``line_centres`` (how ``dimensions`` measure).
        segments: (S, 2, 2) straight line pieces, start and end (x, y).
        circles: (C, 3) circle centre (x, y) and radius of the line's centre.
        features: (P, 2) crossings and marks (x, y); ``feature_kinds`` (P,) their kinds.
        posts: (Q, 2) goal post centres (x, y).
    """

    name: str
    source: str
    dimensions: dict[str, float]
    measured_to: str
    segments: np.ndarray
    circles: np.ndarray
    features: np.ndarray
    feature_kinds: np.ndarray
    posts: np.ndarray

    @property
    def line_width(self) -> float:
        return self.dimensions["line_width"]

    @property
    def half_length(self) -> float:
        """x of the goal lines' centres [m]."""
        return float(np.max(np.abs(self.segments[..., 0])))

    @property
    def half_width(self) -> float:
        """y of the touchlines' centres [m]."""
        return float(np.max(np.abs(self.segments[..., 1])))

    @property
    def extent(self) -> tuple[float, float]:
        """Half length and half width of the green carpet, border strip included [m]."""
        border = self.dimensions["border_strip_width"]
        edge = self.line_width / 2 if self.measured_to == "line_centres" else 0.0
        return self.half_length + edge + border, self.half_width + edge + border

    def to_mapping(self) -> dict[str, Any]:
        return {
            "format": FIELD_FORMAT,
            "version": FIELD_VERSION,
            "name": self.name,
            "source": self.source,
            "measured_to": self.measured_to,
            "dimensions": {k: float(self.dimensions[k]) for k in DIMENSIONS},
        }


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FieldError(f"{where}: expected a length in metres, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise FieldError(f"{where}: expected a positive finite length [m], got {value!r}")
    return value


def field_from_mapping(mapping: Any, source: str = "field.yaml") -> FieldModel:
    """Validate a field.yaml mapping and build the geometry (raises :class:`FieldError`)."""
    if not isinstance(mapping, Mapping):
        raise FieldError(f"{source}: expected a mapping with format: {FIELD_FORMAT}")
    if mapping.get("format") != FIELD_FORMAT:
        raise FieldError(
            f"{source}: format: expected '{FIELD_FORMAT}', got {mapping.get('format')!r}"
        )
    if mapping.get("version") != FIELD_VERSION:
        raise FieldError(
            f"{source}: version: expected {FIELD_VERSION}, got {mapping.get('version')!r}"
        )
    unknown = sorted(str(k) for k in mapping if k not in TOP_KEYS)
    if unknown:
        raise FieldError(
            f"{source}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(TOP_KEYS)}"
        )
    measured_to = mapping.get("measured_to", "line_centres")
    if measured_to not in MEASURED_TO:
        raise FieldError(
            f"{source}: measured_to: expected one of {', '.join(MEASURED_TO)}, got {measured_to!r}"
        )
    dims = mapping.get("dimensions")
    if not isinstance(dims, Mapping):
        raise FieldError(f"{source}: dimensions: expected a mapping of {', '.join(DIMENSIONS)}")
    unknown = sorted(str(k) for k in dims if k not in DIMENSIONS)
    if unknown:
        raise FieldError(
            f"{source}: dimensions: unknown key(s) {', '.join(unknown)}; valid: "
            f"{', '.join(DIMENSIONS)}"
        )
    missing = [k for k in DIMENSIONS if k not in dims]
    if missing:
        raise FieldError(f"{source}: dimensions: missing {', '.join(missing)}")
    d = {k: _number(dims[k], f"{source}: dimensions.{k}") for k in DIMENSIONS}
    for inner, outer in (
        ("goal_area_length", "penalty_area_length"),
        ("goal_area_width", "penalty_area_width"),
        ("goal_width", "goal_area_width"),
        ("penalty_area_width", "field_width"),
        ("centre_circle_diameter", "field_width"),
        ("line_width", "goal_area_length"),
    ):
        if d[inner] >= d[outer]:
            raise FieldError(
                f"{source}: dimensions.{inner} ({d[inner]:g} m) must be smaller than "
                f"{outer} ({d[outer]:g} m)"
            )
    if d["penalty_area_length"] + d["centre_circle_diameter"] / 2 >= d["field_length"] / 2:
        raise FieldError(
            f"{source}: dimensions: penalty_area_length + centre_circle_diameter / 2 "
            f"({d['penalty_area_length'] + d['centre_circle_diameter'] / 2:g} m) must be smaller "
            f"than half the field_length ({d['field_length'] / 2:g} m)"
        )
    if d["penalty_mark_distance"] >= d["field_length"] / 2:
        raise FieldError(
            f"{source}: dimensions.penalty_mark_distance ({d['penalty_mark_distance']:g} m) must "
            f"be smaller than half the field_length ({d['field_length'] / 2:g} m)"
        )
    name = str(mapping.get("name", Path(source).stem))
    return _build(name, str(mapping.get("source", "")), d, measured_to)


def _build(name: str, source: str, d: dict[str, float], measured_to: str) -> FieldModel:
    """The geometry on the lines' centres from the dimensions."""
    w = d["line_width"]
    # outer-edge measures: every line's centre lies half a line width inside
    inset = w / 2 if measured_to == "outer_edges" else 0.0
    a = d["field_length"] / 2 - inset
    b = d["field_width"] / 2 - inset
    goal_area_x = a + inset - d["goal_area_length"] + inset
    goal_area_y = d["goal_area_width"] / 2 - inset
    penalty_x = a + inset - d["penalty_area_length"] + inset
    penalty_y = d["penalty_area_width"] / 2 - inset
    mark_x = a + inset - d["penalty_mark_distance"]
    radius = d["centre_circle_diameter"] / 2 + inset
    arm = d["penalty_mark_size"] / 2
    segments = [
        ((-a, b), (a, b)),
        ((-a, -b), (a, -b)),
        ((0.0, -b), (0.0, b)),
    ]
    features: list[tuple[float, float, str]] = [
        (0.0, b, "T"), (0.0, -b, "T"), (0.0, radius, "X"), (0.0, -radius, "X"),
        (0.0, 0.0, "mark"),
    ]  # fmt: skip
    for s in (-1.0, 1.0):
        segments.append(((s * a, -b), (s * a, b)))
        for x_in, y_in in ((goal_area_x, goal_area_y), (penalty_x, penalty_y)):
            segments.append(((s * x_in, -y_in), (s * x_in, y_in)))
            segments.append(((s * a, y_in), (s * x_in, y_in)))
            segments.append(((s * a, -y_in), (s * x_in, -y_in)))
            for sy in (-1.0, 1.0):
                features.append((s * a, sy * y_in, "T"))
                features.append((s * x_in, sy * y_in, "L"))
        for sy in (-1.0, 1.0):
            features.append((s * a, sy * b, "L"))
        features.append((s * mark_x, 0.0, "mark"))
    for x, y in ((-mark_x, 0.0), (mark_x, 0.0), (0.0, 0.0)):  # the marks' crosses
        segments.append(((x - arm, y), (x + arm, y)))
        if (x, y) != (0.0, 0.0):  # the centre mark's cross: its y arm lies on the centre line
            segments.append(((x, y - arm), (x, y + arm)))
    post_x = a + inset + d["goal_post_diameter"] / 2
    post_y = d["goal_width"] / 2 + d["goal_post_diameter"] / 2
    posts = [(s * post_x, sy * post_y) for s in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    return FieldModel(
        name=name,
        source=source,
        dimensions=d,
        measured_to=measured_to,
        segments=np.array(segments, dtype=float),
        circles=np.array([[0.0, 0.0, radius]]),
        features=np.array([f[:2] for f in features], dtype=float),
        feature_kinds=np.array([f[2] for f in features]),
        posts=np.array(posts, dtype=float),
    )


def load_field(spec: str | os.PathLike[str]) -> FieldModel:
    """A bundled field by name (``kidsize``, ``adultsize``, ``spl``) or a field.yaml path."""
    text = str(spec)
    if text in BUNDLED_FIELDS:
        path = FIELDS_DIR / f"{text}.yaml"
    else:
        path = Path(spec)
        if not path.is_file():
            raise FieldError(
                f"field '{text}': not a bundled field ({', '.join(BUNDLED_FIELDS)}) and no such file"
            )
    mapping = read_yaml(path, FieldError, name=str(path))
    return field_from_mapping(mapping, str(path) if text not in BUNDLED_FIELDS else f"{text}.yaml")


def field_yaml(field: FieldModel) -> str:
    """The field.yaml text of ``field``."""
    import yaml

    header = f"# {field.name}: {field.source}\n" if field.source else ""
    return header + yaml.safe_dump(field.to_mapping(), sort_keys=False)


def write_field(field: FieldModel, path: str | os.PathLike[str]) -> None:
    """Write ``field`` as a field.yaml, atomically."""
    atomic_write_text(path, field_yaml(field))


# ----------------------------------------------------------------------------- distances


def segment_distances(points: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, S) distances [m] of points (N, 2) to segments (S, 2, 2), and (N, S, 2) the
    unit normals of the segments' lines pointing towards each point (any normal where
    the point is on the line)."""
    a, b = segments[:, 0], segments[:, 1]  # (S, 2)
    direction = b - a
    length2 = np.sum(direction**2, axis=1)
    rel = points[:, None, :] - a[None]  # (N, S, 2)
    t = np.clip(np.einsum("nsk,sk->ns", rel, direction) / length2, 0.0, 1.0)
    closest = a[None] + t[..., None] * direction[None]
    distance = np.linalg.norm(points[:, None, :] - closest, axis=2)
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1) / np.sqrt(length2)[:, None]
    side = np.sign(np.einsum("nsk,sk->ns", rel, normal))
    side[side == 0] = 1.0
    return distance, side[..., None] * normal[None]


def circle_distances(points: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """(N, C) distances [m] of points (N, 2) to circles (C, 3) (centre x, y, radius)."""
    radial = np.linalg.norm(points[:, None, :] - circles[None, :, :2], axis=2)
    return np.abs(radial - circles[None, :, 2])


def nearest_line_distance(field: FieldModel, points: np.ndarray) -> np.ndarray:
    """(N,) distance [m] of each point (N, 2) to the nearest line of the field."""
    points = np.asarray(points, float).reshape(-1, 2)
    best = segment_distances(points, field.segments)[0].min(axis=1)
    if len(field.circles):
        best = np.minimum(best, circle_distances(points, field.circles).min(axis=1))
    return best
