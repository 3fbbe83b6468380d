"""Batch pixel <-> ground-plane mapping for many camera poses at once.

F camera poses ``R_world_camera (F, 3, 3)`` (optical camera frame to world) and
``t_world_camera (F, 3)`` [m] (camera origin in world); N pixels or rays, each with
``pose_index (N,)`` into F. The ground is the plane z = ``height`` [m] in world (0 for
field marks and markers, the ball radius for the ball), ``height`` a float or (N,).

A ray ``d_W = R_world_camera @ ray_camera`` from ``c = t_world_camera`` hits the plane
at ``c + s d_W`` with ``s = (height - c_z) / d_z``. Where ``s <= 0`` (the plane is
behind the camera: at or above the horizon), ``d_z == 0`` or anything is non-finite,
the ray misses: batch functions return a NaN row and ``valid = False``, single-point
functions raise ``RayMissesGroundError``. Points on the plane have z = height exactly.

Batch functions also accept a single pose as (3, 3) and (3,) (F = 1). Rotations are
checked to be orthonormal (to 1e-6); non-finite pixels or rays give invalid rows, while
non-finite poses or heights raise ``IpmInputError``. Work is done in cache-sized blocks
of vectorised numpy, with no Python loop over points.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ipm.camera import CameraModel
from ipm.exceptions import IpmInputError, RayMissesGroundError
from ipm.undistortion import CHUNK

_ROTATION_TOL = 1e-6  # max |R^T R - I| accepted as a rotation


def _float_array(values: object, name: str) -> np.ndarray:
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise IpmInputError(f"{name}: expected an array of numbers ({exc})") from exc


def _poses(R_world_camera: np.ndarray, t_world_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 3) rotations and (F, 3) translations, checked; a single (3, 3), (3,) is F = 1."""
    R = _float_array(R_world_camera, "R_world_camera")
    t = _float_array(t_world_camera, "t_world_camera")
    if R.shape == (3, 3):
        R = R[None]
    if t.shape == (3,):
        t = t[None]
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise IpmInputError(f"R_world_camera: expected shape (F, 3, 3), got {R.shape}")
    if t.shape != (R.shape[0], 3):
        raise IpmInputError(
            f"t_world_camera: expected shape ({R.shape[0]}, 3) to match R_world_camera, "
            f"got {t.shape}"
        )
    for name, arr in (("R_world_camera", R), ("t_world_camera", t)):
        bad = ~np.isfinite(arr).reshape(arr.shape[0], -1).all(axis=1)
        if bad.any():
            raise IpmInputError(f"{name}[{int(np.argmax(bad))}]: non-finite value")
    dev = np.abs(np.einsum("fji,fjk->fik", R, R) - np.eye(3)).max(axis=(1, 2))
    dev = np.maximum(dev, np.abs(np.linalg.det(R) - 1.0))
    if (dev > _ROTATION_TOL).any():
        f = int(np.flatnonzero(dev > _ROTATION_TOL)[0])
        raise IpmInputError(
            f"R_world_camera[{f}]: not a rotation matrix (|R^T R - I| or |det - 1| = {dev[f]:.2e})"
        )
    return R, t


def _pose_index(pose_index: np.ndarray | Sequence[int], n: int, n_poses: int) -> np.ndarray:
    idx = np.asarray(pose_index)
    if idx.shape != (n,):
        raise IpmInputError(f"pose_index: expected shape ({n},), got {idx.shape}")
    if n and not np.issubdtype(idx.dtype, np.integer):
        raise IpmInputError(f"pose_index: expected integers, got dtype {idx.dtype}")
    idx = idx.astype(np.intp, copy=False)
    if n and (idx.min() < 0 or idx.max() >= n_poses):
        bad = int(np.flatnonzero((idx < 0) | (idx >= n_poses))[0])
        raise IpmInputError(
            f"pose_index[{bad}] = {int(idx[bad])} is out of range for {n_poses} poses"
        )
    return idx


def _heights(height: float | np.ndarray, n: int) -> np.ndarray:
    """(N,) or () float64 heights [m], finite."""
    h = _float_array(height, "height")
    if h.shape not in ((), (n,)):
        raise IpmInputError(f"height: expected a float or shape ({n},), got {h.shape}")
    if not np.isfinite(h).all():
        raise IpmInputError("height: non-finite value")
    return h


def _points(values: np.ndarray, dim: int, name: str) -> np.ndarray:
    arr = _float_array(values, name)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise IpmInputError(f"{name}: expected shape (N, {dim}), got {arr.shape}")
    return arr


def _pose_columns(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(12, F) contiguous rows R00..R22, t0..t2, for fast per-block gathers."""
    return np.ascontiguousarray(np.concatenate([R.reshape(-1, 9), t], axis=1).T)


def _intersect_block(
    columns: np.ndarray,
    idx: np.ndarray,
    rx: np.ndarray,
    ry: np.ndarray,
    rz: np.ndarray | None,
    h: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:
    """Intersect a block of camera rays (rx, ry, rz; rz None means 1) with the plane.

    ``columns`` from ``_pose_columns``. Writes (n, 3) points [m] into ``out`` (NaN where
    missed) and returns (n,) valid.
    """
    single = columns.shape[1] == 1

    def pick(k: int) -> np.ndarray | float:
        return float(columns[k, 0]) if single else columns[k].take(idx)

    def world(row: int) -> np.ndarray:
        d = pick(3 * row) * rx
        d += pick(3 * row + 1) * ry
        d += pick(3 * row + 2) if rz is None else pick(3 * row + 2) * rz
        return d

    s = (h - pick(11)) / world(2)
    valid = s > 0.0
    valid &= np.isfinite(s)
    s[~valid] = np.nan
    for row in (0, 1):
        p = world(row)
        p *= s
        p += pick(9 + row)
        out[:, row] = p
    out[:, 2] = np.where(valid, h, np.nan)
    return valid


def rays_to_ground(
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    rays_camera: np.ndarray,
    pose_index: np.ndarray | Sequence[int],
    height: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Intersect camera-frame rays with the plane z = height.

    Args:
        R_world_camera: (F, 3, 3) rotations, optical camera frame -> world.
        t_world_camera: (F, 3) camera origins in world [m].
        rays_camera: (N, 3) ray directions in the optical camera frame (any length).
        pose_index: (N,) int, the pose of each ray.
        height: plane height [m], float or (N,).

    Returns:
        points (N, 3) world [m], NaN rows where the ray misses; valid (N,) bool.
    """
    rays = _points(rays_camera, 3, "rays_camera")
    return _intersect_chunks(
        R_world_camera, t_world_camera, len(rays), pose_index, height,
        lambda sl: (rays[sl, 0], rays[sl, 1], rays[sl, 2]),
    )  # fmt: skip


def _intersect_chunks(
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    n: int,
    pose_index: np.ndarray | Sequence[int],
    height: float | np.ndarray,
    rays: Callable[[slice], tuple[np.ndarray, np.ndarray, np.ndarray | None]],
) -> tuple[np.ndarray, np.ndarray]:
    """Intersect n rays, produced chunk by chunk by ``rays(slice)``, with the plane."""
    R, t = _poses(R_world_camera, t_world_camera)
    idx = _pose_index(pose_index, n, R.shape[0])
    h = _heights(height, n)
    columns = _pose_columns(R, t)
    points = np.empty((n, 3))
    valid = np.empty(n, dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for start in range(0, n, CHUNK):
            sl = slice(start, start + CHUNK)
            hb = h if h.ndim == 0 else h[sl]
            rx, ry, rz = rays(sl)
            valid[sl] = _intersect_block(columns, idx[sl], rx, ry, rz, hb, points[sl])
    return points, valid


def pixels_to_ground(
    camera: CameraModel,
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    pixels: np.ndarray,
    pose_index: np.ndarray | Sequence[int],
    height: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Raw (distorted) pixels -> ground points, for many poses at once.

    Args:
        camera: intrinsics of the raw image.
        R_world_camera: (F, 3, 3); t_world_camera: (F, 3) [m].
        pixels: (N, 2) raw pixels (u, v); non-finite pixels give invalid rows.
        pose_index: (N,) int into F.
        height: plane height [m], float or (N,).

    Returns:
        points (N, 3) world [m], NaN where the ray misses the plane or the pixel has no
        ray in the camera's valid domain; valid (N,) bool.
    """
    uv = _points(pixels, 2, "pixels")
    return _intersect_chunks(
        R_world_camera, t_world_camera, len(uv), pose_index, height,
        lambda sl: (*camera._undistort_uv(uv[sl, 0], uv[sl, 1]), None),
    )  # fmt: skip


def pixel_to_ground(
    camera: CameraModel,
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    pixel: Sequence[float] | np.ndarray,
    height: float = 0.0,
) -> np.ndarray:
    """One raw pixel (2,) seen from one pose (3, 3), (3,) -> (3,) ground point [m].

    Raises ``RayMissesGroundError`` (naming pixel and height) if the ray does not hit
    the plane in front of the camera, ``UndistortionError`` if the pixel has no ray.
    """
    uv = _float_array(pixel, "pixel")
    if uv.shape != (2,):
        raise IpmInputError(f"pixel: expected shape (2,), got {uv.shape}")
    R = _float_array(R_world_camera, "R_world_camera")
    if R.shape != (3, 3):
        raise IpmInputError(f"R_world_camera: expected shape (3, 3), got {R.shape}")
    if np.asarray(t_world_camera).shape != (3,):
        raise IpmInputError(
            f"t_world_camera: expected shape (3,), got {np.asarray(t_world_camera).shape}"
        )
    h = _heights(height, 1)
    if h.ndim != 0:
        raise IpmInputError(f"height: expected a float, got shape {h.shape}")
    x, y = camera.undistort_pixel(uv)
    points, valid = rays_to_ground(R, t_world_camera, [[x, y, 1.0]], [0], float(h))
    if not valid[0]:
        raise RayMissesGroundError(
            f"pixel ({uv[0]:.3f}, {uv[1]:.3f}): its ray does not hit the plane "
            f"z = {float(h):.4f} m in front of the camera (at or above the horizon)"
        )
    return points[0]


def ground_to_pixels(
    camera: CameraModel,
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    points_world: np.ndarray,
    pose_index: np.ndarray | Sequence[int],
) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) [m] -> raw pixels (N, 2) and (N,) valid.

    Each point is seen from its pose ``pose_index (N,)`` into ``R_world_camera (F, 3, 3)``,
    ``t_world_camera (F, 3)``. Invalid rows (behind the camera, or beyond the
    distortion model's fold, where a pixel would undistort to another ray) are NaN.
    """
    R, t = _poses(R_world_camera, t_world_camera)
    p = _points(points_world, 3, "points_world")
    idx = _pose_index(pose_index, p.shape[0], R.shape[0])
    # p_camera = R^T (p_world - t)
    points_camera = np.einsum("nji,nj->ni", R[idx], p - t[idx])
    pixels, valid = camera.project(points_camera)
    with np.errstate(divide="ignore", invalid="ignore"):
        normalized = points_camera[:, :2] / points_camera[:, 2:3]
    folded = valid & ~camera.in_valid_domain(np.where(valid[:, None], normalized, 0.0))
    pixels[folded] = np.nan
    return pixels, valid & ~folded


def ground_point_jacobian(
    R_world_camera: np.ndarray,
    t_world_camera: np.ndarray,
    rays_camera: np.ndarray,
    pose_index: np.ndarray | Sequence[int],
    height: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points and their derivative with respect to the camera pose.

    The 6 pose coordinates are ``[omega, dt]``: a small world-frame rotation applied as
    ``R_world_camera <- exp([omega]x) R_world_camera`` [rad] and a world-frame shift of
    ``t_world_camera`` [m]. With P = I - d e_z^T / d_z (projection onto the plane along
    the ray d), ``dp/domega = -P [p - c]x`` and ``dp/ddt = P``.

    Args: as ``rays_to_ground``.

    Returns:
        points (N, 3) [m]; dpoint_dpose (N, 3, 6) [m/rad | m/m]; valid (N,). Invalid
        rows are NaN.
    """
    R, t = _poses(R_world_camera, t_world_camera)
    points, valid = rays_to_ground(R, t, rays_camera, pose_index, height)
    rays = _points(rays_camera, 3, "rays_camera")
    idx = _pose_index(pose_index, rays.shape[0], R.shape[0])
    d = np.einsum("nij,nj->ni", R[idx], rays)
    with np.errstate(invalid="ignore", divide="ignore"):
        proj = np.eye(3) - d[:, :, None] * (np.array([0.0, 0.0, 1.0]) / d[:, 2:3])[:, None, :]
    v = points - t[idx]  # p - c
    skew = np.zeros((v.shape[0], 3, 3))
    skew[:, 0, 1], skew[:, 0, 2] = -v[:, 2], v[:, 1]
    skew[:, 1, 0], skew[:, 1, 2] = v[:, 2], -v[:, 0]
    skew[:, 2, 0], skew[:, 2, 1] = -v[:, 1], v[:, 0]
    jac = np.concatenate([-proj @ skew, proj], axis=2)
    jac[~valid] = np.nan
    return points, jac, valid
