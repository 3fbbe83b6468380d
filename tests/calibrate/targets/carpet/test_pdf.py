"""The printable carpet: page sizes, tiling, PDF content, decoding, PNG preview, CLI.

No PDF renderer is installed, so the PDF's content stream (written uncompressed)
is parsed here and its filled rectangles rasterised independently of the
package's own raster code; the ArUco detector must then read every id.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from reportlab.pdfbase.pdfmetrics import stringWidth

from calibrate.cli.program import main
from calibrate.exceptions import CarpetError
from calibrate.targets.carpet.detect import detect_markers
from calibrate.targets.carpet.layout import (
    Carpet,
    Marker,
    default_carpet,
    load_carpet,
    marker_rectangles,
)
from calibrate.targets.carpet.pdf import (
    OVERLAP_MM,
    PT_PER_MM,
    carpet_pdf_bytes,
    plan_tiles,
    preview_id_labels,
    preview_image,
    rasterize_carpet,
    tile_rectangles_pt,
)


def pdf_pages(data: bytes) -> list[tuple[list[float], str]]:
    """(MediaBox, content stream) of every page, in page order."""
    text = data.decode("latin-1")
    objects = {
        int(m.group(1)): m.group(2)
        for m in re.finditer(r"(\d+) 0 obj\s*(.*?)endobj", text, flags=re.DOTALL)
    }
    kids = re.search(r"/Kids \[([^\]]*)\]", text)
    assert kids is not None
    pages = []
    for ref in re.findall(r"(\d+) 0 R", kids.group(1)):
        page = objects[int(ref)]
        box = re.search(r"/MediaBox \[([^\]]*)\]", page)
        contents = re.search(r"/Contents (\d+) 0 R", page)
        assert box is not None and contents is not None
        stream = re.search(r"stream\r?\n(.*?)endstream", objects[int(contents.group(1))], re.DOTALL)
        assert stream is not None
        pages.append(([float(v) for v in box.group(1).split()], stream.group(1)))
    return pages


def filled_rectangles(content: str) -> tuple[np.ndarray, tuple[float, ...] | None]:
    """Black filled rectangles (x, y, w, h) [pt] of a content stream, and the clip rectangle."""
    content = re.sub(r"BT.*?ET", " ", content, flags=re.DOTALL)  # text
    stack: list[float] = []
    pending: list[tuple[float, ...]] = []
    filled: list[tuple[float, ...]] = []
    gray = 0.0
    clip = None
    for token in content.split():
        try:
            stack.append(float(token))
            continue
        except ValueError:
            pass
        if token == "re":
            pending.append(tuple(stack[-4:]))
        elif token in ("f", "f*"):
            if gray == 0.0:
                filled.extend(pending)
            pending = []
        elif token in ("W", "W*"):
            clip = pending[-1]
        elif token == "n":
            pending = []
        elif token == "g":
            gray = stack[-1]
        elif token == "cm":
            assert stack[-6:] == [1, 0, 0, 1, 0, 0]  # no transforms: absolute coordinates
        stack = []
    return np.array(filled).reshape(-1, 4), clip


def rasterise(rects: np.ndarray, clip: tuple[float, ...], page_pt: list[float], px_per_mm: float):
    """White page with the rectangles in black (pixel-centre sampling), top row = page top.

    Callers use scales that put no cell edge on a pixel centre, so rounding the
    printed coordinates cannot open seams.
    """
    scale = px_per_mm / PT_PER_MM
    width, height = int(page_pt[2] * scale), int(page_pt[3] * scale)
    image = np.full((height, width), 255, dtype=np.uint8)
    cx0, cy0, cw, ch = clip
    for x, y, w, h in rects:
        x0, x1 = max(x, cx0), min(x + w, cx0 + cw)
        y0, y1 = max(y, cy0), min(y + h, cy0 + ch)
        if x1 <= x0 or y1 <= y0:
            continue
        c0, c1 = round(x0 * scale), round(x1 * scale)
        r0, r1 = height - round(y1 * scale), height - round(y0 * scale)
        image[r0:r1, c0:c1] = 0
    return image


@pytest.mark.parametrize(
    ("page", "custom", "size_mm"),
    [
        ("A4", None, (210.0, 297.0)),
        ("A3", None, (297.0, 420.0)),
        ("A0", None, (1189.0, 841.0)),  # landscape needs fewer sheets
        ("custom", (1600.0, 3100.0), (3100.0, 1600.0)),
    ],
)
def test_page_boxes_have_the_physical_size(page: str, custom, size_mm) -> None:
    data, tiles = carpet_pdf_bytes(default_carpet(), page, custom)
    pages = pdf_pages(data)
    assert len(pages) == len(tiles)
    for box, _ in pages:
        assert box[:2] == [0.0, 0.0]
        assert box[2] / PT_PER_MM == pytest.approx(size_mm[0], abs=1e-3)
        assert box[3] / PT_PER_MM == pytest.approx(size_mm[1], abs=1e-3)


def test_sheet_counts() -> None:
    carpet = default_carpet()
    assert len(plan_tiles(carpet, "A4")) == 6 * 17  # portrait, 186 x 273 mm content
    assert len(plan_tiles(carpet, "A3")) == 4 * 12
    assert len(plan_tiles(carpet, "A0")) == 6
    # A plotter roll the carpet fits on: one sheet; exactly the carpet: no margin.
    assert len(plan_tiles(carpet, "custom", (1600, 3100))) == 1
    exact = plan_tiles(carpet, "custom", (3000, 1500))
    assert len(exact) == 1 and exact[0].margin_mm == 0.0


def test_tiles_cover_the_carpet_with_overlap() -> None:
    carpet = default_carpet()
    tiles = plan_tiles(carpet, "A4")
    rows, cols = tiles[0].rows, tiles[0].cols
    grid = {(t.row, t.col): t for t in tiles}
    assert len(grid) == rows * cols
    assert min(t.x_min for t in tiles) == 0.0 and max(t.x_max for t in tiles) == 1.5
    assert min(t.y_min for t in tiles) == -1.5 and max(t.y_max for t in tiles) == 1.5
    for (row, col), tile in grid.items():
        width_mm = (tile.y_max - tile.y_min) * 1000
        height_mm = (tile.x_max - tile.x_min) * 1000
        assert width_mm <= tile.page_mm[0] - 2 * tile.margin_mm + 1e-9
        assert height_mm <= tile.page_mm[1] - 2 * tile.margin_mm + 1e-9
        if col + 1 < cols:
            right = grid[(row, col + 1)]
            assert (tile.y_min - right.y_max) * -1000 == pytest.approx(OVERLAP_MM)
        if row + 1 < rows:
            up = grid[(row + 1, col)]
            assert (tile.x_max - up.x_min) * 1000 == pytest.approx(OVERLAP_MM)


def test_pdf_rectangles_are_the_markers_at_1_to_1_scale() -> None:
    carpet = default_carpet()
    data, tiles = carpet_pdf_bytes(carpet, "A3")
    total_area = 0.0
    for (_, content), tile in zip(pdf_pages(data), tiles, strict=True):
        rects, clip = filled_rectangles(content)
        expected = tile_rectangles_pt(carpet, tile)
        assert rects.shape == expected.shape
        np.testing.assert_allclose(rects, expected, rtol=1e-6, atol=1e-4)  # 7 digits
        # Clip = the tile's carpet region, at its margin.
        assert clip is not None
        margin_pt = tile.margin_mm * PT_PER_MM
        assert clip[:2] == pytest.approx((margin_pt, margin_pt), abs=1e-4)
        assert clip[2] == pytest.approx((tile.y_max - tile.y_min) * 1000 * PT_PER_MM, abs=1e-4)
        # Independent check of the scale: a rectangle's size in mm equals the cell size.
        total_area += (rects[:, 2] * rects[:, 3]).sum() / PT_PER_MM**2
    black = marker_rectangles(carpet)
    black_mm2 = ((black[:, 1] - black[:, 0]) * (black[:, 3] - black[:, 2])).sum() * 1e6
    # Tiles overlap, so the printed black area is at least the carpet's.
    assert total_area >= black_mm2 * (1 - 1e-9)


def test_pdf_pages_decode_to_the_layout_ids() -> None:
    # Each sheet alone: every marker wholly on it decodes, at its place.
    carpet = default_carpet()
    data, tiles = carpet_pdf_bytes(carpet, "A3")
    px_per_mm = 2.0137
    assembled = np.full((1500, 3000), 255, dtype=np.uint8)  # the carpet at 1 px/mm
    seen = set()
    for (box, content), tile in zip(pdf_pages(data), tiles, strict=True):
        rects, clip = filled_rectangles(content)
        image = rasterise(rects, clip, box, px_per_mm)
        detected = detect_markers(image, carpet)
        page_x_mm = (detected.centres[:, 0] + 0.5) / px_per_mm
        page_y_mm = image.shape[0] / px_per_mm - (detected.centres[:, 1] + 0.5) / px_per_mm
        y = tile.y_max - (page_x_mm - tile.origin_mm[0]) / 1000
        x = tile.x_min + (page_y_mm - tile.origin_mm[1]) / 1000
        whole = {
            m.id
            for m in carpet.markers
            if tile.x_min <= m.x - m.size / 2
            and m.x + m.size / 2 <= tile.x_max
            and tile.y_min <= m.y - m.size / 2
            and m.y + m.size / 2 <= tile.y_max
        }
        assert whole <= set(detected.ids.tolist())
        keep = np.isin(detected.ids, list(whole))  # a cut marker may still decode
        truth = carpet.positions[carpet.index_of(detected.ids[keep])]
        np.testing.assert_allclose(np.column_stack([x, y])[keep], truth, atol=0.002)
        seen |= whole
        # Lay the sheet on the carpet (trimmed to its region), as the user does.
        for px, py, w, h in rects:
            x0 = tile.x_min + (py / PT_PER_MM - tile.origin_mm[1]) / 1000
            x1 = x0 + h / PT_PER_MM / 1000
            y1 = tile.y_max - (px / PT_PER_MM - tile.origin_mm[0]) / 1000
            y0 = y1 - w / PT_PER_MM / 1000
            x0, x1 = max(x0, tile.x_min), min(x1, tile.x_max)
            y0, y1 = max(y0, tile.y_min), min(y1, tile.y_max)
            if x1 > x0 and y1 > y0:
                r0, r1 = round((1.5 - x1) * 1000 + 0.37), round((1.5 - x0) * 1000 + 0.37)
                c0, c1 = round((1.5 - y1) * 1000 + 0.37), round((1.5 - y0) * 1000 + 0.37)
                assembled[r0:r1, c0:c1] = 0
    assert len(seen) > 50  # many markers lie wholly on one A3 sheet
    # The assembled sheets: every marker decodes, at its place.
    detected = detect_markers(assembled, carpet)
    assert sorted(detected.ids.tolist()) == list(range(120))
    x = 1.5 - (detected.centres[:, 1] + 0.5 - 0.37) / 1000
    y = 1.5 - (detected.centres[:, 0] + 0.5 - 0.37) / 1000
    truth = carpet.positions[carpet.index_of(detected.ids)]
    np.testing.assert_allclose(np.column_stack([x, y]), truth, atol=0.001)


def test_single_plotter_sheet_decodes_every_marker() -> None:
    carpet = default_carpet()
    data, tiles = carpet_pdf_bytes(carpet, "custom", (1600, 3100))
    ((box, content),) = pdf_pages(data)
    rects, clip = filled_rectangles(content)
    detected = detect_markers(rasterise(rects, clip, box, 1.0137), carpet)
    assert sorted(detected.ids.tolist()) == list(range(120))


def test_ids_are_printed_beside_the_markers() -> None:
    carpet = default_carpet()
    data, _ = carpet_pdf_bytes(carpet, "custom", (1600, 3100))
    ((_, content),) = pdf_pages(data)
    printed = re.findall(r"\((\d+)\) Tj", content)
    assert sorted(int(i) for i in printed) == list(range(120))


def test_office_pages_carry_tile_coordinates_and_marks() -> None:
    data, tiles = carpet_pdf_bytes(default_carpet(), "A4")
    pages = pdf_pages(data)
    content = pages[20][1]
    tile = tiles[20]
    assert f"tile row {tile.row + 1}/{tile.rows}, column {tile.col + 1}/{tile.cols}" in content
    assert f"x {tile.x_min:.3f} .. {tile.x_max:.3f} m" in content
    assert "100 mm" in content
    lines = re.findall(r"([\d.]+) ([\d.]+) m ([\d.]+) ([\d.]+) l S", content)
    assert len(lines) >= 8  # crop marks at the four content corners
    # Margin texts on one line never run into each other.
    texts = []
    size = 12.0
    pattern = r"/F1 ([\d.]+) Tf|1 0 0 1 ([\d.]+) ([\d.]+) Tm \((.*?)\) Tj"
    for match in re.finditer(pattern, content):
        if match.group(1):
            size = float(match.group(1))
        else:
            texts.append((size, match.group(2), match.group(3), match.group(4)))
    by_line: dict[str, list[tuple[float, float]]] = {}
    for size, x, y, text in texts:
        if float(y) < tile.margin_mm * PT_PER_MM or float(y) > (297 - tile.margin_mm) * PT_PER_MM:
            width = stringWidth(text.replace("\\", ""), "Helvetica", float(size))
            by_line.setdefault(y, []).append((float(x), float(x) + width))
    assert len(by_line) == 2
    for spans in by_line.values():
        spans.sort()
        assert all(a[1] < b[0] for a, b in zip(spans, spans[1:], strict=False))
        assert spans[-1][1] <= 210 * PT_PER_MM


def test_raster_has_exact_area_coverage() -> None:
    carpet = Carpet("DICT_5X5_250", (0.4, 0.3), (Marker(5, 0.15, 0.033, 0.0713),))
    texel = 0.0017
    image = rasterize_carpet(carpet, texel)
    black = marker_rectangles(carpet)
    area = ((black[:, 1] - black[:, 0]) * (black[:, 3] - black[:, 2])).sum()
    assert (1.0 - image.astype(float)).sum() * texel**2 == pytest.approx(area, rel=1e-5)
    assert image.shape == (round(0.3 / texel + 0.5), round(0.4 / texel + 0.5))


def test_preview_decodes_every_marker_at_its_place() -> None:
    carpet = default_carpet()
    texel, margin = 0.002, 0.03
    image = preview_image(carpet, texel, margin)
    detected = detect_markers(image, carpet)
    assert sorted(detected.ids.tolist()) == list(range(120))
    y = carpet.width / 2 + margin - (detected.centres[:, 0] + 0.5) * texel
    x = carpet.depth + margin - (detected.centres[:, 1] + 0.5) * texel
    truth = carpet.positions[carpet.index_of(detected.ids)]
    np.testing.assert_allclose(np.column_stack([x, y]), truth, atol=texel / 2)


def _longest_dark_run(row: np.ndarray) -> int:
    dark = np.r_[False, row < 100, False].astype(int)
    edges = np.flatnonzero(np.diff(dark))
    return int((edges[1::2] - edges[::2]).max()) if len(edges) else 0


@pytest.mark.parametrize("size", [(3.0, 1.5), (1.0, 0.5)])
def test_preview_ids_start_and_scale_bar_read_at_a_glance(size: tuple[float, float]) -> None:
    texel, margin = 0.002, 0.03
    if size == (3.0, 1.5):
        carpet = default_carpet()
    else:
        carpet = Carpet(
            "DICT_5X5_250", size, (Marker(9, 0.25, 0.0, 0.1), Marker(3, 0.25, 0.3, 0.1))
        )
    image = preview_image(carpet, texel, margin)
    raster = rasterize_carpet(carpet, texel, margin=margin)
    rows = raster.shape[0]
    assert image.shape[1] == raster.shape[1] and image.shape[0] > rows  # a footer below
    # every id drawn, digits at least 14 px tall, in ink under its own marker
    labels = preview_id_labels(carpet, texel)
    assert sorted(int(t) for t, *_ in labels) == sorted(carpet.ids.tolist())
    x_top, y_left = carpet.depth + margin, carpet.width / 2 + margin
    for text, y, top, height in labels:
        assert height >= 14, (text, height)
        col, row = round((y_left - y) / texel), round((x_top - top) / texel)
        box = image[row : row + round(height) + 2, col - 4 : col + 5]
        assert (box < 128).any(), f"id {text} not drawn"
        assert raster[row : row + round(height) + 2, col - 4 : col + 5].min() == 1.0  # on white
    # the scale bar: a dark line in the footer, a 1-2-5 length
    footer = image[rows:]
    runs = [_longest_dark_run(r) for r in footer]
    bar_px = max(runs)
    bar_m = 1.0 if carpet.width >= 3 else 0.2
    assert abs(bar_px - bar_m / texel) <= 2, bar_px
    # the start text beside the arrow at y = 0, in the footer
    start_col = round(y_left / texel)
    assert (footer[:, start_col + 5 : start_col + 200] < 128).any()
    assert (footer[:, start_col - 1 : start_col + 2] < 128).any()  # the arrow


def test_cli_writes_layout_pdf_and_preview(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["carpet", "--out", str(out), "--page", "A0"]) == 0
    assert load_carpet(out / "carpet.yaml") == default_carpet()
    assert len(pdf_pages((out / "carpet.pdf").read_bytes())) == 6
    preview = cv2.imread(str(out / "carpet_preview.png"), cv2.IMREAD_GRAYSCALE)
    assert len(detect_markers(preview, default_carpet())) == 120
    assert "6 sheet(s) of 1189 x 841 mm" in capsys.readouterr().out


def test_cli_custom_layout_and_page_size(tmp_path: Path) -> None:
    layout = tmp_path / "mine.yaml"
    layout.write_text(
        "format: ipm-calibration-carpet\nversion: 1\ndictionary: DICT_5X5_250\n"
        "size: [1.0, 0.5]\nmarkers:\n  - {id: 9, x: 0.25, y: 0.0, size: 0.1}\n"
    )
    out = tmp_path / "o"
    assert (
        main(["carpet", "--out", str(out), "--layout", str(layout), "--page-size", "600,1100"]) == 0
    )
    assert load_carpet(out / "carpet.yaml").ids.tolist() == [9]
    pages = pdf_pages((out / "carpet.pdf").read_bytes())
    assert len(pages) == 1
    assert pages[0][0][2] / PT_PER_MM == pytest.approx(1100.0, abs=1e-3)


def test_cli_errors(tmp_path: Path, capsys) -> None:
    assert main(["carpet", "--out", str(tmp_path), "--page", "A4", "--page-size", "1,2"]) == 2
    assert "--page-size is only for --page custom" in capsys.readouterr().err
    assert main(["carpet", "--out", str(tmp_path), "--page-size", "abc"]) == 2
    assert "expected W_MM,H_MM" in capsys.readouterr().err
    assert main(["carpet", "--out", str(tmp_path), "--page", "custom"]) == 2
    assert "needs a page size" in capsys.readouterr().err
    assert main(["carpet", "--out", str(tmp_path), "--layout", str(tmp_path / "no.yaml")]) == 2
    assert "no.yaml: cannot read" in capsys.readouterr().err
    with pytest.raises(CarpetError, match="too small"):
        plan_tiles(default_carpet(), "custom", (20, 20))
