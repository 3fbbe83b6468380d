"""L, T and X line crossings from a frame's detected line points.

In undistorted (normalized) image coordinates the field's straight lines are
straight, so per frame: straight lines are found among the line points by
sequential RANSAC (total least squares refit, at least ``MIN_SUPPORT`` points
within ``TOLERANCE_PX`` of the line without a gap over ``GAP_PX`` along it:
the extent of the segment seen), and each pair of
lines at more than ``MIN_ANGLE_DEG`` meets at one point. Where the meeting
point lies relative to each line's extent gives the kind: both lines end
there (within ``END_PX``): **L**; one ends, the other passes: **T**; both pass:
**X**. A line whose end is at the image border may go on out of view: its
crossings are left out, as are meeting points off both extents. The crossing
goes back through the camera model into a raw pixel (``kind`` L/T/X in
line_points.csv). The centre circle's points fit no straight line with enough
support, except along its flattest stretches; what gets through is left to the
problem's robust loss like any other stray point.
"""

from __future__ import annotations

import math

import numpy as np

from ipm.camera import CameraModel

TOLERANCE_PX = 1.5
MIN_SUPPORT = 20
MIN_ANGLE_DEG = 40.0
END_PX = 10.0
BORDER_PX = 12.0
MAX_LINES = 6
GAP_PX = 25.0


def _fit(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre (2,), unit direction (2,)) of the total least squares line through points."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    return centre, vt[0]


def find_lines(
    normalized: np.ndarray, scale: float, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray, float, float, np.ndarray]]:
    """Straight lines among (N, 2) normalized points: (centre, direction, t_min, t_max,
    member indices); ``scale`` = normalized units per pixel."""
    tol = TOLERANCE_PX * scale
    remaining = np.arange(len(normalized))
    lines = []
    for _ in range(MAX_LINES):
        if len(remaining) < MIN_SUPPORT:
            break
        pts = normalized[remaining]
        best = None
        for _ in range(60):
            i, j = rng.choice(len(pts), 2, replace=False)
            d = pts[j] - pts[i]
            norm = math.hypot(*d)
            if norm < 10 * tol:
                continue
            n = np.array([-d[1], d[0]]) / norm
            inliers = np.abs((pts - pts[i]) @ n) <= tol
            if best is None or inliers.sum() > best.sum():
                best = inliers
        if best is None or best.sum() < MIN_SUPPORT:
            break
        for _ in range(2):  # refit on the inliers, take the inliers of the refit
            centre, direction = _fit(pts[best])
            normal = np.array([-direction[1], direction[0]])
            best = np.abs((pts - centre) @ normal) <= tol
        # the segment: the largest run of inliers without a gap over GAP_PX along the
        # line (points of other lines that cross its extension are not part of it)
        members = np.flatnonzero(best)
        t = (pts[members] - centre) @ direction
        order = np.argsort(t)
        t, members = t[order], members[order]
        cuts = np.flatnonzero(np.diff(t) > GAP_PX * scale) + 1
        runs = np.split(np.arange(len(t)), cuts)
        run = max(runs, key=len)
        if len(run) < MIN_SUPPORT:
            break
        members = members[run]
        centre, direction = _fit(pts[members])
        t = (pts[members] - centre) @ direction
        lines.append((centre, direction, float(t.min()), float(t.max()), remaining[members]))
        remaining = np.delete(remaining, members)
    return lines


def frame_crossings(
    pixels: np.ndarray, camera: CameraModel, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) raw pixels and (M,) kinds (L, T, X) of the crossings among one frame's
    (N, 2) raw line points."""
    normalized = camera.undistort(pixels)
    ok = np.all(np.isfinite(normalized), axis=1)
    normalized, raw = normalized[ok], pixels[ok]
    fx = float(camera.camera_matrix[0, 0])
    scale = 1.0 / fx
    lines = find_lines(normalized, scale, rng)
    end = END_PX * scale
    out_pixels, kinds = [], []
    width, height = camera.width, camera.height

    def at_border(index: np.ndarray, t: np.ndarray, which: float) -> bool:
        member = raw[index][np.argmin(np.abs(t - which))]
        return bool(
            member[0] < BORDER_PX or member[0] > width - 1 - BORDER_PX
            or member[1] < BORDER_PX or member[1] > height - 1 - BORDER_PX
        )  # fmt: skip

    for a in range(len(lines)):
        for b in range(a + 1, len(lines)):
            ca, da, a0, a1, ia = lines[a]
            cb, db, b0, b1, ib = lines[b]
            sin = abs(da[0] * db[1] - da[1] * db[0])
            if sin < math.sin(math.radians(MIN_ANGLE_DEG)):
                continue
            # ca + s da = cb + u db
            matrix = np.column_stack([da, -db])
            s, u = np.linalg.solve(matrix, cb - ca)
            roles = []
            for t, lo, hi, centre, direction, index in (
                (s, a0, a1, ca, da, ia), (u, b0, b1, cb, db, ib),
            ):  # fmt: skip
                ts = (normalized[index] - centre) @ direction
                if lo - end <= t <= lo + end:
                    roles.append(None if at_border(index, ts, lo) else "end")
                elif hi - end <= t <= hi + end:
                    roles.append(None if at_border(index, ts, hi) else "end")
                elif lo + end < t < hi - end:
                    roles.append("pass")
                else:
                    roles.append(None)
            if None in roles:
                continue
            kind = {("end", "end"): "L", ("pass", "pass"): "X"}.get(tuple(roles), "T")
            point = ca + s * da
            pixel, valid = camera.project(np.array([[point[0], point[1], 1.0]]))
            if not valid[0]:
                continue
            u_px, v_px = pixel[0]
            if 0 <= u_px <= width - 1 and 0 <= v_px <= height - 1:
                out_pixels.append(pixel[0])
                kinds.append(kind)
    return np.array(out_pixels, dtype=float).reshape(-1, 2), np.array(kinds, dtype="<U4")
