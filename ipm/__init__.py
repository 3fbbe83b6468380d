"""Inverse perspective mapping: camera models, pixel <-> ground, the runtime mapper."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ipm.camera import CameraModel
    from ipm.exceptions import (
        CameraModelError,
        IpmError,
        IpmInputError,
        RayMissesGroundError,
        UndistortionError,
    )
    from ipm.ground import (
        ground_point_jacobian,
        ground_to_pixels,
        pixel_to_ground,
        pixels_to_ground,
        rays_to_ground,
    )
    from ipm.runtime import GroundMapper

__all__ = [
    "CameraModel",
    "CameraModelError",
    "GroundMapper",
    "IpmError",
    "IpmInputError",
    "RayMissesGroundError",
    "UndistortionError",
    "ground_point_jacobian",
    "ground_to_pixels",
    "pixel_to_ground",
    "pixels_to_ground",
    "rays_to_ground",
]


#: Each re-export's module: imported on first use, so that importing the package (or the
#: ``ipmcal`` command line) does not pull in Pinocchio, OpenCV, SciPy and matplotlib.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "ipm.camera": ("CameraModel",),
    "ipm.exceptions": (
        "CameraModelError",
        "IpmError",
        "IpmInputError",
        "RayMissesGroundError",
        "UndistortionError",
    ),
    "ipm.ground": (
        "ground_point_jacobian",
        "ground_to_pixels",
        "pixel_to_ground",
        "pixels_to_ground",
        "rays_to_ground",
    ),
    "ipm.runtime": ("GroundMapper",),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})
