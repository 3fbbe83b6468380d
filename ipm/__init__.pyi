"""Inverse perspective mapping: camera models, pixel <-> ground, the runtime mapper."""

from ipm.camera import CameraModel
from ipm.camera_files import write_camera_info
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
from ipm.refined_intrinsics import read_refined_intrinsics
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
    "read_refined_intrinsics",
    "write_camera_info",
]
