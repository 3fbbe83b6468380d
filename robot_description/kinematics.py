"""The camera pose of the design note, vectorised over frames, with derivatives.

Inputs are torso-relative placements from forward kinematics
(:class:`TorsoKinematics`), the measured IMU orientation and the robot's
placement on the carpet; output is ``R_world_camera`` / ``t_world_camera``
(optical convention). Steps (ipm-model.md, "Camera pose of one frame"):

1. ``R0 = R_world_imu * R_imu_torso`` (``R_torso_imu`` already holds the torso
   offsets); keep roll and pitch, then rotate about world z so the feet
   heading (mean of the two sole x-axis headings) equals ``yaw0``.
2. ``p_world_torso = (x0, y0, 0) - R_world_torso * p_torso_feet``.
3. ``T_world_camera = T_world_torso * T_torso_camera``.

Derivatives are first-order perturbations: a rotation ``R`` moves as
``dR = [phi]x R`` (``phi`` a left perturbation, world frame for world
rotations, torso frame for torso-relative ones); a point moves by ``dp``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) vectors -> (..., 3, 3) cross-product matrices."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def rotation_about(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rodrigues: (..., 3) unit axes and angles [rad] -> (..., 3, 3) rotations."""
    angle = np.asarray(angle, dtype=float)[..., None, None]
    k = skew(axis)
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def rot_z(angle: np.ndarray) -> np.ndarray:
    """(F,) angles [rad] -> (F, 3, 3) rotations about z."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


@dataclass(frozen=True)
class TorsoKinematics:
    """Forward kinematics of F frames, relative to the torso frame.

    ``sole_rotations`` / ``sole_points`` are (2, F, 3, 3) / (2, F, 3) for the
    left and right soles; the sole point includes the config's sole offset.
    The camera rotation is in the optical convention.
    """

    R_torso_imu: np.ndarray  # (F, 3, 3)
    R_torso_camera: np.ndarray  # (F, 3, 3)
    t_torso_camera: np.ndarray  # (F, 3) [m]
    sole_rotations: np.ndarray  # (2, F, 3, 3)
    sole_points: np.ndarray  # (2, F, 3) [m]


@dataclass(frozen=True)
class TorsoKinematicsDerivative:
    """Derivatives of :class:`TorsoKinematics` w.r.t. K offsets (torso frame).

    ``phi_*`` are left rotation perturbations, ``d_*`` point derivatives,
    per offset: (F, K, 3), soles (2, F, K, 3).
    """

    phi_imu: np.ndarray
    phi_camera: np.ndarray
    d_camera: np.ndarray
    phi_soles: np.ndarray
    d_soles: np.ndarray


def _headings(vectors: np.ndarray) -> np.ndarray:
    return np.arctan2(vectors[..., 1], vectors[..., 0])


def camera_pose_chain(
    kinematics: TorsoKinematics,
    R_world_imu: np.ndarray,
    placement: tuple[float, float, float],
    derivative: TorsoKinematicsDerivative | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Camera poses of F frames, and optionally their derivatives.

    Args:
        kinematics: torso-relative FK of the F frames.
        R_world_imu: (F, 3, 3) measured IMU orientations (yaw is ignored).
        placement: feet centre on the carpet (x0 [m], y0 [m], yaw0 [rad]).
        derivative: torso-relative derivatives w.r.t. K offsets, or None.

    Returns:
        ``R_world_camera`` (F, 3, 3), ``t_world_camera`` (F, 3) [m], and the
        (F, K, 6) derivative ``[phi_world_camera, d t_world_camera]`` (world
        frame) or None.
    """
    x0, y0, yaw0 = (float(v) for v in placement)
    R0 = R_world_imu @ np.swapaxes(kinematics.R_torso_imu, -1, -2)
    sole_x = np.einsum("fij,sfj->sfi", R0, kinematics.sole_rotations[..., :, 0])  # (2, F, 3)
    headings = _headings(sole_x)
    sin_sum, cos_sum = np.sin(headings).sum(axis=0), np.cos(headings).sum(axis=0)
    heading = np.arctan2(sin_sum, cos_sum)
    Rz = rot_z(yaw0 - heading)
    R_world_torso = Rz @ R0
    feet = kinematics.sole_points.mean(axis=0)  # (F, 3) torso frame
    t_world_torso = np.array([x0, y0, 0.0]) - np.einsum("fij,fj->fi", R_world_torso, feet)
    R_world_camera = R_world_torso @ kinematics.R_torso_camera
    t_world_camera = t_world_torso + np.einsum(
        "fij,fj->fi", R_world_torso, kinematics.t_torso_camera
    )
    if derivative is None:
        return R_world_camera, t_world_camera, None

    d = derivative
    phi0 = -np.einsum("fij,fkj->fki", R0, d.phi_imu)  # (F, K, 3) world
    # sole x axes move by [phi0 + R0 phi_sole]x a_s
    phi_sole_world = phi0[None] + np.einsum("fij,sfkj->sfki", R0, d.phi_soles)
    d_sole_x = np.cross(phi_sole_world, sole_x[:, :, None, :])  # (2, F, K, 3)
    norm2 = sole_x[..., 0] ** 2 + sole_x[..., 1] ** 2  # (2, F)
    d_heading_s = (
        sole_x[..., 0, None] * d_sole_x[..., 1] - sole_x[..., 1, None] * d_sole_x[..., 0]
    ) / norm2[..., None]  # (2, F, K)
    d_sin = (np.cos(headings)[..., None] * d_heading_s).sum(axis=0)
    d_cos = (-np.sin(headings)[..., None] * d_heading_s).sum(axis=0)
    d_heading = (cos_sum[:, None] * d_sin - sin_sum[:, None] * d_cos) / (sin_sum**2 + cos_sum**2)[
        :, None
    ]  # (F, K)
    phi_torso = np.einsum("fij,fkj->fki", Rz, phi0)
    phi_torso[..., 2] -= d_heading
    feet_world = np.einsum("fij,fj->fi", R_world_torso, feet)
    d_feet = d.d_soles.mean(axis=0)  # (F, K, 3)
    d_t_torso = -np.cross(phi_torso, feet_world[:, None, :]) - np.einsum(
        "fij,fkj->fki", R_world_torso, d_feet
    )
    phi_camera = phi_torso + np.einsum("fij,fkj->fki", R_world_torso, d.phi_camera)
    camera_world = np.einsum("fij,fj->fi", R_world_torso, kinematics.t_torso_camera)
    d_t_camera = (
        d_t_torso
        + np.cross(phi_torso, camera_world[:, None, :])
        + np.einsum("fij,fkj->fki", R_world_torso, d.d_camera)
    )
    return R_world_camera, t_world_camera, np.concatenate([phi_camera, d_t_camera], axis=-1)
