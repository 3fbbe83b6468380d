"""``ipmcal carpet``: write the carpet layout, its printable 1:1 PDF and a PNG preview."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from calibrate.cli.options import add_json_argument, print_json
from calibrate.exceptions import CarpetError

HELP = "write carpet.yaml, a printable 1:1 carpet.pdf and carpet_preview.png"

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from calibrate.targets.carpet.pdf import PAGE_SIZES_MM

    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument(
        "--layout",
        type=Path,
        default=None,
        help="marker layout carpet.yaml (default: the paper's 3 m x 1.5 m, 120 markers)",
    )
    parser.add_argument(
        "--page",
        choices=[*PAGE_SIZES_MM, "custom"],
        default=None,
        help="sheet: A4 / A3 (tiled with crop marks), A0 or custom (fewest sheets); default A4",
    )
    parser.add_argument(
        "--page-size",
        default=None,
        metavar="W_MM,H_MM",
        help="sheet size in mm for --page custom (e.g. a plotter roll: 1600,3100)",
    )
    add_json_argument(parser, "the files written, the carpet and the sheets")


def _page_size(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        width, height = (float(p) for p in parts)
    except ValueError:
        raise CarpetError(
            f"--page-size: expected W_MM,H_MM (two numbers in mm), got {text!r}"
        ) from None
    return width, height


def run(args: argparse.Namespace) -> int:
    from calibrate.targets.carpet.layout import default_carpet, load_carpet, write_carpet
    from calibrate.targets.carpet.pdf import write_carpet_pdf, write_preview_png
    from robot_description.plumbing.files import refuse_inputs

    start = time.perf_counter()
    page = args.page
    custom = None
    if args.page_size is not None:
        if page not in (None, "custom"):
            raise CarpetError(f"--page-size is only for --page custom (got --page {page})")
        page, custom = "custom", _page_size(args.page_size)
    page = page or "A4"
    out: Path = args.out
    for name in ("carpet.yaml", "carpet.pdf", "carpet_preview.png"):
        refuse_inputs(out / name, [args.layout])
    carpet = load_carpet(args.layout) if args.layout is not None else default_carpet()
    log.info("carpet %s: %d markers, page %s", args.layout or "default", len(carpet.markers), page)
    write_carpet(carpet, out / "carpet.yaml")
    tiles = write_carpet_pdf(carpet, out / "carpet.pdf", page, custom)
    log.info("wrote %s: %d sheet(s)", out / "carpet.pdf", len(tiles))
    write_preview_png(carpet, out / "carpet_preview.png")
    log.info("wrote %s (%.1f s in all)", out / "carpet_preview.png", time.perf_counter() - start)
    sheet = tiles[0].page_mm
    if args.json:
        print_json(
            {
                "carpet_yaml": str(out / "carpet.yaml"),
                "pdf": str(out / "carpet.pdf"),
                "preview": str(out / "carpet_preview.png"),
                "width_m": float(carpet.width),
                "depth_m": float(carpet.depth),
                "markers": len(carpet.markers),
                "dictionary": carpet.dictionary,
                "marker_size_m": [float(carpet.sizes.min()), float(carpet.sizes.max())],
                "page": page,
                "sheet_mm": [float(sheet[0]), float(sheet[1])],
                "sheets": len(tiles),
                "rows": tiles[0].rows,
                "columns": tiles[0].cols,
            }
        )
        return 0
    print(
        f"carpet {carpet.width:g} m x {carpet.depth:g} m, {len(carpet.markers)} markers "
        f"({carpet.dictionary}), marker sizes {carpet.sizes.min() * 100:.1f}-"
        f"{carpet.sizes.max() * 100:.1f} cm"
    )
    print(
        f"{out / 'carpet.pdf'}: {len(tiles)} sheet(s) of {sheet[0]:g} x {sheet[1]:g} mm "
        f"({tiles[0].rows} rows x {tiles[0].cols} columns), print at 100 %"
    )
    print(f"{out / 'carpet.yaml'}, {out / 'carpet_preview.png'}")
    return 0
