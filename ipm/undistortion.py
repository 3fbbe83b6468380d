"""Undistortion: raw pixels -> normalized coordinates of their rays, exact and fast.

The fast path is a lookup table plus one or two Newton steps on the exact distortion
model, validated when the table is built (lazily on the first call, once per camera):
for plumb_bob a bilinear table over the image plus a margin of ``TABLE_MARGIN_PX``
pixels, for equidistant a linear table of theta(theta_d). Other pixels, and the few
table cells where the fast path is not exact (next to a fold), are solved by the full
Newton iteration. Pixels without a preimage in the distortion's valid domain
(``ipm.distortion``) undistort to NaN.

:func:`undistortion_jacobian` is the derivative of the undistorted coordinates w.r.t.
the intrinsics (implicit differentiation of ``distort(x, y) = ((u - cx) / fx, (v - cy)
/ fy)``), for a calibration that refines them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ipm.distortion import DistortionKernel, EquidistantKernel

TABLE_MARGIN_PX = 32.0
"""Margin [px] around the image covered by the fast undistortion table."""

CHUNK = 16384
"""Points per vectorised block: temporaries stay in cache."""

_TABLE_PIXELS = 4_000_000  # above this image size the table's cells grow: bounded size
_SOLVE_TOL_PX = 1e-9  # residual [px] at which the full Newton iteration has converged
_SOLVE_MAX_ITER = 60
_SOLVE_STALL_ITER = 6  # consecutive iterations of < 2x residual decrease: no solution
_FAST_STEP_TOL_PX = 0.05  # a larger fast-path Newton step means a bad start: solve fully
_TABLE_TOL_PX = 1e-6  # fast-path residual [px] required at the table's test points
_TABLE_MAX_FAILED = 0.005  # fraction of table cells that may fall back to the full solve


@dataclass(frozen=True, eq=False)
class Undistorter:
    """The inverse of one camera's distortion, with its lookup tables built on first use.

    Fields: the distortion ``kernel``, the image size ``width``, ``height`` [px] and the
    pinhole intrinsics ``fx``, ``fy``, ``cx``, ``cy`` [px].
    """

    kernel: DistortionKernel
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def undistort(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) float64 raw pixels -> (N, 2) normalized coordinates; NaN rows where
        a pixel is not finite or has no ray in the valid domain."""
        out = np.empty_like(uv)
        for start in range(0, uv.shape[0], CHUNK):
            stop = start + CHUNK
            x, y = self.undistort_uv(uv[start:stop, 0], uv[start:stop, 1])
            out[start:stop, 0] = x
            out[start:stop, 1] = y
        return out

    def undistort_uv(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) u, v [px] -> (n,) normalized x, y; NaN outside the valid domain.

        Block kernel: no shape checks, call with blocks of about ``CHUNK``.
        """
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            if isinstance(self.kernel, EquidistantKernel):
                return self._undistort_equidistant(u, v)
            return self._undistort_plumb_bob(u, v)

    def solve_full(
        self,
        xt: np.ndarray,
        yt: np.ndarray,
        x0: np.ndarray | None = None,
        y0: np.ndarray | None = None,
        polish: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distorted normalized (xt, yt) -> undistorted (x, y): Newton to convergence.

        Starts at (x0, y0) where given and finite, else at the identity; backtracks when
        the residual grows, and keeps only converged solutions inside the valid domain
        (NaN elsewhere). ``polish``: one more Newton step on every converged solution,
        to the last digits (a start within the tolerance would otherwise stay where it
        is: a solution that moves smoothly with the intrinsics needs that).
        """
        kernel = self.kernel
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
        if polish and solved.any():
            x_out[solved], y_out[solved], _ = _newton_step(
                kernel, x_out[solved], y_out[solved], xt[solved], yt[solved], fx, fy
            )
        if solved.any():
            outside = ~kernel.in_domain(x_out[solved], y_out[solved])
            bad = np.flatnonzero(solved)[outside]
            x_out[bad] = np.nan
            y_out[bad] = np.nan
        return x_out, y_out

    @cached_property
    def plumb_bob_table(self) -> PlumbBobTable:
        """The plumb_bob fast path's table, built and validated on first use."""
        return PlumbBobTable.build(self)

    def _undistort_plumb_bob(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tab = self.plumb_bob_table
        ifx = 1.0 / self.fx
        ify = 1.0 / self.fy
        xt = u * ifx - self.cx * ifx
        yt = v * ify - self.cy * ify
        x, y = tab.initial_guess(u, v)
        for _ in range(tab.newton_steps):
            x, y, step2 = _newton_step(self.kernel, x, y, xt, yt, self.fx, self.fy)
        bad = np.flatnonzero(~(step2 <= _FAST_STEP_TOL_PX**2))
        if bad.size:
            x0, y0 = tab.initial_guess(u[bad], v[bad], tab.start_coefficients)
            x[bad], y[bad] = self.solve_full(xt[bad], yt[bad], x0, y0)
        return x, y

    @cached_property
    def equidistant_table(self) -> EquidistantTable:
        """The equidistant fast path's table, built and validated on first use."""
        return EquidistantTable.build(self.kernel, self.fx, self.fy)

    def _undistort_equidistant(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        kernel = self.kernel
        tab = self.equidistant_table
        xt = (u - self.cx) / self.fx
        yt = (v - self.cy) / self.fy
        theta_d = np.sqrt(xt * xt + yt * yt)
        theta = tab.solve(theta_d)
        far = np.flatnonzero(~(theta_d <= tab.theta_d_max))
        if far.size:
            theta[far] = _solve_theta(kernel, theta_d[far])
        scale = np.divide(np.tan(theta), theta_d, out=np.ones_like(theta), where=theta_d > 0.0)
        scale[np.isnan(theta)] = np.nan
        return xt * scale, yt * scale


def undistortion_jacobian(
    kernel: DistortionKernel, fx: float, fy: float, x: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """(n, 2, 6) d(x, y) / d :data:`~ipm.distortion.INTRINSICS` of the undistorted
    normalized coordinates (n,) x, y of fixed pixels (u, v), with focal lengths fx, fy
    [px]: [1/px] for fx, fy, cx, cy, [1] for k1, k2.

    The pixel's distorted target t = ((u - cx) / fx, (v - cy) / fy) equals distort(x, y)
    (the undistortion converged), so d(x, y) = J^-1 (dt - d distort / d k dk) with J the
    distortion's Jacobian at (x, y).
    """
    xd, yd, a, b, d = kernel.jacobian(x, y)
    target = np.zeros(np.shape(x) + (2, 6))  # dt / d intrinsics, minus the coefficients'
    target[..., 0, 0] = -xd / fx
    target[..., 1, 1] = -yd / fy
    target[..., 0, 2] = -1.0 / fx
    target[..., 1, 3] = -1.0 / fy
    target[..., :, 4:] = -kernel.coefficient_jacobian(x, y)
    det = (a * d - b * b)[..., None]
    out = np.empty_like(target)
    out[..., 0, :] = (d[..., None] * target[..., 0, :] - b[..., None] * target[..., 1, :]) / det
    out[..., 1, :] = (a[..., None] * target[..., 1, :] - b[..., None] * target[..., 0, :]) / det
    return out


def _newton_step(
    kernel: DistortionKernel,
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
class PlumbBobTable:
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
    def build(undistorter: Undistorter) -> PlumbBobTable:
        nodes: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        tried: list[tuple[float, int, PlumbBobTable]] = []
        # big images get coarser cells: the table stays ~_TABLE_PIXELS / 16 cells (the
        # validation keeps it exact; inexact cells fall back to the full solve)
        grow = max(1.0, math.sqrt(undistorter.width * undistorter.height / _TABLE_PIXELS))
        for rank, (base_step, newton_steps) in enumerate(PlumbBobTable.CANDIDATES):
            step = base_step * grow
            if step not in nodes:
                nodes[step] = PlumbBobTable._solve_nodes(undistorter, step)
            table = PlumbBobTable._from_nodes(undistorter, step, newton_steps, *nodes[step])
            failed = table._validate(undistorter)
            if failed <= _TABLE_MAX_FAILED:
                return table
            tried.append((failed, rank, table))
        return min(tried, key=lambda item: item[:2])[2]

    @staticmethod
    def _grid(undistorter: Undistorter, step: float) -> tuple[float, float, int, int]:
        u0 = -0.5 - TABLE_MARGIN_PX
        v0 = -0.5 - TABLE_MARGIN_PX
        cells_u = math.ceil((undistorter.width + 2 * TABLE_MARGIN_PX) / step)
        cells_v = math.ceil((undistorter.height + 2 * TABLE_MARGIN_PX) / step)
        return u0, v0, cells_u, cells_v

    @staticmethod
    def _solve_nodes(undistorter: Undistorter, step: float) -> tuple[np.ndarray, np.ndarray]:
        """(cells_v + 1, cells_u + 1) undistorted x and y at the table's nodes."""
        u0, v0, cells_u, cells_v = PlumbBobTable._grid(undistorter, step)
        gu, gv = np.meshgrid(u0 + step * np.arange(cells_u + 1), v0 + step * np.arange(cells_v + 1))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            x, y = undistorter.solve_full(
                ((gu - undistorter.cx) / undistorter.fx).ravel(),
                ((gv - undistorter.cy) / undistorter.fy).ravel(),
            )
        return x.reshape(gu.shape), y.reshape(gu.shape)

    @staticmethod
    def _from_nodes(
        undistorter: Undistorter, step: float, newton_steps: int, x: np.ndarray, y: np.ndarray
    ) -> PlumbBobTable:
        u0, v0, cells_u, cells_v = PlumbBobTable._grid(undistorter, step)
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
        return PlumbBobTable(
            step,
            newton_steps,
            -u0 / step + 1.0,
            -v0 / step + 1.0,
            cells_u,
            cells_v,
            tuple(coefficients),
            tuple(c.copy() for c in coefficients),
        )

    def _validate(self, undistorter: Undistorter) -> float:
        """NaN the cells whose fast path is not exact; return their fraction of known cells."""
        frac = np.array([0.5, 0.25, 0.75, 0.25, 0.75])
        frac_v = np.array([0.5, 0.25, 0.25, 0.75, 0.75])
        iu, iv = np.meshgrid(np.arange(self.cells_u), np.arange(self.cells_v))
        u = (iu.ravel()[:, None] + 1.0 + frac - self.origin) * self.step
        v = (iv.ravel()[:, None] + 1.0 + frac_v - self.origin_v) * self.step
        u, v = u.ravel(), v.ravel()
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            xt = (u - undistorter.cx) / undistorter.fx
            yt = (v - undistorter.cy) / undistorter.fy
            x, y = self.initial_guess(u, v)
            for _ in range(self.newton_steps):
                x, y, _ = _newton_step(
                    undistorter.kernel, x, y, xt, yt, undistorter.fx, undistorter.fy
                )
            xd, yd = undistorter.kernel.distort(x, y)
            err = np.hypot((xd - xt) * undistorter.fx, (yd - yt) * undistorter.fy)
            inside = undistorter.kernel.in_domain(x, y)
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
class EquidistantTable:
    """Linear lookup table theta(theta_d) plus one Newton step in theta."""

    kernel: EquidistantKernel
    theta_d_nodes: np.ndarray
    theta_nodes: np.ndarray
    theta_d_max: float

    @staticmethod
    def build(kernel: EquidistantKernel, fx: float, fy: float) -> EquidistantTable:
        # stop where the fold makes theta(theta_d) too steep for one Newton step
        theta = np.linspace(0.0, kernel.theta_max, 4001)
        steep = kernel.dtheta_d(theta) < 0.1
        theta_end = theta[max(int(np.argmax(steep)) - 1, 1)] if steep.any() else theta[-1]
        theta_d_end = float(kernel.theta_d(np.array(min(theta_end, kernel.theta_max - 1e-9))))
        f = max(fx, fy)
        nodes = 1025
        while True:
            theta_d = np.linspace(0.0, theta_d_end, nodes)
            table = EquidistantTable(kernel, theta_d, _solve_theta(kernel, theta_d), theta_d_end)
            mid = 0.5 * (theta_d[1:] + theta_d[:-1])
            err = np.abs(kernel.theta_d(table.solve(mid)) - mid) * f
            if np.all(err <= _TABLE_TOL_PX) or nodes > 65536:
                ok = err <= _TABLE_TOL_PX
                limit = theta_d_end if ok.all() else float(theta_d[int(np.argmin(ok))])
                return EquidistantTable(kernel, theta_d, table.theta_nodes, limit)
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


def _solve_theta(kernel: EquidistantKernel, theta_d: np.ndarray) -> np.ndarray:
    """theta [rad] with theta_d(theta) = theta_d, safeguarded Newton; NaN out of range."""
    target = np.asarray(theta_d, dtype=np.float64)
    ok = np.isfinite(target) & (target >= 0.0) & (target < kernel.theta_d_max)
    t = target[ok]
    lo = np.zeros_like(t)
    hi = np.full_like(t, kernel.theta_max)
    theta = np.minimum(t, 0.5 * kernel.theta_max)
    for _ in range(_SOLVE_MAX_ITER):
        f = kernel.theta_d(theta) - t
        below = f < 0.0
        lo = np.where(below, theta, lo)
        hi = np.where(below, hi, theta)
        step = f / kernel.dtheta_d(theta)
        newton = theta - step
        inside = (newton > lo) & (newton < hi)
        theta = np.where(inside, newton, 0.5 * (lo + hi))
        if np.all((np.abs(step) <= 1e-15 * (1.0 + t)) | (hi - lo <= 1e-15 * (1.0 + t))):
            break
    out = np.full(target.shape, np.nan)
    out[ok] = theta
    return out
