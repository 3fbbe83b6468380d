"""The carpet target: ArUco markers at known positions, printed 1:1 (the paper's)."""

from calibrate.targets.carpet.detect import (
    DetectedMarkers,
    DetectionReport,
    detect_dataset,
    detect_markers,
)
from calibrate.targets.carpet.layout import (
    DEFAULT_DICTIONARY,
    Carpet,
    Marker,
    carpet_yaml,
    default_carpet,
    load_carpet,
    marker_corners,
    write_carpet,
)
from calibrate.targets.carpet.pdf import (
    carpet_pdf_bytes,
    page_size_mm,
    preview_image,
    write_carpet_pdf,
    write_preview_png,
)
from calibrate.targets.carpet.render import CarpetScene, render_frame
from calibrate.targets.carpet.simulator import simulate
from calibrate.targets.carpet.target import CARPET, CarpetTarget, demo_settings

__all__ = [
    "CARPET",
    "DEFAULT_DICTIONARY",
    "Carpet",
    "CarpetScene",
    "CarpetTarget",
    "DetectedMarkers",
    "DetectionReport",
    "Marker",
    "carpet_pdf_bytes",
    "carpet_yaml",
    "default_carpet",
    "demo_settings",
    "detect_dataset",
    "detect_markers",
    "load_carpet",
    "marker_corners",
    "page_size_mm",
    "preview_image",
    "render_frame",
    "simulate",
    "write_carpet",
    "write_carpet_pdf",
    "write_preview_png",
]
