"""Carpet layout: the default carpet, validation errors, carpet.yaml I/O, marker geometry."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calibrate.exceptions import CarpetError
from calibrate.targets.carpet.layout import (
    Carpet,
    Marker,
    default_carpet,
    dictionary_names,
    load_carpet,
    marker_bits,
    marker_corners,
    marker_rectangles,
    write_carpet,
)


def small_carpet() -> Carpet:
    return Carpet(
        dictionary="DICT_5X5_250",
        size=(1.0, 0.5),
        markers=(
            Marker(id=3, x=0.2, y=0.2, size=0.07),
            Marker(id=7, x=0.2, y=-0.2, size=0.07),
            Marker(id=42, x=0.35, y=0.0, size=0.1),
        ),
    )


def test_default_carpet_is_the_papers() -> None:
    carpet = default_carpet()
    assert carpet.dictionary == "DICT_5X5_250"
    assert carpet.size == (3.0, 1.5)
    assert len(carpet.markers) == 120
    assert sorted(carpet.ids.tolist()) == list(range(120))
    half = carpet.sizes / 2
    # Every marker square starts at x >= 0.15 m, clear of the robot's feet.
    assert (carpet.positions[:, 0] - half).min() >= 0.15 - 1e-12
    assert carpet.sizes.min() >= 0.04 - 1e-12 and carpet.sizes.max() <= 0.12 + 1e-12


def test_default_marker_size_grows_with_distance() -> None:
    carpet = default_carpet()
    distance = np.hypot(carpet.positions[:, 0], carpet.positions[:, 1])
    order = np.argsort(distance)
    assert np.all(np.diff(carpet.sizes[order]) >= -1e-3)  # mm rounding only
    assert carpet.sizes[order[0]] < carpet.sizes[order[-1]]


def test_default_markers_keep_a_quiet_zone() -> None:
    carpet = default_carpet()
    module = carpet.sizes / (carpet.bits + 2)
    p = carpet.positions
    half = carpet.sizes / 2
    for i in range(len(p)):
        gap = np.maximum(np.abs(p[:, 0] - p[i, 0]), np.abs(p[:, 1] - p[i, 1])) - (half + half[i])
        gap[i] = np.inf
        assert gap.min() >= max(module[i], module.max()) - 1e-12
    # Inside the carpet including the quiet zone.
    assert (p[:, 0] - half - module).min() >= 0
    assert (p[:, 0] + half + module).max() <= 1.5
    assert (np.abs(p[:, 1]) + half + module).max() <= 1.5


def test_default_markers_stay_detectable_in_size() -> None:
    # A camera 0.45 m high with fx = 500 px sees each marker's side at s f / D
    # pixels (D the slant distance): far markers are larger so this stays >= 16 px
    # across the carpet up to 1.5 m away (the paper: sizes follow detection range).
    carpet = default_carpet()
    slant = np.sqrt((carpet.positions**2).sum(axis=1) + 0.45**2)
    span_px = carpet.sizes * 500.0 / slant
    near = np.hypot(carpet.positions[:, 0], carpet.positions[:, 1]) <= 1.5
    assert span_px[near].min() >= 16.0


def test_index_of_and_positions() -> None:
    carpet = small_carpet()
    assert carpet.index_of([42, 3, 7, 3]).tolist() == [2, 0, 1, 0]
    np.testing.assert_array_equal(carpet.positions[carpet.index_of([7])], [[0.2, -0.2]])
    assert carpet.index_of([5, 42], missing_ok=True).tolist() == [-1, 2]
    with pytest.raises(CarpetError, match="marker id.*5.*not on the carpet"):
        carpet.index_of([5, 42])
    with pytest.raises(ValueError):
        carpet.positions[0, 0] = 1.0  # read-only view


def test_mapping_round_trip_and_yaml_file(tmp_path: Path) -> None:
    carpet = default_carpet()
    assert Carpet.from_mapping(carpet.to_mapping(), "x") == carpet
    path = tmp_path / "carpet.yaml"
    write_carpet(carpet, path)
    loaded = load_carpet(path)
    assert loaded == carpet
    np.testing.assert_array_equal(loaded.positions, carpet.positions)
    raw = yaml.safe_load(path.read_text())
    assert raw["format"] == "ipm-calibration-carpet" and raw["version"] == 1
    assert raw["markers"][0] == {"id": 0, "x": 0.21, "y": 1.4, "size": 0.12}


def test_yaml_floats_that_yaml_would_misread_round_trip(tmp_path: Path) -> None:
    # PyYAML reads "1e-05" as a string; the writer must emit "1.0e-05".
    carpet = Carpet("DICT_5X5_250", (1.0, 0.5), (Marker(1, 0.2, 1e-05, 0.05),))
    write_carpet(carpet, tmp_path / "c.yaml")
    assert load_carpet(tmp_path / "c.yaml").markers[0].y == 1e-05


def _layout(**changes: object) -> dict:
    mapping = small_carpet().to_mapping()
    mapping.update(changes)
    return mapping


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        (
            _layout(dictionary="DICT_5X5_251"),
            r"src: dictionary: unknown ArUco dictionary 'DICT_5X5_251'; valid names: .*DICT_5X5_250",
        ),
        (
            _layout(markers=[{"id": 3, "x": 0.2, "y": 0.2, "size": 0.07}] * 2),
            r"src: markers\[1\] \(id 3\): duplicate id, also markers\[0\]",
        ),
        (
            _layout(markers=[{"id": 250, "x": 0.2, "y": 0.2, "size": 0.07}]),
            r"src: markers\[0\] \(id 250\): id not in DICT_5X5_250 \(valid ids 0..249\)",
        ),
        (
            _layout(markers=[{"id": 1, "x": 0.2, "y": 0.2, "size": 0.0}]),
            r"src: markers\[0\] \(id 1\): size must be positive",
        ),
        (
            _layout(markers=[{"id": 1, "x": 0.2, "y": 0.2, "size": -0.05}]),
            r"src: markers\[0\] \(id 1\): size must be positive",
        ),
        (
            _layout(markers=[{"id": 1, "x": 0.48, "y": 0.0, "size": 0.05}]),
            r"src: markers\[0\] \(id 1\): .* is outside the carpet \(x in \[0, 0.5\]",
        ),
        (
            _layout(markers=[{"id": 1, "x": 0.2, "y": -0.49, "size": 0.05}]),
            r"src: markers\[0\] \(id 1\): .* outside the carpet",
        ),
        (
            _layout(
                markers=[
                    {"id": 1, "x": 0.2, "y": 0.0, "size": 0.07},
                    {"id": 2, "x": 0.2, "y": 0.075, "size": 0.07},
                ]
            ),
            r"src: markers\[0\] \(id 1\) and markers\[1\] \(id 2\) overlap or touch: .*one module of quiet zone",
        ),
        (_layout(size=[1.0]), r"src: size: expected \[width_y, depth_x\]"),
        (_layout(size=[1.0, -2.0]), r"src: size\[1\] \(depth_x\): expected a positive length"),
        (
            _layout(markers=[{"id": 1, "x": 0.2, "y": 0.0}]),
            r"src: markers\[0\]: missing key 'size'",
        ),
        (
            _layout(markers=[{"id": 1, "x": "a", "y": 0.0, "size": 0.05}]),
            r"src: markers\[0\].x: expected a number, got 'a'",
        ),
        (
            _layout(markers=[{"id": 1, "x": float("nan"), "y": 0.0, "size": 0.05}]),
            r"src: markers\[0\].x: expected a finite number",
        ),
        (
            _layout(markers=[{"id": 1.5, "x": 0.2, "y": 0.0, "size": 0.05}]),
            r"src: markers\[0\].id: expected an integer",
        ),
        (_layout(format="other"), r"src: format: expected 'ipm-calibration-carpet'"),
        (_layout(version=2), r"src: version: expected 1, got 2"),
        (_layout(colour="red"), r"src: unknown key\(s\) colour; valid keys: "),
    ],
)
def test_invalid_layouts_name_the_problem(mapping: dict, message: str) -> None:
    with pytest.raises(CarpetError, match=message):
        Carpet.from_mapping(mapping, "src")


def test_touching_quiet_zones_are_allowed() -> None:
    # Squares exactly one module apart: each quiet zone is free.
    size = 0.07
    module = size / 7
    Carpet(
        "DICT_5X5_250", (1.0, 0.5), (Marker(1, 0.2, 0.0, size), Marker(2, 0.2, size + module, size))
    )


def test_constructor_validates_too() -> None:
    carpet = small_carpet()
    with pytest.raises(CarpetError, match="duplicate id"):
        replace(carpet, markers=carpet.markers + (Marker(3, 0.4, -0.3, 0.05),))


def test_load_errors_name_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "none.yaml"
    with pytest.raises(CarpetError, match=f"{missing}: cannot read"):
        load_carpet(missing)
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: ipm-calibration-carpet\nversion: 1\nmarkers: [\n")
    with pytest.raises(CarpetError, match=f"{bad}: not valid YAML"):
        load_carpet(bad)
    no_format = tmp_path / "nofmt.yaml"
    no_format.write_text(yaml.safe_dump({"dictionary": "DICT_5X5_250"}))
    with pytest.raises(CarpetError, match="missing 'format: ipm-calibration-carpet'"):
        load_carpet(no_format)
    wrong = tmp_path / "wrong.yaml"
    mapping = small_carpet().to_mapping()
    mapping["markers"][1]["id"] = 3
    wrong.write_text(yaml.safe_dump(mapping))
    with pytest.raises(CarpetError, match=rf"{wrong}: markers\[1\] \(id 3\): duplicate id"):
        load_carpet(wrong)


def test_dictionary_names_are_opencv_dictionaries() -> None:
    names = dictionary_names()
    assert "DICT_5X5_250" in names and "DICT_4X4_50" in names
    assert all(isinstance(getattr(cv2.aruco, n), int) for n in names)


def test_marker_bits_match_opencv_marker_image() -> None:
    image = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_250), 17, 70
    )
    cells = image[5::10, 5::10] > 127
    np.testing.assert_array_equal(marker_bits("DICT_5X5_250", 17), cells)
    assert not marker_bits("DICT_5X5_250", 17)[0].any()  # black border


def test_marker_rectangles_cover_exactly_the_black_cells() -> None:
    carpet = small_carpet()
    rects = marker_rectangles(carpet)
    area = ((rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])).sum()
    expected = sum(
        (~marker_bits(carpet.dictionary, m.id)).sum() * (m.size / 7) ** 2 for m in carpet.markers
    )
    assert math.isclose(area, expected, rel_tol=1e-12)
    # Every rectangle lies inside its marker's square.
    for x0, x1, y0, y1 in rects:
        inside = [
            m
            for m in carpet.markers
            if m.x - m.size / 2 - 1e-12 <= x0
            and x1 <= m.x + m.size / 2 + 1e-12
            and m.y - m.size / 2 - 1e-12 <= y0
            and y1 <= m.y + m.size / 2 + 1e-12
        ]
        assert len(inside) == 1


def test_marker_corners_in_aruco_order() -> None:
    corners = marker_corners(Marker(1, 0.5, 0.1, 0.2))
    # top-left (far, left), top-right (far, right), bottom-right, bottom-left
    np.testing.assert_allclose(corners, [[0.6, 0.2], [0.6, 0.0], [0.4, 0.0], [0.4, 0.2]])
