"""The camera model: pinhole intrinsics with plumb_bob or equidistant (fisheye) distortion.

Pixel convention (OpenCV): the centre of the top-left pixel is (0, 0), u right, v down.
Normalized image coordinates are (x, y) = (X / Z, Y / Z) in the optical camera frame
(z forward, x right, y down).

Distortion models (``distortion_model``):

- ``plumb_bob``: OpenCV's standard model, coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6]]``
  (4, 5 or 8 numbers, the 8-number form being OpenCV's rational model; an empty list
  means no distortion). Aliases: ``radtan``, ``pinhole``, ``rational_polynomial``.
- ``equidistant``: ``cv2.fisheye``, coefficients ``k1 k2 k3 k4``. Alias: ``fisheye``.

The camera matrix has no skew: OpenCV's ``projectPoints`` ignores it, so a model with
skew would disagree with every OpenCV-based tool.

Valid domain of ``undistort``: the distortion map is only invertible where it is
injective. For plumb_bob that is the disc ``r = |(x, y)| < r_fold`` where the radial
map ``r * radial(r)`` stops increasing (k1 = -0.3 alone: r_fold = 1.054, i.e. distorted
radius 0.703 in normalized units), and where the Jacobian determinant stays positive;
for equidistant it is ``theta < min(pi / 2, theta_fold)``. Pixels without a preimage in
that domain undistort to NaN (batch) or raise ``UndistortionError`` (single pixel).
The fast path (a lookup table plus one or two Newton steps, validated when the table
is built, lazily on the first call, once per camera instance) covers the image plus a
margin of ``TABLE_MARGIN_PX`` pixels; other pixels, and the few table cells where the
fast path is not exact (next to a fold), are solved by the full Newton iteration.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from ipm.exceptions import CameraModelError, IpmInputError, UndistortionError
from robot_description.plumbing.safe_yaml import parse_yaml
from robot_description.plumbing.text import TextDecodeError, decode_text

PLUMB_BOB = "plumb_bob"
EQUIDISTANT = "equidistant"
DISTORTION_MODELS = (PLUMB_BOB, EQUIDISTANT)
DISTORTION_ALIASES = {
    "plumb_bob": PLUMB_BOB,
    "radtan": PLUMB_BOB,
    "pinhole": PLUMB_BOB,
    "rational_polynomial": PLUMB_BOB,
    "equidistant": EQUIDISTANT,
    "fisheye": EQUIDISTANT,
}
COEFFICIENT_COUNTS = {PLUMB_BOB: (0, 4, 5, 8), EQUIDISTANT: (4,)}

TABLE_MARGIN_PX = 32.0
"""Margin [px] around the image covered by the fast undistortion table."""

MAX_IMAGE_SIDE = 20000
"""Largest accepted image width or height [px] (sensors stop near 15000 px)."""
MAX_IMAGE_PIXELS = 100_000_000
"""Largest accepted width x height [px] (100 Mpx)."""
_TABLE_PIXELS = 4_000_000  # above this image size the table's cells grow: bounded size

_CHUNK = 16384  # points per vectorised block: temporaries stay in cache
_SOLVE_TOL_PX = 1e-9  # residual [px] at which the full Newton iteration has converged
_SOLVE_MAX_ITER = 60
_SOLVE_STALL_ITER = 6  # consecutive iterations of < 2x residual decrease: no solution
_FAST_STEP_TOL_PX = 0.05  # a larger fast-path Newton step means a bad start: solve fully
_TABLE_TOL_PX = 1e-6  # fast-path residual [px] required at the table's test points
_TABLE_MAX_FAILED = 0.005  # fraction of table cells that may fall back to the full solve

_FIELD_NAMES = {"distortion_coefficients": "distortion"}
_MAPPING_KEYS = ("width", "height", "camera_matrix", "distortion_model", "distortion_coefficients")


class _PlumbBob:
    """OpenCV's standard distortion: radial (optionally rational) plus tangential."""

    def __init__(self, coefficients: np.ndarray) -> None:
        k = np.zeros(8)
        k[: coefficients.size] = coefficients
        self.k1, self.k2, self.p1, self.p2, self.k3, self.k4, self.k5, self.k6 = (
            float(c) for c in k
        )
        self.rational = bool(self.k4 or self.k5 or self.k6)
        self.tangential = bool(self.p1 or self.p2)
        self.r_fold = self._fold_radius()
        # |distort(x, y)| inside the domain is below the radial maximum plus the largest
        # tangential term: targets beyond it have no solution there
        if math.isfinite(self.r_fold):
            r2 = np.array(self.r_fold**2)
            radial_max = self.r_fold * float(self._radial(r2)[0])
            self.reach = radial_max + 4.0 * (abs(self.p1) + abs(self.p2)) * float(r2)
        else:
            self.reach = math.inf

    def _radial(self, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """radial(r2) and d radial / d r2."""
        num = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        dnum = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2)
        if not self.rational:
            return num, dnum
        den = 1.0 + r2 * (self.k4 + r2 * (self.k5 + r2 * self.k6))
        dden = self.k4 + r2 * (2.0 * self.k5 + 3.0 * self.k6 * r2)
        radial = num / den
        return radial, (dnum - radial * dden) / den

    def _fold_radius(self) -> float:
        """Smallest undistorted radius where r * radial(r) stops increasing (inf: never)."""
        r = np.concatenate([np.linspace(0.0, 2.0, 20001), np.geomspace(2.0, 1e3, 20000)[1:]])
        r2 = r * r
        radial, dradial = self._radial(r2)
        bad = ~(radial + 2.0 * r2 * dradial > 0.0)
        if self.rational:
            bad |= ~(1.0 + r2 * (self.k4 + r2 * (self.k5 + r2 * self.k6)) > 0.0)
        if not bad.any():
            return math.inf
        return float(r[max(int(np.argmax(bad)) - 1, 0)])

    def distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalized (x, y) -> distorted normalized (xd, yd), OpenCV's formula."""
        r2 = x * x + y * y
        radial, _ = self._radial(r2)
        xd = x * radial
        yd = y * radial
        if self.tangential:
            xy2 = 2.0 * x * y
            xd += self.p1 * xy2 + self.p2 * (r2 + 2.0 * x * x)
            yd += self.p1 * (r2 + 2.0 * y * y) + self.p2 * xy2
        return xd, yd

    def jacobian(
        self, x: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(xd, yd) and the symmetric Jacobian [[a, b], [b, d]] = d(xd, yd) / d(x, y)."""
        xx = x * x
        yy = y * y
        xy = x * y
        r2 = xx + yy
        radial, dradial = self._radial(r2)
        xd = x * radial
        yd = y * radial
        dradial2 = 2.0 * dradial
        a = radial + xx * dradial2
        b = xy * dradial2
        d = radial + yy * dradial2
        if self.tangential:
            p1, p2 = self.p1, self.p2
            xd += 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx)
            yd += p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy
            a += 2.0 * p1 * y + 6.0 * p2 * x
            b += 2.0 * p1 * x + 2.0 * p2 * y
            d += 6.0 * p1 * y + 2.0 * p2 * x
        return xd, yd, a, b, d

    def beyond_reach(self, xt: np.ndarray, yt: np.ndarray) -> np.ndarray:
        """True where distorted (xt, yt) certainly has no preimage in the domain."""
        return xt * xt + yt * yt > self.reach * self.reach

    def in_domain(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where (x, y) lies inside the injective region (before the radial fold)."""
        r2 = x * x + y * y
        inside = r2 < self.r_fold * self.r_fold
        _, _, a, b, d = self.jacobian(x, y)
        return inside & (a * d - b * b > 0.0)


class _Equidistant:
    """cv2.fisheye: theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)."""

    def __init__(self, coefficients: np.ndarray) -> None:
        self.k1, self.k2, self.k3, self.k4 = (float(c) for c in coefficients)
        theta = np.linspace(0.0, math.pi / 2.0, 20001)
        bad = ~(self._dtheta_d(theta) > 0.0)
        self.theta_max = float(theta[max(int(np.argmax(bad)) - 1, 0)]) if bad.any() else math.pi / 2
        self.theta_d_max = float(self.theta_d(np.array(self.theta_max)))

    def _poly(self, t2: np.ndarray) -> np.ndarray:
        return 1.0 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4)))

    def theta_d(self, theta: np.ndarray) -> np.ndarray:
        """Distorted angle theta_d(theta) [rad]."""
        return theta * self._poly(theta * theta)

    def _dtheta_d(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        return 1.0 + t2 * (
            3.0 * self.k1 + t2 * (5.0 * self.k2 + t2 * (7.0 * self.k3 + t2 * 9.0 * self.k4))
        )

    def _scale(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s(r) = theta_d / r and g(r) = s'(r) / r, with series near r = 0."""
        theta = np.arctan(r)
        theta_d = self.theta_d(theta)
        s = np.divide(theta_d, r, out=np.ones_like(r), where=r > 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            g = (self._dtheta_d(theta) / (1.0 + r * r) - s) / (r * r)
        c1 = self.k1 - 1.0 / 3.0
        c2 = 0.2 - self.k1 + self.k2
        small = r < 1e-3
        g[small] = 2.0 * c1 + 4.0 * c2 * r[small] ** 2
        return s, g

    def distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalized (x, y) -> distorted normalized (xd, yd), cv2.fisheye's formula."""
        s, _ = self._scale(np.sqrt(x * x + y * y))
        return x * s, y * s

    def jacobian(
        self, x: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(xd, yd) and the symmetric Jacobian [[a, b], [b, d]] = d(xd, yd) / d(x, y)."""
        s, g = self._scale(np.sqrt(x * x + y * y))
        return x * s, y * s, s + x * x * g, x * y * g, s + y * y * g

    def beyond_reach(self, xt: np.ndarray, yt: np.ndarray) -> np.ndarray:
        """True where distorted (xt, yt) has no preimage below theta_max."""
        return ~(np.sqrt(xt * xt + yt * yt) < self.theta_d_max)

    def in_domain(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where the ray's angle to the optical axis is below theta_max."""
        return np.arctan(np.sqrt(x * x + y * y)) < self.theta_max

    def solve_theta(self, theta_d: np.ndarray) -> np.ndarray:
        """theta [rad] with theta_d(theta) = theta_d, safeguarded Newton; NaN out of range."""
        target = np.asarray(theta_d, dtype=np.float64)
        ok = np.isfinite(target) & (target >= 0.0) & (target < self.theta_d_max)
        t = target[ok]
        lo = np.zeros_like(t)
        hi = np.full_like(t, self.theta_max)
        theta = np.minimum(t, 0.5 * self.theta_max)
        for _ in range(_SOLVE_MAX_ITER):
            f = self.theta_d(theta) - t
            below = f < 0.0
            lo = np.where(below, theta, lo)
            hi = np.where(below, hi, theta)
            step = f / self._dtheta_d(theta)
            newton = theta - step
            inside = (newton > lo) & (newton < hi)
            theta = np.where(inside, newton, 0.5 * (lo + hi))
            if np.all((np.abs(step) <= 1e-15 * (1.0 + t)) | (hi - lo <= 1e-15 * (1.0 + t))):
                break
        out = np.full(target.shape, np.nan)
        out[ok] = theta
        return out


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
        checked = _check_fields(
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
        return _from_plain_mapping(mapping, lambda key: f"{source}: {key}", source)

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
        return _load_camera_file(Path(path))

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
    def _kernel(self) -> _PlumbBob | _Equidistant:
        if self.distortion_model == EQUIDISTANT:
            return _Equidistant(self.distortion)
        return _PlumbBob(self.distortion)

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
        valid domain (module docstring).
        """
        uv = _as_points(pixels, 2, "pixels")
        out = np.empty_like(uv)
        for start in range(0, uv.shape[0], _CHUNK):
            stop = start + _CHUNK
            x, y = self._undistort_uv(uv[start:stop, 0], uv[start:stop, 1])
            out[start:stop, 0] = x
            out[start:stop, 1] = y
        return out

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

    # -- fast undistortion internals (also used by ipm.ground) -------------------

    def _undistort_uv(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) u, v [px] -> (n,) normalized x, y; NaN outside the valid domain.

        Internal block kernel: no shape checks, call with blocks of about ``_CHUNK``.
        """
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            if self.distortion_model == EQUIDISTANT:
                return self._undistort_equidistant(u, v)
            return self._undistort_plumb_bob(u, v)

    def _solve_full(
        self,
        xt: np.ndarray,
        yt: np.ndarray,
        x0: np.ndarray | None = None,
        y0: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distorted normalized (xt, yt) -> undistorted (x, y): Newton to convergence.

        Starts at (x0, y0) where given and finite, else at the identity; backtracks when
        the residual grows, and keeps only converged solutions inside the valid domain
        (NaN elsewhere).
        """
        kernel = self._kernel
        fx, fy = self.fx, self.fy
        x_out = np.full(xt.shape, np.nan)
        y_out = np.full(xt.shape, np.nan)
        finite = np.isfinite(xt) & np.isfinite(yt)
        idx = np.flatnonzero(finite)
        idx = idx[~kernel.beyond_reach(xt[idx], yt[idx])]
        tx, ty = xt[idx], yt[idx]
        x, y = tx.copy(), ty.copy()
        if x0 is not None and y0 is not None:
            start = np.isfinite(x0[idx]) & np.isfinite(y0[idx])
            x[start], y[start] = x0[idx][start], y0[idx][start]
        xd, yd, a, b, d = kernel.jacobian(x, y)
        ex, ey = xd - tx, yd - ty
        err = np.hypot(ex * fx, ey * fy)
        slow = np.zeros(idx.shape, dtype=np.int64)
        for _ in range(_SOLVE_MAX_ITER):
            done = err <= _SOLVE_TOL_PX
            x_out[idx[done]] = x[done]
            y_out[idx[done]] = y[done]
            # creeping towards a fold: a minimum of the residual, not a root
            live = ~done & (slow < _SOLVE_STALL_ITER)
            idx, tx, ty, x, y, a, b, d, ex, ey, err, slow = (
                arr[live] for arr in (idx, tx, ty, x, y, a, b, d, ex, ey, err, slow)
            )
            if idx.size == 0:
                break
            det = a * d - b * b
            dx = (d * ex - b * ey) / det
            dy = (a * ey - b * ex) / det
            # backtracking line search on the pixel residual; all pending points share
            # the same number of halvings, so the scale is a scalar
            accepted = np.zeros(idx.shape, dtype=bool)
            old_err = err.copy()
            scale = 1.0
            for _ in range(40):
                sel = np.flatnonzero(~accepted)
                if sel.size == 0:
                    break
                cx_, cy_ = x[sel] - scale * dx[sel], y[sel] - scale * dy[sel]
                cxd, cyd, ca, cb, cd = kernel.jacobian(cx_, cy_)
                cex, cey = cxd - tx[sel], cyd - ty[sel]
                cerr = np.hypot(cex * fx, cey * fy)
                better = cerr < err[sel]
                s = sel[better]
                x[s], y[s], a[s], b[s], d[s] = (v[better] for v in (cx_, cy_, ca, cb, cd))
                ex[s], ey[s], err[s] = cex[better], cey[better], cerr[better]
                accepted[s] = True
                scale *= 0.5
            slow = np.where(err > 0.5 * old_err, slow + 1, 0)
            # no decrease along the Newton direction: a local minimum, no solution here
            idx, tx, ty, x, y, a, b, d, ex, ey, err, slow = (
                arr[accepted] for arr in (idx, tx, ty, x, y, a, b, d, ex, ey, err, slow)
            )
        solved = np.isfinite(x_out)
        if solved.any():
            outside = ~kernel.in_domain(x_out[solved], y_out[solved])
            bad = np.flatnonzero(solved)[outside]
            x_out[bad] = np.nan
            y_out[bad] = np.nan
        return x_out, y_out

    @cached_property
    def _plumb_bob_table(self) -> _PlumbBobTable:
        return _PlumbBobTable.build(self)

    def _undistort_plumb_bob(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tab = self._plumb_bob_table
        ifx = 1.0 / self.fx
        ify = 1.0 / self.fy
        xt = u * ifx - self.cx * ifx
        yt = v * ify - self.cy * ify
        x, y = tab.initial_guess(u, v)
        for _ in range(tab.newton_steps):
            x, y, step2 = _newton_step(self._kernel, x, y, xt, yt, self.fx, self.fy)
        bad = np.flatnonzero(~(step2 <= _FAST_STEP_TOL_PX**2))
        if bad.size:
            x0, y0 = tab.initial_guess(u[bad], v[bad], tab.start_coefficients)
            x[bad], y[bad] = self._solve_full(xt[bad], yt[bad], x0, y0)
        return x, y

    @cached_property
    def _equidistant_table(self) -> _EquidistantTable:
        return _EquidistantTable.build(self._kernel, self.fx, self.fy)

    def _undistort_equidistant(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kernel = self._kernel
        tab = self._equidistant_table
        xt = (u - self.cx) / self.fx
        yt = (v - self.cy) / self.fy
        theta_d = np.sqrt(xt * xt + yt * yt)
        theta = tab.solve(theta_d)
        far = np.flatnonzero(~(theta_d <= tab.theta_d_max))
        if far.size:
            theta[far] = kernel.solve_theta(theta_d[far])
        scale = np.divide(np.tan(theta), theta_d, out=np.ones_like(theta), where=theta_d > 0.0)
        scale[np.isnan(theta)] = np.nan
        return xt * scale, yt * scale


def _newton_step(
    kernel: _PlumbBob | _Equidistant,
    x: np.ndarray,
    y: np.ndarray,
    xt: np.ndarray,
    yt: np.ndarray,
    fx: float,
    fy: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Newton step towards distort(x, y) = (xt, yt); returns x, y, squared step [px^2]."""
    xd, yd, a, b, d = kernel.jacobian(x, y)
    xd -= xt
    yd -= yt
    det = a * d
    det -= b * b
    dx = d * xd
    dx -= b * yd
    dx /= det
    dy = a * yd
    dy -= b * xd
    dy /= det
    x = x - dx
    y = y - dy
    dx *= fx
    dy *= fy
    dx *= dx
    dy *= dy
    dx += dy
    return x, y, dx


@dataclass(frozen=True)
class _PlumbBobTable:
    """Bilinear lookup table of the undistortion over the image plus margin.

    Cells are ``step`` px squares; each stores the bilinear coefficients of x and y
    (8 arrays, one entry per cell, with a ring of NaN cells around the table so that
    pixels outside it need no separate test). The fast path is the bilinear guess plus
    ``newton_steps`` Newton steps. A cell whose corners lie outside the valid domain, or
    whose fast path misses the pixel by more than ``_TABLE_TOL_PX`` at any of its test
    points, is NaN too: such pixels fall back to the full Newton iteration.
    """

    step: float
    newton_steps: int
    origin: float  # table coordinate offset: g = u / step + origin
    origin_v: float
    cells_u: int
    cells_v: int
    coefficients: tuple[np.ndarray, ...]
    start_coefficients: tuple[np.ndarray, ...]  # before validation: starts for the full solve

    # (step [px], Newton steps) from the cheapest; the first that is exact on all but
    # _TABLE_MAX_FAILED of the cells wins, else the one with the fewest failed cells
    CANDIDATES = ((8.0, 1), (4.0, 1), (8.0, 2), (4.0, 2))

    @staticmethod
    def build(camera: CameraModel) -> _PlumbBobTable:
        nodes: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        tried: list[tuple[float, int, _PlumbBobTable]] = []
        # big images get coarser cells: the table stays ~_TABLE_PIXELS / 16 cells (the
        # validation keeps it exact; inexact cells fall back to the full solve)
        grow = max(1.0, math.sqrt(camera.width * camera.height / _TABLE_PIXELS))
        for rank, (base_step, newton_steps) in enumerate(_PlumbBobTable.CANDIDATES):
            step = base_step * grow
            if step not in nodes:
                nodes[step] = _PlumbBobTable._solve_nodes(camera, step)
            table = _PlumbBobTable._from_nodes(camera, step, newton_steps, *nodes[step])
            failed = table._validate(camera)
            if failed <= _TABLE_MAX_FAILED:
                return table
            tried.append((failed, rank, table))
        return min(tried, key=lambda item: item[:2])[2]

    @staticmethod
    def _grid(camera: CameraModel, step: float) -> tuple[float, float, int, int]:
        u0 = -0.5 - TABLE_MARGIN_PX
        v0 = -0.5 - TABLE_MARGIN_PX
        cells_u = math.ceil((camera.width + 2 * TABLE_MARGIN_PX) / step)
        cells_v = math.ceil((camera.height + 2 * TABLE_MARGIN_PX) / step)
        return u0, v0, cells_u, cells_v

    @staticmethod
    def _solve_nodes(camera: CameraModel, step: float) -> tuple[np.ndarray, np.ndarray]:
        """(cells_v + 1, cells_u + 1) undistorted x and y at the table's nodes."""
        u0, v0, cells_u, cells_v = _PlumbBobTable._grid(camera, step)
        gu, gv = np.meshgrid(u0 + step * np.arange(cells_u + 1), v0 + step * np.arange(cells_v + 1))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            x, y = camera._solve_full(
                ((gu - camera.cx) / camera.fx).ravel(), ((gv - camera.cy) / camera.fy).ravel()
            )
        return x.reshape(gu.shape), y.reshape(gu.shape)

    @staticmethod
    def _from_nodes(
        camera: CameraModel, step: float, newton_steps: int, x: np.ndarray, y: np.ndarray
    ) -> _PlumbBobTable:
        u0, v0, cells_u, cells_v = _PlumbBobTable._grid(camera, step)
        coefficients = []
        for node in (x, y):
            c00 = node[:-1, :-1]
            c10 = node[:-1, 1:] - c00  # along u
            c01 = node[1:, :-1] - c00  # along v
            c11 = node[1:, 1:] - node[:-1, 1:] - node[1:, :-1] + c00
            for c in (c00, c10, c01, c11):
                padded = np.full((cells_v + 2, cells_u + 2), np.nan)
                padded[1:-1, 1:-1] = c
                coefficients.append(padded.ravel())
        # +1: the NaN ring
        return _PlumbBobTable(
            step,
            newton_steps,
            -u0 / step + 1.0,
            -v0 / step + 1.0,
            cells_u,
            cells_v,
            tuple(coefficients),
            tuple(c.copy() for c in coefficients),
        )

    def _validate(self, camera: CameraModel) -> float:
        """NaN the cells whose fast path is not exact; return their fraction of known cells."""
        frac = np.array([0.5, 0.25, 0.75, 0.25, 0.75])
        frac_v = np.array([0.5, 0.25, 0.25, 0.75, 0.75])
        iu, iv = np.meshgrid(np.arange(self.cells_u), np.arange(self.cells_v))
        u = (iu.ravel()[:, None] + 1.0 + frac - self.origin) * self.step
        v = (iv.ravel()[:, None] + 1.0 + frac_v - self.origin_v) * self.step
        u, v = u.ravel(), v.ravel()
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            xt = (u - camera.cx) / camera.fx
            yt = (v - camera.cy) / camera.fy
            x, y = self.initial_guess(u, v)
            for _ in range(self.newton_steps):
                x, y, _ = _newton_step(camera._kernel, x, y, xt, yt, camera.fx, camera.fy)
            xd, yd = camera._kernel.distort(x, y)
            err = np.hypot((xd - xt) * camera.fx, (yd - yt) * camera.fy)
            inside = camera._kernel.in_domain(x, y)
        ok = ((err <= _TABLE_TOL_PX) & inside).reshape(-1, frac.size).all(axis=1)
        known = np.isfinite(self.coefficients[3].reshape(self.cells_v + 2, -1)[1:-1, 1:-1])
        failed = ~ok & known.ravel()
        if failed.any():
            cells = np.flatnonzero(failed)
            flat = (cells // self.cells_u + 1) * (self.cells_u + 2) + cells % self.cells_u + 1
            for c in self.coefficients:
                c[flat] = np.nan
        return float(failed.sum()) / max(int(known.sum()), 1)

    def initial_guess(
        self, u: np.ndarray, v: np.ndarray, coefficients: tuple[np.ndarray, ...] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear interpolation of the table at (n,) pixels; NaN outside the table."""
        gu = u * (1.0 / self.step)
        gu += self.origin
        gv = v * (1.0 / self.step)
        gv += self.origin_v
        # fmax/fmin map NaN pixels into the NaN ring as well
        np.fmax(gu, 0.0, out=gu)
        np.fmin(gu, self.cells_u + 1.5, out=gu)
        np.fmax(gv, 0.0, out=gv)
        np.fmin(gv, self.cells_v + 1.5, out=gv)
        iu = np.floor(gu)
        iv = np.floor(gv)
        gu -= iu
        gv -= iv
        iv *= self.cells_u + 2
        iv += iu
        flat = iv.astype(np.intp)
        c = [t.take(flat) for t in coefficients or self.coefficients]
        x, y = c[3], c[7]
        for c00, c10, c01, c11 in ((c[0], c[1], c[2], x), (c[4], c[5], c[6], y)):
            c11 *= gv
            c11 += c10
            c11 *= gu
            c01 *= gv
            c11 += c01
            c11 += c00
        return x, y


@dataclass(frozen=True)
class _EquidistantTable:
    """Linear lookup table theta(theta_d) plus one Newton step in theta."""

    kernel: _Equidistant
    theta_d_nodes: np.ndarray
    theta_nodes: np.ndarray
    theta_d_max: float

    @staticmethod
    def build(kernel: _Equidistant, fx: float, fy: float) -> _EquidistantTable:
        # stop where the fold makes theta(theta_d) too steep for one Newton step
        theta = np.linspace(0.0, kernel.theta_max, 4001)
        steep = kernel._dtheta_d(theta) < 0.1
        theta_end = theta[max(int(np.argmax(steep)) - 1, 1)] if steep.any() else theta[-1]
        theta_d_end = float(kernel.theta_d(np.array(min(theta_end, kernel.theta_max - 1e-9))))
        f = max(fx, fy)
        nodes = 1025
        while True:
            theta_d = np.linspace(0.0, theta_d_end, nodes)
            table = _EquidistantTable(kernel, theta_d, kernel.solve_theta(theta_d), theta_d_end)
            mid = 0.5 * (theta_d[1:] + theta_d[:-1])
            err = np.abs(kernel.theta_d(table.solve(mid)) - mid) * f
            if np.all(err <= _TABLE_TOL_PX) or nodes > 65536:
                ok = err <= _TABLE_TOL_PX
                limit = theta_d_end if ok.all() else float(theta_d[int(np.argmin(ok))])
                return _EquidistantTable(kernel, theta_d, table.theta_nodes, limit)
            nodes = 2 * nodes - 1

    def solve(self, theta_d: np.ndarray) -> np.ndarray:
        """theta [rad] for (n,) theta_d within [0, theta_d_max] (interp + Newton)."""
        k = self.kernel
        theta = np.interp(theta_d, self.theta_d_nodes, self.theta_nodes)
        t2 = theta * theta
        f = t2 * (k.k1 + t2 * (k.k2 + t2 * (k.k3 + t2 * k.k4)))
        f += 1.0
        f *= theta
        f -= theta_d
        fp = t2 * (3.0 * k.k1 + t2 * (5.0 * k.k2 + t2 * (7.0 * k.k3 + t2 * 9.0 * k.k4)))
        fp += 1.0
        f /= fp
        theta -= f
        return theta


# -- validation and loading ------------------------------------------------------


def _as_points(values: Any, dim: int, name: str) -> np.ndarray:
    """A float64 (N, dim) array view/copy of ``values``; IpmInputError on a wrong shape."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise IpmInputError(f"{name}: expected an (N, {dim}) array of numbers ({exc})") from exc
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise IpmInputError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    return arr


def _as_int(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise CameraModelError(f"{where}: expected a positive integer, got {value!r}")
    if not math.isfinite(float(value)) or not float(value).is_integer():
        raise CameraModelError(f"{where}: expected a positive integer, got {value!r}")
    if int(value) <= 0:
        raise CameraModelError(f"{where}: must be positive, got {int(value)}")
    return int(value)


def _as_numbers(value: Any, where: str) -> np.ndarray:
    """A flat float64 array from a list (or nested list / array) of real numbers."""
    if isinstance(value, np.ndarray):
        arr = value
    else:
        if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
            raise CameraModelError(f"{where}: expected a list of numbers, got {value!r}")
        flat: list[Any] = []
        for item in value:
            if isinstance(item, Sequence) and not isinstance(item, str | bytes):
                flat.extend(item)
            else:
                flat.append(item)
        for item in flat:
            if isinstance(item, bool) or not isinstance(item, numbers.Real):
                raise CameraModelError(f"{where}: expected numbers, got {item!r}")
        arr = np.array(flat, dtype=np.float64)
    try:
        arr = np.array(arr, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise CameraModelError(f"{where}: expected numbers ({exc})") from exc
    if not np.isfinite(arr).all():
        raise CameraModelError(f"{where}: non-finite value in {arr.tolist()}")
    return arr


def _canonical_model(name: Any, where: str) -> str:
    if not isinstance(name, str) or name.strip().lower() not in DISTORTION_ALIASES:
        valid = ", ".join(sorted(DISTORTION_ALIASES))
        raise CameraModelError(
            f"{where}: unknown distortion model {name!r}; valid: {valid} "
            f"(canonical: {', '.join(DISTORTION_MODELS)})"
        )
    return DISTORTION_ALIASES[name.strip().lower()]


def _check_fields(
    width: Any,
    height: Any,
    camera_matrix: Any,
    distortion_model: Any,
    distortion: Any,
    where: Callable[[str], str],
) -> tuple[int, int, np.ndarray, str, np.ndarray]:
    """Validate and normalize the fields; ``where(key)`` prefixes error messages."""
    w = _as_int(width, where("width"))
    h = _as_int(height, where("height"))
    for key, value in (("width", w), ("height", h)):
        if value > MAX_IMAGE_SIDE:
            raise CameraModelError(
                f"{where(key)}: {value} px is not an image size (1 .. {MAX_IMAGE_SIDE} px)"
            )
    if w * h > MAX_IMAGE_PIXELS:
        raise CameraModelError(
            f"{where('width')}: {w} x {h} px is not an image size (at most "
            f"{MAX_IMAGE_PIXELS // 1_000_000} Mpx)"
        )
    k = _as_numbers(camera_matrix, where("camera_matrix"))
    if k.size != 9:
        raise CameraModelError(
            f"{where('camera_matrix')}: expected 9 numbers (3x3 row-major), got {k.size}"
        )
    k = k.reshape(3, 3)
    if k[0, 0] <= 0.0 or k[1, 1] <= 0.0:
        raise CameraModelError(
            f"{where('camera_matrix')}: focal lengths must be positive, "
            f"got fx={k[0, 0]}, fy={k[1, 1]}"
        )
    if k[0, 1] != 0.0:
        raise CameraModelError(
            f"{where('camera_matrix')}: skew K[0][1]={k[0, 1]} is not supported "
            f"(OpenCV's projection ignores it); expected 0"
        )
    if k[1, 0] != 0.0 or not np.array_equal(k[2], [0.0, 0.0, 1.0]):
        raise CameraModelError(
            f"{where('camera_matrix')}: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "
            f"got {k.tolist()}"
        )
    model = _canonical_model(distortion_model, where("distortion_model"))
    d = _as_numbers(distortion, where("distortion_coefficients"))
    counts = COEFFICIENT_COUNTS[model]
    if d.size not in counts:
        names = "k1 k2 p1 p2 [k3 [k4 k5 k6]]" if model == PLUMB_BOB else "k1 k2 k3 k4"
        raise CameraModelError(
            f"{where('distortion_coefficients')}: {model} takes "
            f"{' or '.join(map(str, counts))} coefficients ({names}), got {d.size}"
        )
    k.setflags(write=False)
    d.setflags(write=False)
    return w, h, k, model, d


def _from_plain_mapping(mapping: Any, where: Callable[[str], str], source: str) -> CameraModel:
    if not isinstance(mapping, Mapping):
        raise CameraModelError(f"{source}: expected a mapping with keys {', '.join(_MAPPING_KEYS)}")
    for key in _MAPPING_KEYS:
        if key not in mapping:
            raise CameraModelError(
                f"{source}: missing key '{key}' (expected keys: {', '.join(_MAPPING_KEYS)})"
            )
    fields = _check_fields(
        mapping["width"],
        mapping["height"],
        mapping["camera_matrix"],
        mapping["distortion_model"],
        mapping["distortion_coefficients"],
        where,
    )
    return CameraModel(*fields)


def _yaml_key_lines(text: str) -> dict[str, int]:
    """1-based line of each top-level key and each 'key.subkey' of nested mappings."""
    try:
        root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError:
        return {}
    lines: dict[str, int] = {}
    if not isinstance(root, yaml.MappingNode):
        return lines
    for key_node, value_node in root.value:
        key = str(key_node.value)
        lines[key] = key_node.start_mark.line + 1
        if isinstance(value_node, yaml.MappingNode):
            for sub_key, _ in value_node.value:
                lines[f"{key}.{sub_key.value}"] = sub_key.start_mark.line + 1
    return lines


def _load_camera_file(path: Path) -> CameraModel:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CameraModelError(f"{path}: cannot read camera file ({exc.strerror})") from exc
    try:
        text = decode_text(raw)
    except TextDecodeError as exc:
        raise CameraModelError(f"{path}: {exc}") from None
    head = text.lstrip()
    if head.startswith("%YAML:") or "!!opencv-matrix" in text or head.startswith("<?xml"):
        _check_storage_text(text, path)
        return _load_opencv_storage(path)
    # the one YAML reader: plain YAML, unique keys, aliases and nesting bounded
    data = parse_yaml(text, CameraModelError, str(path), fast=True)
    if not isinstance(data, Mapping):
        raise CameraModelError(
            f"{path}: expected a ROS camera_info YAML mapping "
            f"(image_width, image_height, camera_matrix, distortion_model, "
            f"distortion_coefficients) or an OpenCV FileStorage file"
        )
    lines = _yaml_key_lines(text)

    def where(key: str) -> str:
        line = lines.get(key)
        return f"{path}:{line}: {key}" if line else f"{path}: {key}"

    def need(key: str, expected: Sequence[str]) -> Any:
        if key not in data:
            raise CameraModelError(
                f"{path}: missing key '{key}' (expected keys: {', '.join(expected)})"
            )
        return data[key]

    camera_matrix = data.get("camera_matrix")
    if isinstance(camera_matrix, Sequence) and not isinstance(camera_matrix, str):
        return _from_plain_mapping(data, where, str(path))
    if "camera_matrix" in data:
        keys = (
            "image_width",
            "image_height",
            "camera_matrix",
            "distortion_model",
            "distortion_coefficients",
        )
        width = need("image_width", keys)
        height = need("image_height", keys)
        k = _matrix_data(need("camera_matrix", keys), "camera_matrix", where)
        model = _ros_model(data)
        d = _matrix_data(need("distortion_coefficients", keys), "distortion_coefficients", where)
        ros_names = {"width": "image_width", "height": "image_height"}
        fields = _check_fields(
            width, height, k, model, d, lambda key: where(ros_names.get(key, key))
        )
        return CameraModel(*fields)
    matrix_key = "K" if "K" in data else "k"
    if matrix_key in data:
        dist_key = "D" if matrix_key == "K" else "d"
        keys = ("width", "height", matrix_key, "distortion_model", dist_key)
        renamed = {"camera_matrix": matrix_key, "distortion_coefficients": dist_key}
        fields = _check_fields(
            need("width", keys),
            need("height", keys),
            need(matrix_key, keys),
            _ros_model(data),
            need(dist_key, keys),
            lambda key: where(renamed.get(key, key)),
        )
        return CameraModel(*fields)
    raise CameraModelError(
        f"{path}: missing key 'camera_matrix' (expected ROS camera_info keys: image_width, "
        f"image_height, camera_matrix, distortion_model, distortion_coefficients)"
    )


def _ros_model(data: Mapping[str, Any]) -> Any:
    """``distortion_model`` of a ROS camera_info; absent or empty means plumb_bob, as
    ROS's camera_calibration_parsers and image_geometry assume."""
    model = data.get("distortion_model")
    return PLUMB_BOB if model is None or model == "" else model


def _matrix_data(node: Any, key: str, where: Callable[[str], str]) -> np.ndarray:
    """The ``data`` list of a ROS ``{rows, cols, data}`` matrix, checked against rows*cols."""
    if not isinstance(node, Mapping) or "data" not in node:
        raise CameraModelError(f"{where(key)}: expected a mapping with 'rows', 'cols', 'data'")
    data = _as_numbers(node["data"], where(f"{key}.data"))
    rows, cols = node.get("rows"), node.get("cols")
    if rows is not None and cols is not None:
        if (
            isinstance(rows, bool)
            or isinstance(cols, bool)
            or not isinstance(rows, int)
            or not isinstance(cols, int)
            or rows * cols != data.size
        ):
            raise CameraModelError(
                f"{where(key + '.data')}: rows x cols = {rows} x {cols} does not match "
                f"{data.size} numbers"
            )
    if key == "camera_matrix" and data.size != 9:
        raise CameraModelError(
            f"{where(key + '.data')}: expected 9 numbers (3x3 row-major), got {data.size}"
        )
    return data


_STORAGE_TAG = re.compile(r"!![^\s\[\]{},]*")


def _check_storage_text(text: str, path: Path) -> None:
    """Refuse what OpenCV's FileStorage parser cannot take safely: base64 data
    (``!!binary``, ``type_id="binary"``; its decoder loops forever on some bytes) and
    tags other than ``!!opencv-matrix`` (no camera file has them)."""
    for number, line in enumerate(text.split("\n"), start=1):
        if "binary" in line or "base64" in line:
            raise CameraModelError(
                f"{path}:{number}: base64 (binary) data is not supported in a camera file"
            )
        if text.lstrip().startswith("<"):
            continue  # XML: no YAML tags
        for tag in _STORAGE_TAG.findall(line.split("#", 1)[0]):
            if tag not in ("!!opencv-matrix", "!!opencv-nd-matrix"):
                raise CameraModelError(
                    f"{path}:{number}: tag '{tag}' is not allowed in a camera file "
                    f"(valid: !!opencv-matrix)"
                )


def _check_opencv_matrix(node: Any, where: str) -> None:
    """Check an ``!!opencv-matrix`` node before ``node.mat()`` reads it: OpenCV frees
    memory twice (the process dies) on e.g. ``cols: -1``."""
    if not node.isMap():
        return  # mat() of a non-map node returns None
    fields = {key: node.getNode(key) for key in ("rows", "cols", "dt", "data")}
    missing = [key for key, n in fields.items() if n.empty()]
    if missing:
        raise CameraModelError(f"{where}: !!opencv-matrix lacks {', '.join(missing)}")
    size = []
    for key in ("rows", "cols"):
        n = fields[key]
        value = n.real() if n.isInt() else None
        if value is None or not 1 <= value <= 64:
            raise CameraModelError(
                f"{where}: {key}: expected an integer 1 .. 64, got "
                f"{n.string() or (n.real() if n.isReal() else '?')!r}"
            )
        size.append(int(value))
    if not fields["dt"].isString() or fields["dt"].string() not in ("d", "f", "i", "u", "s", "c"):
        raise CameraModelError(f"{where}: dt: expected d or f, got {fields['dt'].string()!r}")
    data = fields["data"]
    count = data.size() if data.isSeq() else 1
    if count != size[0] * size[1]:
        raise CameraModelError(
            f"{where}: rows x cols = {size[0]} x {size[1]} does not match {count} numbers"
        )


def _storage_model(fs: cv2.FileStorage, path: Path) -> str:
    """The distortion model of a FileStorage file: ``distortion_model`` (a name), or
    ``fisheye_model: 1`` as OpenCV's calibration sample writes it; else plumb_bob."""
    model_node = fs.getNode("distortion_model")
    fisheye_node = fs.getNode("fisheye_model")
    model = None if model_node.empty() else model_node.string()
    if model is not None and not model_node.isString():
        raise CameraModelError(f"{path}: distortion_model: expected a name (plumb_bob, fisheye)")
    if fisheye_node.empty():
        return PLUMB_BOB if model is None else model
    value = fisheye_node.real() if fisheye_node.isInt() or fisheye_node.isReal() else None
    if value not in (0.0, 1.0):
        raise CameraModelError(
            f"{path}: fisheye_model: expected 0 (plumb_bob) or 1 (equidistant), got "
            f"{fisheye_node.string() or value!r}"
        )
    from_flag = EQUIDISTANT if value == 1.0 else PLUMB_BOB
    if model is not None and _canonical_model(model, f"{path}: distortion_model") != from_flag:
        raise CameraModelError(
            f"{path}: distortion_model '{model}' contradicts fisheye_model: {int(value)}"
        )
    return from_flag


def _load_opencv_storage(path: Path) -> CameraModel:
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # a parse error surfaces as SystemError
        raise CameraModelError(f"{path}: not a readable OpenCV FileStorage file ({exc})") from exc
    if not fs.isOpened():
        raise CameraModelError(f"{path}: not a readable OpenCV FileStorage file")
    try:
        keys = ("image_width", "image_height", "camera_matrix", "distortion_coefficients")
        used: dict[str, str] = {}  # generic key -> the key found in the file

        def where(key: str) -> str:
            return f"{path}: {used.get(key, key)}"

        def node(*names: str) -> Any:
            for name in names:
                n = fs.getNode(name)
                if not n.empty():
                    used[names[-1]] = name
                    return n
            raise CameraModelError(
                f"{path}: missing key '{names[0]}' (expected keys: {', '.join(keys)}; "
                f"optional: distortion_model)"
            )

        def number(*names: str) -> float:
            n = node(*names)
            if not (n.isInt() or n.isReal()):
                raise CameraModelError(f"{where(names[-1])}: expected a number")
            return n.real()

        def matrix(name: str) -> np.ndarray:
            n = node(name)
            if n.isSeq():
                items = [n.at(i) for i in range(n.size())]
                if not all(i.isInt() or i.isReal() for i in items):
                    raise CameraModelError(f"{path}: {name}: expected a sequence of numbers")
                return np.array([i.real() for i in items], dtype=np.float64)
            _check_opencv_matrix(n, f"{path}: {name}")
            m = n.mat()
            if m is None:
                raise CameraModelError(f"{path}: {name}: expected an !!opencv-matrix")
            return np.asarray(m, dtype=np.float64)

        width = number("image_width", "width")
        height = number("image_height", "height")
        k = matrix("camera_matrix")
        if k.shape != (3, 3):
            raise CameraModelError(f"{path}: camera_matrix: expected a 3x3 matrix, got {k.shape}")
        d = matrix("distortion_coefficients")
        if d.ndim == 2 and min(d.shape) > 1:
            raise CameraModelError(
                f"{path}: distortion_coefficients: expected a vector, got shape {d.shape}"
            )
        model = _storage_model(fs, path)
        return CameraModel(*_check_fields(width, height, k, model, d, where))
    except (cv2.error, SystemError) as exc:
        raise CameraModelError(f"{path}: cannot parse OpenCV FileStorage ({exc})") from exc
    finally:
        fs.release()
