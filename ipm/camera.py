"""The camera model: pinhole intrinsics with plumb_bob or equidistant (fisheye) distortion.

Pixel convention (OpenCV): the centre of the top-left pixel is (0, 0), u right, v down.
Normalized image coordinates are (x, y) = (X / Z, Y / Z) in the optical camera frame
(z forward, x right, y down).

The distortion models and their valid domain are described in ``ipm.distortion``, the
exact and fast undistortion in ``ipm.undistortion``, the camera files read by
``CameraModel.from_file`` in ``ipm.camera_files``.

The camera matrix has no skew: OpenCV's ``projectPoints`` ignores it, so a model with
skew would disagree with every OpenCV-based tool.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ipm.camera_files import read_camera_file
from ipm.camera_parameters import check_parameters, parameters_from_mapping
from ipm.distortion import PLUMB_BOB, DistortionKernel, distortion_kernel
from ipm.exceptions import IpmInputError, UndistortionError
from ipm.undistortion import Undistorter

_FIELD_NAMES = {"distortion_coefficients": "distortion"}


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics of the raw image: pinhole camera matrix plus lens distortion.

    Fields:
        width, height: image size [px].
        camera_matrix: (3, 3) ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` [px], no skew.
        distortion_model: ``'plumb_bob'`` or ``'equidistant'`` (aliases are normalized:
            ``radtan``, ``pinhole``, ``rational_polynomial`` -> plumb_bob,
            ``fisheye`` -> equidistant).
        distortion: (n,) coefficients in OpenCV order (plumb_bob: n in 0, 4, 5, 8;
            equidistant: n = 4).

    The arrays are stored as read-only float64 copies; the constructor validates
    everything and raises ``CameraModelError``.
    """

    width: int
    height: int
    camera_matrix: np.ndarray
    distortion_model: str = PLUMB_BOB
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))

    def __post_init__(self) -> None:
        checked = check_parameters(
            self.width,
            self.height,
            self.camera_matrix,
            self.distortion_model,
            self.distortion,
            lambda key: f"CameraModel.{_FIELD_NAMES.get(key, key)}",
        )
        for name, value in zip(
            ("width", "height", "camera_matrix", "distortion_model", "distortion"),
            checked,
            strict=True,
        ):
            object.__setattr__(self, name, value)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraModel):
            return NotImplemented
        return (
            self.width == other.width
            and self.height == other.height
            and self.distortion_model == other.distortion_model
            and np.array_equal(self.camera_matrix, other.camera_matrix)
            and np.array_equal(self.distortion, other.distortion)
        )

    def __hash__(self) -> int:
        return hash(
            (
                self.width,
                self.height,
                self.distortion_model,
                self.camera_matrix.tobytes(),
                self.distortion.tobytes(),
            )
        )

    # -- loading -----------------------------------------------------------------

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], source: str = "camera") -> CameraModel:
        """Build from the dataset.yaml ``camera:`` keys.

        Keys: ``width``, ``height``, ``camera_matrix`` (9 numbers row-major, or 3 rows of
        3), ``distortion_model``, ``distortion_coefficients``. Other keys are ignored.
        ``source`` prefixes every error message (e.g. ``"my_dataset/dataset.yaml: camera"``).
        """
        return cls(*parameters_from_mapping(mapping, lambda key: f"{source}: {key}", source))

    @classmethod
    def from_file(cls, path: str | Path) -> CameraModel:
        """Load a ROS camera_info / camera_calibration YAML or an OpenCV FileStorage file.

        Auto-detected formats:
        - ROS ``camera_calibration`` YAML: ``image_width``, ``image_height``,
          ``camera_matrix: {rows, cols, data}``, ``distortion_model``,
          ``distortion_coefficients: {data}``.
        - a ``sensor_msgs/CameraInfo`` message dumped as YAML: ``width``, ``height``,
          ``distortion_model``, ``K``/``k`` (9 numbers), ``D``/``d``.
        - the dataset.yaml ``camera:`` mapping (``camera_matrix`` as a list of 9 numbers).
        - OpenCV FileStorage (``%YAML:1.0`` with ``!!opencv-matrix``, or XML), read with
          ``cv2.FileStorage``: ``image_width``/``image_height`` (or ``width``/``height``),
          ``camera_matrix``, ``distortion_coefficients``, optional ``distortion_model``
          (default plumb_bob).
        """
        return cls(*read_camera_file(Path(path)))

    def to_mapping(self) -> dict[str, Any]:
        """The dataset.yaml ``camera:`` mapping (plain Python numbers; exact round trip)."""
        return {
            "width": self.width,
            "height": self.height,
            "camera_matrix": [float(c) for c in self.camera_matrix.ravel()],
            "distortion_model": self.distortion_model,
            "distortion_coefficients": [float(c) for c in self.distortion],
        }

    # -- geometry ----------------------------------------------------------------

    @property
    def fx(self) -> float:
        """Focal length along u [px]."""
        return float(self.camera_matrix[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along v [px]."""
        return float(self.camera_matrix[1, 1])

    @property
    def cx(self) -> float:
        """Principal point u [px]."""
        return float(self.camera_matrix[0, 2])

    @property
    def cy(self) -> float:
        """Principal point v [px]."""
        return float(self.camera_matrix[1, 2])

    @cached_property
    def _kernel(self) -> DistortionKernel:
        return distortion_kernel(self.distortion_model, self.distortion)

    @cached_property
    def _undistorter(self) -> Undistorter:
        return Undistorter(
            self._kernel, self.width, self.height, self.fx, self.fy, self.cx, self.cy
        )

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """(N,) bool: True where (N, 2) pixels lie on the image, [-0.5, width - 0.5) etc."""
        uv = _as_points(pixels, 2, "pixels")
        return (
            (uv[:, 0] >= -0.5)
            & (uv[:, 0] < self.width - 0.5)
            & (uv[:, 1] >= -0.5)
            & (uv[:, 1] < self.height - 0.5)
        )

    def in_valid_domain(self, normalized: np.ndarray) -> np.ndarray:
        """(N,) bool: True where (N, 2) normalized coordinates are in the injective region.

        Points outside it still ``distort``/``project`` (as OpenCV does), but onto pixels
        that undistort to a different ray, so simulators should drop them.
        """
        xy = _as_points(normalized, 2, "normalized")
        with np.errstate(invalid="ignore", over="ignore"):
            return self._kernel.in_domain(xy[:, 0], xy[:, 1])

    def distort(self, normalized: np.ndarray) -> np.ndarray:
        """(N, 2) normalized coordinates (x/z, y/z) -> (N, 2) raw pixels (OpenCV's formula)."""
        xy = _as_points(normalized, 2, "normalized")
        with np.errstate(invalid="ignore", over="ignore"):
            xd, yd = self._kernel.distort(xy[:, 0], xy[:, 1])
        return np.column_stack([self.fx * xd + self.cx, self.fy * yd + self.cy])

    def project(self, points_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) points in the optical camera frame [m] -> ((N, 2) pixels, (N,) valid).

        Valid where z > 0 and the point is finite; other rows are NaN. Equals
        ``cv2.projectPoints`` (plumb_bob) / ``cv2.fisheye.projectPoints`` (equidistant).
        """
        p = _as_points(points_camera, 3, "points_camera")
        valid = np.isfinite(p).all(axis=1) & (p[:, 2] > 0.0)
        pixels = np.full((p.shape[0], 2), np.nan)
        if valid.any():
            q = p[valid]
            pixels[valid] = self.distort(q[:, :2] / q[:, 2:3])
        return pixels, valid

    def project_jacobian(self, points_camera: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points [m] -> (N, 2, 3) d pixel / d point [px/m].

        Rows where ``project`` is not valid are NaN.
        """
        p = _as_points(points_camera, 3, "points_camera")
        valid = np.isfinite(p).all(axis=1) & (p[:, 2] > 0.0)
        jac = np.full((p.shape[0], 2, 3), np.nan)
        if not valid.any():
            return jac
        q = p[valid]
        inv_z = 1.0 / q[:, 2]
        x = q[:, 0] * inv_z
        y = q[:, 1] * inv_z
        with np.errstate(invalid="ignore", over="ignore"):
            _, _, a, b, d = self._kernel.jacobian(x, y)
        # d(x, y)/dP = inv_z * [[1, 0, -x], [0, 1, -y]]
        fx_z = self.fx * inv_z
        fy_z = self.fy * inv_z
        block = np.empty((q.shape[0], 2, 3))
        block[:, 0, 0] = fx_z * a
        block[:, 0, 1] = fx_z * b
        block[:, 0, 2] = -fx_z * (a * x + b * y)
        block[:, 1, 0] = fy_z * b
        block[:, 1, 1] = fy_z * d
        block[:, 1, 2] = -fy_z * (b * x + d * y)
        jac[valid] = block
        return jac

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) raw pixels -> (N, 2) normalized coordinates (x/z, y/z) of their rays.

        Exact: distorting the result gives the pixel back to about 1e-6 px (the fast
        path is validated to that at its table's test points; the requirement is
        1e-4 px). NaN rows for non-finite pixels and for pixels with no preimage in the
        valid domain (``ipm.distortion``).
        """
        return self._undistorter.undistort(_as_points(pixels, 2, "pixels"))

    def undistort_pixel(self, pixel: Sequence[float] | np.ndarray) -> np.ndarray:
        """(2,) raw pixel -> (2,) normalized coordinates; raises ``UndistortionError``."""
        try:
            uv = np.asarray(pixel, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise IpmInputError(f"pixel: expected 2 numbers ({exc})") from exc
        if uv.shape != (2,):
            raise IpmInputError(f"pixel: expected shape (2,), got {uv.shape}")
        if not np.isfinite(uv).all():
            raise UndistortionError(f"pixel ({uv[0]}, {uv[1]}) is not finite")
        xy = self.undistort(uv[None, :])[0]
        if not np.isfinite(xy).all():
            raise UndistortionError(
                f"pixel ({uv[0]:.3f}, {uv[1]:.3f}) has no ray in the valid domain of the "
                f"{self.distortion_model} distortion {list(map(float, self.distortion))} "
                f"(beyond the fold of the distortion map, or beyond 90 deg off-axis)"
            )
        return xy

    def _undistort_uv(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) u, v [px] -> (n,) normalized x, y; NaN outside the valid domain.

        The block kernel of ``undistort`` for ``ipm.ground``: no shape checks, call with
        blocks of about ``ipm.undistortion.CHUNK``.
        """
        return self._undistorter.undistort_uv(u, v)


def _as_points(values: Any, dim: int, name: str) -> np.ndarray:
    """A float64 (N, dim) array view/copy of ``values``; IpmInputError on a wrong shape."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise IpmInputError(f"{name}: expected an (N, {dim}) array of numbers ({exc})") from exc
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise IpmInputError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    return arr
