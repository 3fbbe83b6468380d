"""Printable carpet: a 1:1 vector PDF tiled over pages, and a raster (PNG preview, textures).

Page layout: the carpet is seen from above with the robot at the bottom edge:
page up = carpet +x, page right = carpet -y. Office pages (A4, A3) tile the
carpet with ``overlap`` between neighbours; each page carries crop marks at
its content corners, ticks where the neighbouring tiles' edges fall, a 100 mm
scale bar and its tile coordinates (row / column and carpet extent in metres).
Large pages (A0, custom) use as few sheets as fit, one when the carpet fits.

The PDF and every raster draw the same geometry: ``marker_rectangles`` (black
cells) and ``label_items`` (ids beside the markers).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from reportlab.pdfbase.pdfmetrics import stringWidth
from reportlab.pdfgen import canvas as pdf_canvas

from calibrate.exceptions import CarpetError
from calibrate.targets.carpet.layout import Carpet, marker_rectangles
from robot_description.plumbing.files import atomic_write_bytes

PT_PER_MM = 72.0 / 25.4
PAGE_SIZES_MM: dict[str, tuple[float, float]] = {
    "A4": (210.0, 297.0),
    "A3": (297.0, 420.0),
    "A0": (841.0, 1189.0),
}
OFFICE_PAGES = ("A4", "A3")
MARGIN_MM = 12.0
OVERLAP_MM = 10.0
LABEL_GREY = 0.45


@dataclass(frozen=True)
class Tile:
    """One printed sheet: its place in the tiling and the carpet region it shows.

    ``x_min .. x_max`` and ``y_min .. y_max`` are carpet-frame metres;
    ``page_mm`` the sheet (width, height) [mm]; ``origin_mm`` the page position
    [mm] of the region's corner (x_min, y_max) (bottom-left on the page).
    """

    row: int
    col: int
    rows: int
    cols: int
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    page_mm: tuple[float, float]
    origin_mm: tuple[float, float]
    margin_mm: float

    def to_page_mm(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Page coordinates [mm] (from the bottom-left corner) of carpet points (x, y) [m]."""
        page_x = self.origin_mm[0] + (self.y_max - np.asarray(y)) * 1000.0
        page_y = self.origin_mm[1] + (np.asarray(x) - self.x_min) * 1000.0
        return page_x, page_y

    @property
    def label(self) -> str:
        """Tile coordinates as printed in the margin."""
        return (
            f"tile row {self.row + 1}/{self.rows}, column {self.col + 1}/{self.cols}: "
            f"x {self.x_min:.3f} .. {self.x_max:.3f} m, y {self.y_max:+.3f} .. {self.y_min:+.3f} m"
        )


def page_size_mm(page: str, custom_mm: tuple[float, float] | None = None) -> tuple[float, float]:
    """Physical (width, height) [mm] of ``page`` (A4, A3, A0 or custom with ``custom_mm``)."""
    if page == "custom":
        if custom_mm is None:
            raise CarpetError("page 'custom' needs a page size W_MM,H_MM (--page-size)")
        width, height = (float(v) for v in custom_mm)
        if not (math.isfinite(width) and math.isfinite(height) and width > 0 and height > 0):
            raise CarpetError(f"page size must be two positive lengths [mm], got {custom_mm}")
        return width, height
    if page not in PAGE_SIZES_MM:
        valid = ", ".join([*PAGE_SIZES_MM, "custom"])
        raise CarpetError(f"unknown page '{page}'; valid pages: {valid}")
    return PAGE_SIZES_MM[page]


def _spans(length_mm: float, content_mm: float, overlap_mm: float) -> list[tuple[float, float]]:
    """Intervals [start, end] (mm) covering 0..length with pieces of ``content_mm``."""
    if length_mm <= content_mm + 1e-9:
        return [(0.0, length_mm)]
    step = content_mm - overlap_mm
    count = math.ceil((length_mm - overlap_mm) / step - 1e-9)
    return [(i * step, min(i * step + content_mm, length_mm)) for i in range(count)]


def plan_tiles(
    carpet: Carpet,
    page: str = "A4",
    custom_mm: tuple[float, float] | None = None,
    *,
    margin_mm: float = MARGIN_MM,
    overlap_mm: float = OVERLAP_MM,
) -> list[Tile]:
    """The sheets that print ``carpet`` at 1:1 on ``page``, row 0 nearest the robot.

    The page orientation with fewer sheets wins. On A0 / custom pages a carpet
    that fits the sheet but not inside the margins is printed on one sheet with
    the margin shrunk to what is left.
    """
    base = page_size_mm(page, custom_mm)
    carpet_w_mm = carpet.width * 1000.0  # along page x
    carpet_h_mm = carpet.depth * 1000.0  # along page y
    best: tuple[int, tuple[float, float], float] | None = None
    for width, height in (base, (base[1], base[0])):
        margin = margin_mm
        if (
            page not in OFFICE_PAGES
            and carpet_w_mm <= width + 1e-9
            and carpet_h_mm <= height + 1e-9
        ):
            margin = min(margin_mm, (width - carpet_w_mm) / 2, (height - carpet_h_mm) / 2)
        content_w, content_h = width - 2 * margin, height - 2 * margin
        if content_w <= overlap_mm or content_h <= overlap_mm:
            continue
        count = len(_spans(carpet_w_mm, content_w, overlap_mm)) * len(
            _spans(carpet_h_mm, content_h, overlap_mm)
        )
        if best is None or count < best[0]:
            best = (count, (width, height), margin)
    if best is None:
        raise CarpetError(
            f"page {base[0]:g} x {base[1]:g} mm is too small for {margin_mm:g} mm margins "
            f"and {overlap_mm:g} mm overlap"
        )
    _, (width, height), margin = best
    col_spans = _spans(carpet_w_mm, width - 2 * margin, overlap_mm)
    row_spans = _spans(carpet_h_mm, height - 2 * margin, overlap_mm)
    tiles = []
    for row, (x0, x1) in enumerate(row_spans):
        for col, (c0, c1) in enumerate(col_spans):
            tiles.append(
                Tile(
                    row=row,
                    col=col,
                    rows=len(row_spans),
                    cols=len(col_spans),
                    x_min=x0 / 1000.0,
                    x_max=x1 / 1000.0,
                    y_min=carpet.width / 2 - c1 / 1000.0,
                    y_max=carpet.width / 2 - c0 / 1000.0,
                    page_mm=(width, height),
                    origin_mm=(margin, margin),
                    margin_mm=margin,
                )
            )
    return tiles


@dataclass(frozen=True)
class LabelItem:
    """A text on the carpet: baseline centre (x, y) [m], digit ``height`` [m].

    ``top`` [m] is the x the text must stay below (clear of the marker's quiet zone).
    """

    text: str
    x: float
    y: float
    height: float
    top: float


def label_items(carpet: Carpet) -> list[LabelItem]:
    """Marker ids (below each marker, beyond its quiet zone) and the start-point note."""
    items = []
    cells = carpet.bits + 2
    for m in carpet.markers:
        module = m.size / cells
        height = min(max(0.6 * module, 0.003), 0.008)
        top = m.x - m.size / 2 - 1.5 * module
        items.append(LabelItem(f"{m.id}", top - height, m.y, height, top))
    items.append(LabelItem("start: feet centre, x forward", 0.012, 0.0, 0.004, 0.016))
    return items


def _clip(rects: np.ndarray, tile: Tile) -> np.ndarray:
    """Rectangles (x_min, x_max, y_min, y_max) cut to the tile's carpet region."""
    cut = np.column_stack(
        [
            np.maximum(rects[:, 0], tile.x_min),
            np.minimum(rects[:, 1], tile.x_max),
            np.maximum(rects[:, 2], tile.y_min),
            np.minimum(rects[:, 3], tile.y_max),
        ]
    )
    keep = (cut[:, 1] > cut[:, 0] + 1e-12) & (cut[:, 3] > cut[:, 2] + 1e-12)
    return cut[keep]


def tile_rectangles_pt(carpet: Carpet, tile: Tile) -> np.ndarray:
    """(K, 4) marker rectangles on the tile's page as (x, y, w, h) [pt], PDF ``re`` operands."""
    cut = _clip(marker_rectangles(carpet), tile)
    left, bottom = tile.to_page_mm(cut[:, 0], cut[:, 3])
    right, top = tile.to_page_mm(cut[:, 1], cut[:, 2])
    return np.column_stack([left, bottom, right - left, top - bottom]) * PT_PER_MM


def _draw_tile(pdf: pdf_canvas.Canvas, carpet: Carpet, tile: Tile) -> None:
    """Draw one sheet: the carpet's edges, its content (cells, labels, the origin mark),
    and where the margin has room, the crop marks, the overlap ticks and the captions."""
    _draw_carpet_edges(pdf, carpet, tile)
    _draw_content(pdf, carpet, tile)
    if tile.margin_mm < 6.0:
        return  # no room for marks (a single plotter sheet)
    _draw_crop_marks(pdf, tile)
    _draw_overlap_ticks(pdf, tile)
    _draw_captions(pdf, carpet, tile)


def _content_mm(tile: Tile) -> tuple[float, float]:
    """(width, height) [mm] of the tile's share of the carpet on the page."""
    return (tile.y_max - tile.y_min) * 1000.0, (tile.x_max - tile.x_min) * 1000.0


def _draw_carpet_edges(pdf: pdf_canvas.Canvas, carpet: Carpet, tile: Tile) -> None:
    """The carpet's outline where the tile reaches the carpet's edge."""
    mm = PT_PER_MM
    ox, oy = tile.origin_mm
    content_w, content_h = _content_mm(tile)
    pdf.setStrokeGray(0.6)
    pdf.setLineWidth(0.3)
    eps = 1e-9
    if tile.x_min <= eps:
        pdf.line(ox * mm, oy * mm, (ox + content_w) * mm, oy * mm)
    if tile.x_max >= carpet.depth - eps:
        pdf.line(ox * mm, (oy + content_h) * mm, (ox + content_w) * mm, (oy + content_h) * mm)
    if tile.y_max >= carpet.width / 2 - eps:
        pdf.line(ox * mm, oy * mm, ox * mm, (oy + content_h) * mm)
    if tile.y_min <= -carpet.width / 2 + eps:
        pdf.line((ox + content_w) * mm, oy * mm, (ox + content_w) * mm, (oy + content_h) * mm)


def _draw_content(pdf: pdf_canvas.Canvas, carpet: Carpet, tile: Tile) -> None:
    """The marker cells, the id labels and the origin mark, clipped to the tile's content
    (the graphics state is restored after)."""
    mm = PT_PER_MM
    ox, oy = tile.origin_mm
    content_w, content_h = _content_mm(tile)
    pdf.saveState()
    path = pdf.beginPath()
    path.rect(ox * mm, oy * mm, content_w * mm, content_h * mm)
    pdf.clipPath(path, stroke=0, fill=0)
    pdf.setFillGray(0)
    # One filled path for all cells: adjacent cells of one fill show no seams.
    cells = pdf.beginPath()
    for x, y, w, h in tile_rectangles_pt(carpet, tile):
        cells.rect(x, y, w, h)
    pdf.drawPath(cells, stroke=0, fill=1)
    pdf.setFillGray(LABEL_GREY)
    for item in label_items(carpet):
        if not (tile.x_min - 0.02 <= item.x <= tile.x_max + 0.02):
            continue
        if not (tile.y_min - 0.1 <= item.y <= tile.y_max + 0.1):
            continue
        px, py = tile.to_page_mm(item.x, item.y)
        # Helvetica cap height is about 0.72 of the font size.
        pdf.setFont("Helvetica", item.height * 1000.0 / 0.72 * mm)
        pdf.drawCentredString(float(px) * mm, float(py) * mm, item.text)
    if tile.x_min <= 1e-9 and tile.y_min <= 0.0 <= tile.y_max:
        sx, sy = tile.to_page_mm(0.0, 0.0)
        pdf.setStrokeGray(0)
        pdf.setLineWidth(0.5)
        pdf.line((sx - 5) * mm, sy * mm, (sx + 5) * mm, sy * mm)
        pdf.line(sx * mm, sy * mm, sx * mm, (sy + 8) * mm)
    pdf.restoreState()


#: Gap between the content's corner and its crop marks [mm].
CROP_GAP_MM = 1.5


def _draw_crop_marks(pdf: pdf_canvas.Canvas, tile: Tile) -> None:
    """Crop marks at the content's four corners, pointing away from it."""
    mm = PT_PER_MM
    ox, oy = tile.origin_mm
    content_w, content_h = _content_mm(tile)
    pdf.setStrokeGray(0)
    pdf.setLineWidth(0.25)
    gap, length = CROP_GAP_MM, min(8.0, tile.margin_mm - 2.0)
    for cx in (ox, ox + content_w):
        for cy in (oy, oy + content_h):
            sign_x = -1 if cx == ox else 1
            sign_y = -1 if cy == oy else 1
            pdf.line(
                (cx + sign_x * gap) * mm, cy * mm, (cx + sign_x * (gap + length)) * mm, cy * mm
            )
            pdf.line(
                cx * mm, (cy + sign_y * gap) * mm, cx * mm, (cy + sign_y * (gap + length)) * mm
            )


def _draw_overlap_ticks(pdf: pdf_canvas.Canvas, tile: Tile) -> None:
    """Ticks in the margin where the neighbours' content edges lie (the overlap), for
    alignment."""
    mm = PT_PER_MM
    ox, oy = tile.origin_mm
    content_w, content_h = _content_mm(tile)
    gap = CROP_GAP_MM
    pdf.setStrokeGray(0.3)
    tick = min(4.0, tile.margin_mm - 2.0)
    x_ticks = []
    if tile.col + 1 < tile.cols:
        x_ticks.append(ox + content_w - OVERLAP_MM)
    if tile.col > 0:
        x_ticks.append(ox + OVERLAP_MM)
    for x_tick in x_ticks:
        for y_edge, sign in ((oy, -1), (oy + content_h, 1)):
            y0, y1 = y_edge + sign * gap, y_edge + sign * (gap + tick)
            pdf.line(x_tick * mm, y0 * mm, x_tick * mm, y1 * mm)
    y_ticks = []
    if tile.row + 1 < tile.rows:
        y_ticks.append(oy + content_h - OVERLAP_MM)
    if tile.row > 0:
        y_ticks.append(oy + OVERLAP_MM)
    for y_tick in y_ticks:
        for x_edge, sign in ((ox, -1), (ox + content_w, 1)):
            x0, x1 = x_edge + sign * gap, x_edge + sign * (gap + tick)
            pdf.line(x0 * mm, y_tick * mm, x1 * mm, y_tick * mm)


def _draw_captions(pdf: pdf_canvas.Canvas, carpet: Carpet, tile: Tile) -> None:
    """The sheet's label and print note at the top, a scale bar and the trimming note at
    the bottom."""
    mm = PT_PER_MM
    width, height = tile.page_mm
    ox, _ = tile.origin_mm
    content_w, _ = _content_mm(tile)
    pdf.setFillGray(0)
    font = min(7.0, tile.margin_mm * 0.45)
    _text_pair(
        pdf,
        (ox, width - ox),
        height - tile.margin_mm * 0.65,
        tile.label,
        f"{carpet.dictionary}, {len(carpet.markers)} markers; print at 100 % (no scaling)",
        font,
    )
    bar = 100.0 if content_w >= 170.0 else 50.0
    bar_y = tile.margin_mm * 0.45
    pdf.setLineWidth(0.6)
    pdf.line(ox * mm, bar_y * mm, (ox + bar) * mm, bar_y * mm)
    pdf.line(ox * mm, (bar_y - 1) * mm, ox * mm, (bar_y + 1) * mm)
    pdf.line((ox + bar) * mm, (bar_y - 1) * mm, (ox + bar) * mm, (bar_y + 1) * mm)
    _text_pair(
        pdf,
        (ox + bar + 2.0, width - ox),
        bar_y - 1,
        f"{bar:g} mm: check the print scale",
        f"trim at the crop marks; ticks: end of the {OVERLAP_MM:g} mm overlap",
        font,
    )


def _text_pair(
    pdf: pdf_canvas.Canvas,
    span_mm: tuple[float, float],
    y_mm: float,
    left: str,
    right: str,
    font: float,
) -> None:
    """``left`` from span start, ``right`` ending at span end; smaller font if they would meet."""
    gap_pt = 3.0 * PT_PER_MM
    available = (span_mm[1] - span_mm[0]) * PT_PER_MM
    width = stringWidth(left, "Helvetica", font) + stringWidth(right, "Helvetica", font)
    if width + gap_pt > available:
        font *= max(available - gap_pt, 1.0) / width
    pdf.setFont("Helvetica", font)
    pdf.drawString(span_mm[0] * PT_PER_MM, y_mm * PT_PER_MM, left)
    pdf.drawRightString(span_mm[1] * PT_PER_MM, y_mm * PT_PER_MM, right)


def carpet_pdf_bytes(
    carpet: Carpet, page: str = "A4", custom_mm: tuple[float, float] | None = None
) -> tuple[bytes, list[Tile]]:
    """The uncompressed 1:1 PDF of ``carpet`` on ``page``, and its tiles (one per page)."""
    tiles = plan_tiles(carpet, page, custom_mm)
    buffer = io.BytesIO()
    pdf = pdf_canvas.Canvas(buffer, pageCompression=0, invariant=1)
    pdf.setTitle("ipmcal ArUco calibration carpet")
    for tile in tiles:
        pdf.setPageSize((tile.page_mm[0] * PT_PER_MM, tile.page_mm[1] * PT_PER_MM))
        _draw_tile(pdf, carpet, tile)
        pdf.showPage()
    pdf.save()
    return buffer.getvalue(), tiles


def write_carpet_pdf(
    carpet: Carpet, path: str | Path, page: str = "A4", custom_mm: tuple[float, float] | None = None
) -> list[Tile]:
    """Write the 1:1 PDF of ``carpet`` atomically; return its tiles (one per page)."""
    data, tiles = carpet_pdf_bytes(carpet, page, custom_mm)
    atomic_write_bytes(path, data)
    return tiles


def _coverage(edges: np.ndarray, low: float, high: float) -> tuple[int, np.ndarray]:
    """First texel index and per-texel covered fraction of [low, high] on texel ``edges``."""
    first = max(int(np.searchsorted(edges, low, side="right")) - 1, 0)
    last = min(int(np.searchsorted(edges, high, side="left")), edges.size - 1)
    span = edges[first : last + 1]
    cover = np.clip(np.minimum(span[1:], high) - np.maximum(span[:-1], low), 0.0, None)
    return first, cover / (span[1:] - span[:-1])


def rasterize_carpet(carpet: Carpet, texel: float, *, margin: float = 0.0) -> np.ndarray:
    """(H, W) float32 carpet image (1 white, 0 black) with exact area coverage per texel.

    Row 0 is the far edge (x = depth + margin), column 0 the left edge
    (y = width / 2 + margin); texel (r, c) covers x in [x_top - (r+1) t, x_top - r t],
    y in [y_left - (c+1) t, y_left - c t], t = ``texel`` [m]. ``margin`` [m]
    extends the image beyond the carpet (white, like the carpet).
    """
    if not (math.isfinite(texel) and texel > 0):
        raise CarpetError(f"texel size must be positive [m], got {texel!r}")
    x_top = carpet.depth + margin
    y_left = carpet.width / 2 + margin
    rows = int(math.ceil((carpet.depth + 2 * margin) / texel - 1e-9))
    cols = int(math.ceil((carpet.width + 2 * margin) / texel - 1e-9))
    # Texel edges in "distance from the top-left corner" [m], increasing.
    row_edges = np.arange(rows + 1) * texel
    col_edges = np.arange(cols + 1) * texel
    image = np.ones((rows, cols), dtype=np.float64)
    for x_min, x_max, y_min, y_max in marker_rectangles(carpet):
        r0, rcov = _coverage(row_edges, x_top - x_max, x_top - x_min)
        c0, ccov = _coverage(col_edges, y_left - y_max, y_left - y_min)
        image[r0 : r0 + rcov.size, c0 : c0 + ccov.size] -= np.outer(rcov, ccov)
    return np.clip(image, 0.0, 1.0).astype(np.float32)


#: Preview ids: digit height [px] aimed at, and the least that still reads (else left out).
PREVIEW_ID_PX = 16
PREVIEW_ID_MIN_PX = 8
#: Preview footer text height [px] (the title, the start point, the scale bar).
PREVIEW_TEXT_PX = 15
PREVIEW_FONT = cv2.FONT_HERSHEY_SIMPLEX
PREVIEW_INK = 40  # dark grey: readable, not as heavy as the black cells


def _font_scale(height_px: float, text: str = "0123456789") -> float:
    """The Hershey font scale whose digits are ``height_px`` tall."""
    (_, h1), _ = cv2.getTextSize(text, PREVIEW_FONT, 1.0, 1)
    return height_px / h1


def _put_text(
    image: np.ndarray, text: str, x: float, top: float, height_px: float, *, centre: bool = False
) -> tuple[int, int]:
    """Draw ``text`` with its top at ``top`` [px], ``height_px`` tall; return its (w, h) [px]."""
    scale = _font_scale(height_px)
    thickness = 2 if height_px >= 13 else 1
    (w, h), _ = cv2.getTextSize(text, PREVIEW_FONT, scale, thickness)
    left = x - w / 2 if centre else x
    cv2.putText(
        image, text, (round(left), round(top + h)), PREVIEW_FONT, scale, PREVIEW_INK, thickness,
        cv2.LINE_AA,
    )  # fmt: skip
    return w, h


def preview_id_labels(carpet: Carpet, texel: float) -> list[tuple[str, float, float, float]]:
    """Each marker's id under it: (text, y [m] of the centre, x [m] of the top, height [px]).

    As tall as ``PREVIEW_ID_PX`` where it fits between half a module below
    the marker and half a module above the next marker below (the quiet zones
    the detector needs stay clear); ids with less room than
    ``PREVIEW_ID_MIN_PX`` are left out.
    """
    cells = carpet.bits + 2
    labels = []
    for m in carpet.markers:
        module = m.size / cells
        top = m.x - m.size / 2 - max(0.5 * module, 2 * texel)
        (w_px, _), _ = cv2.getTextSize(f"{m.id}", PREVIEW_FONT, _font_scale(PREVIEW_ID_PX), 2)
        half_w = w_px * texel / 2
        floor = -np.inf
        for other in carpet.markers:
            overlaps = abs(other.y - m.y) < other.size / 2 + half_w
            if other is not m and overlaps and other.x < m.x:
                floor = max(
                    floor, other.x + other.size / 2 + max(0.5 * other.size / cells, 2 * texel)
                )
        room_px = (top - max(floor, -carpet.depth)) / texel
        height = min(float(PREVIEW_ID_PX), room_px)
        if height >= PREVIEW_ID_MIN_PX:
            labels.append((f"{m.id}", m.y, top, height))
    return labels


def _nice_bar(length_m: float) -> float:
    """A 1-2-5 length [m] at most ``length_m``."""
    exponent = math.floor(math.log10(length_m))
    for step in (5.0, 2.0, 1.0):
        if step * 10.0**exponent <= length_m:
            return step * 10.0**exponent
    return 10.0**exponent


def preview_image(carpet: Carpet, texel: float = 0.002, margin: float = 0.03) -> np.ndarray:
    """(H, W) uint8 preview: the carpet at ``texel`` [m/px], ids, outline, start point, and
    below it a footer (what it is, where the robot starts, a scale bar).

    Pixel (r, c) of the carpet part covers the same area as in
    ``rasterize_carpet(carpet, texel, margin=margin)``; the footer adds rows below.
    """
    raster = (rasterize_carpet(carpet, texel, margin=margin) * 255.0 + 0.5).astype(np.uint8)
    rows, width = raster.shape
    text_px = min(float(PREVIEW_TEXT_PX), width / 60)  # narrow carpets: smaller footer text
    footer = round(5.5 * text_px)
    image = np.full((rows + footer, width), 255, np.uint8)
    image[:rows] = raster
    x_top = carpet.depth + margin
    y_left = carpet.width / 2 + margin

    def to_px(x: float, y: float) -> tuple[float, float]:
        return (y_left - y) / texel - 0.5, (x_top - x) / texel - 0.5

    tl = to_px(carpet.depth, carpet.width / 2)
    br = to_px(0.0, -carpet.width / 2)
    cv2.rectangle(
        image, (round(tl[0]), round(tl[1])), (round(br[0]), round(br[1])), 160, 1,
        lineType=cv2.LINE_AA,
    )  # fmt: skip
    for text, y, top, height in preview_id_labels(carpet, texel):
        cx, top_px = to_px(top, y)
        _put_text(image, text, cx, top_px, height, centre=True)

    # the start point: the feet centre at (0, 0), the robot facing +x (up)
    sx, sy = to_px(0.0, 0.0)
    arm = 0.01 / texel
    cv2.line(image, (round(sx - arm), round(sy)), (round(sx + arm), round(sy)), 0, 1, cv2.LINE_AA)
    cv2.line(image, (round(sx), round(sy)), (round(sx), round(sy - 1.6 * arm)), 0, 1, cv2.LINE_AA)
    line1 = rows + 0.6 * text_px
    cv2.arrowedLine(
        image, (round(sx), round(line1 + text_px)), (round(sx), round(sy + 2)), PREVIEW_INK, 2,
        cv2.LINE_AA, tipLength=0.3,
    )  # fmt: skip
    _put_text(
        image, "start: feet centre (x = 0, y = 0), robot facing up (+x)", sx + 0.8 * text_px,
        line1, text_px,
    )  # fmt: skip

    # a scale bar, bottom left, ticks every fifth of it
    bar = _nice_bar(min(1.0, carpet.width / 3))
    line2 = rows + 2.6 * text_px
    x0, x1 = round(tl[0]), round(tl[0] + bar / texel)
    y_bar = round(line2 + text_px)
    cv2.rectangle(image, (x0, y_bar - 1), (x1 - 1, y_bar), 0, -1)  # exactly bar / texel px
    for i in range(6):
        tick = round(x0 + i * (x1 - x0) / 5)
        cv2.line(image, (tick, y_bar - round(0.5 * text_px)), (tick, y_bar), 0, 1)
    label = f"{100 * bar:g} cm" if bar < 1 else f"{bar:g} m"
    _put_text(image, label, x1 + 0.6 * text_px, line2 + 0.2 * text_px, text_px)
    # what it is, bottom right
    what = (
        f"{carpet.width:g} m x {carpet.depth:g} m, {len(carpet.markers)} markers "
        f"({carpet.dictionary}), {1000 * texel:g} mm per pixel; y to the left"
    )
    scale = _font_scale(text_px)
    (w, _), _ = cv2.getTextSize(what, PREVIEW_FONT, scale, 2)
    if x1 + 8 * text_px + w < width:  # room for it beside the scale bar
        _put_text(image, what, width - w - 0.5 * text_px, line2 + 0.2 * text_px, text_px)
    return image


def write_preview_png(
    carpet: Carpet, path: str | Path, texel: float = 0.002, margin: float = 0.03
) -> None:
    """Write the PNG preview (``preview_image``) atomically."""
    ok, encoded = cv2.imencode(".png", preview_image(carpet, texel, margin))
    if not ok:
        raise CarpetError(f"{path}: cannot encode the PNG preview")
    atomic_write_bytes(path, encoded.tobytes())
