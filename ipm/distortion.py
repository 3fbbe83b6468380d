"""The lens distortion models and their kernels: distortion and its Jacobian.

Distortion maps normalized image coordinates (x, y) = (X / Z, Y / Z) of the optical
camera frame (z forward, x right, y down) to distorted normalized coordinates
(xd, yd); the camera matrix then gives raw pixels.

Models (``distortion_model``):

- ``plumb_bob``: OpenCV's standard model, coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6]]``
  (4, 5 or 8 numbers, the 8-number form being OpenCV's rational model; an empty list
  means no distortion). Aliases: ``radtan``, ``pinhole``, ``rational_polynomial``.
- ``equidistant``: ``cv2.fisheye``, coefficients ``k1 k2 k3 k4``. Alias: ``fisheye``.

Valid domain: the distortion map is only invertible where it is injective. For
plumb_bob that is the disc ``r = |(x, y)| < r_fold`` where the radial map
``r * radial(r)`` stops increasing (k1 = -0.3 alone: r_fold = 1.054, i.e. distorted
radius 0.703 in normalized units), and where the Jacobian determinant stays positive;
for equidistant it is ``theta < min(pi / 2, theta_fold)``. Each kernel knows its
domain (``in_domain``) and the distorted radius beyond which nothing maps
(``beyond_reach``); ``ipm.undistortion`` inverts the map inside it.

Derivatives w.r.t. the intrinsics (a calibration that refines them): each kernel's
``coefficient_jacobian`` (w.r.t. k1, k2) and :func:`pixel_jacobian`, the projection's
derivative w.r.t. :data:`INTRINSICS`.
"""

from __future__ import annotations

import math

import numpy as np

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
#: The intrinsics a calibration may refine, in the order of every intrinsics Jacobian:
#: focal lengths and principal point [px], the first two radial coefficients (both models).
INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2")


class PlumbBobKernel:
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

    def coefficient_jacobian(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(n, 2, 2) d(xd, yd) / d(k1, k2) at normalized (n,) x, y."""
        r2 = x * x + y * y
        per_k1 = r2
        per_k2 = r2 * r2
        if self.rational:
            den = 1.0 + r2 * (self.k4 + r2 * (self.k5 + r2 * self.k6))
            per_k1 = per_k1 / den
            per_k2 = per_k2 / den
        return _radial_columns(x, y, per_k1, per_k2)

    def beyond_reach(self, xt: np.ndarray, yt: np.ndarray) -> np.ndarray:
        """True where distorted (xt, yt) certainly has no preimage in the domain."""
        return xt * xt + yt * yt > self.reach * self.reach

    def in_domain(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where (x, y) lies inside the injective region (before the radial fold)."""
        r2 = x * x + y * y
        inside = r2 < self.r_fold * self.r_fold
        _, _, a, b, d = self.jacobian(x, y)
        return inside & (a * d - b * b > 0.0)


class EquidistantKernel:
    """cv2.fisheye: theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)."""

    def __init__(self, coefficients: np.ndarray) -> None:
        self.k1, self.k2, self.k3, self.k4 = (float(c) for c in coefficients)
        theta = np.linspace(0.0, math.pi / 2.0, 20001)
        bad = ~(self.dtheta_d(theta) > 0.0)
        self.theta_max = float(theta[max(int(np.argmax(bad)) - 1, 0)]) if bad.any() else math.pi / 2
        self.theta_d_max = float(self.theta_d(np.array(self.theta_max)))

    def _poly(self, t2: np.ndarray) -> np.ndarray:
        return 1.0 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4)))

    def theta_d(self, theta: np.ndarray) -> np.ndarray:
        """Distorted angle theta_d(theta) [rad]."""
        return theta * self._poly(theta * theta)

    def dtheta_d(self, theta: np.ndarray) -> np.ndarray:
        """d theta_d / d theta at ``theta`` [rad]."""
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
            g = (self.dtheta_d(theta) / (1.0 + r * r) - s) / (r * r)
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

    def coefficient_jacobian(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(n, 2, 2) d(xd, yd) / d(k1, k2) at normalized (n,) x, y: the scale theta_d / r
        moves by theta^3 / r and theta^5 / r."""
        r = np.sqrt(x * x + y * y)
        theta = np.arctan(r)
        ratio = np.divide(theta, r, out=np.ones_like(r), where=r > 0.0)  # theta / r -> 1
        t2 = theta * theta
        return _radial_columns(x, y, t2 * ratio, t2 * t2 * ratio)

    def beyond_reach(self, xt: np.ndarray, yt: np.ndarray) -> np.ndarray:
        """True where distorted (xt, yt) has no preimage below theta_max."""
        return ~(np.sqrt(xt * xt + yt * yt) < self.theta_d_max)

    def in_domain(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where the ray's angle to the optical axis is below theta_max."""
        return np.arctan(np.sqrt(x * x + y * y)) < self.theta_max


DistortionKernel = PlumbBobKernel | EquidistantKernel


def _radial_columns(
    x: np.ndarray, y: np.ndarray, per_k1: np.ndarray, per_k2: np.ndarray
) -> np.ndarray:
    """(n, 2, 2) [[x, x], [y, y]] times the radial scale's derivatives (per k1, per k2)."""
    out = np.empty(np.shape(x) + (2, 2))
    out[..., 0, 0] = x * per_k1
    out[..., 1, 0] = y * per_k1
    out[..., 0, 1] = x * per_k2
    out[..., 1, 1] = y * per_k2
    return out


def pixel_jacobian(
    kernel: DistortionKernel, fx: float, fy: float, x: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """(n, 2, 6) d pixel / d :data:`INTRINSICS` of the projection of normalized (n,) x, y,
    pixel = (fx xd + cx, fy yd + cy): [px/px] for fx, fy, cx, cy, [px] for k1, k2."""
    xd, yd = kernel.distort(x, y)
    out = np.zeros(np.shape(x) + (2, 6))
    out[..., 0, 0] = xd
    out[..., 1, 1] = yd
    out[..., 0, 2] = 1.0
    out[..., 1, 3] = 1.0
    per_k = kernel.coefficient_jacobian(x, y)
    out[..., 0, 4:] = fx * per_k[..., 0, :]
    out[..., 1, 4:] = fy * per_k[..., 1, :]
    return out


def distortion_kernel(model: str, coefficients: np.ndarray) -> DistortionKernel:
    """The kernel of a canonical ``model`` name with its (n,) ``coefficients``."""
    if model == EQUIDISTANT:
        return EquidistantKernel(coefficients)
    return PlumbBobKernel(coefficients)
