"""The robot model: a URDF in Pinocchio, with the offsets as virtual joints.

``RobotModel`` holds two Pinocchio models of one URDF: ``plain_model`` (the
URDF as written) and ``model`` (with one virtual joint per offset, revolute for
an angle and prismatic for a camera position offset, see
:mod:`robot_description.virtual_joints`). Joint values are addressed by
URDF joint name through ``idx_q`` (``continuous`` joints take cos/sin).
"""

from __future__ import annotations

import logging
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from robot_description.config import RobotConfig, resolve_config, validate_config
from robot_description.exceptions import JointVectorError, UnknownNameError, UrdfParseError
from robot_description.kinematics import (
    TorsoKinematics,
    TorsoKinematicsDerivative,
    camera_pose_chain,
    rotation_about,
)
from robot_description.offsets import check_offset_names
from robot_description.urdf import UrdfTree, read_urdf
from robot_description.virtual_joints import ADDED_IMU_LINK, augmented_urdf

#: Fixed rotation from a body-convention camera frame (x fwd, z up) to optical.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _build(urdf_text: str, source: str) -> pin.Model:
    """A Pinocchio model of URDF text (kinematics and inertias; meshes are never opened).

    urdfdom (inside Pinocchio) writes its messages to file descriptor 2 from
    C++, past ``sys.stderr``, and some of its errors (a mass that is not a
    number) still give a model. So fd 2 is redirected to a temporary file
    during the build: any ``Error:`` becomes one :class:`UrdfParseError`
    naming ``source`` (and the line, when ``source`` is the file of this text);
    the rest (warnings) is logged at debug.
    """
    log = logging.getLogger(__name__)
    failure = None
    sys.stderr.flush()  # what Python wrote before belongs on the terminal
    with tempfile.TemporaryFile() as captured:
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)
        try:
            model = pin.buildModelFromXML(urdf_text)
        except (RuntimeError, ValueError) as error:
            model, failure = None, str(error)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        chatter = captured.read().decode("utf-8", errors="replace")
    # messages look like "Error:   <what>\n         at line 380 in .../link.cpp" (C++ lines: dropped)
    errors, others = [], []
    for raw in chatter.splitlines():
        line = " ".join(raw.split())
        if line.startswith("Error:"):
            errors.append(line.removeprefix("Error:").strip())
        elif line and not (line.startswith("at line ") and errors):
            others.append(line)
    if others:
        log.debug("urdfdom on %s: %s", source, "; ".join(others))
    if not errors and model is not None:
        return model
    detail = "; ".join(errors) if errors else failure
    line_number = None
    path = Path(source)
    if not source.endswith(".xacro") and path.is_file():
        # the text is this file's as written (an expanded xacro's lines are not the file's);
        # urdfdom names the bad value or element in [brackets]: find it in the file
        for name in re.findall(r"\[([^\]\s]+)\]", detail or ""):
            hits = [i for i, text in enumerate(urdf_text.splitlines(), 1) if f'="{name}"' in text]
            if len(hits) == 1:
                line_number = hits[0]
                break
    raise UrdfParseError(source, f"urdfdom cannot load the URDF: {detail}", line=line_number)


def camera_key(index: int) -> str:
    """The placement key of camera ``index`` in :meth:`RobotModel._forward`'s output."""
    return "camera" if index == 0 else f"camera#{index}"


@dataclass(frozen=True)
class CameraPoses:
    """Camera poses of F frames: ``R_world_camera`` (F, 3, 3), ``t_world_camera`` (F, 3) [m]."""

    R_world_camera: np.ndarray
    t_world_camera: np.ndarray


class RobotModel:
    """A robot's kinematics with offset virtual joints.

    Args:
        config: the robot config (roles of frames and joints).
        offsets: the offset set, e.g. ``("torso_roll", "neck_yaw")``; default the config's.
    """

    def __init__(self, config: RobotConfig, offsets: Sequence[str] | None = None) -> None:
        self.config = config
        self.offsets: tuple[str, ...] = check_offset_names(
            config.offsets if offsets is None else offsets
        )
        self.urdf_text, robot = read_urdf(config.urdf)
        self.tree = UrdfTree.from_element(robot, str(config.urdf))
        if config.imu_frame is None and ADDED_IMU_LINK in self.tree.links:
            # a URDF exported by ipmcal: its IMU link carries the torso calibration
            config = replace(config, imu_frame=ADDED_IMU_LINK)
            self.config = config
        validate_config(config, self.tree)
        self.plain_model = _build(self.urdf_text, str(config.urdf))
        augmented, self.sites, self.imu_frame = augmented_urdf(
            robot, config, self.tree, self.offsets
        )
        self.augmented_urdf_text = ET.tostring(augmented, encoding="unicode")
        self.model = _build(self.augmented_urdf_text, f"{config.urdf} (augmented)")
        self.data = self.model.createData()
        self.joint_names: tuple[str, ...] = tuple(
            name for name in self.plain_model.names[1:] if self.plain_model.existJointName(name)
        )
        self._virtual_ids = [self._joint_id(site.virtual_joint) for site in self.sites]
        specs = config.camera_specs
        #: the cameras' names, in config order (index = a frame's camera index)
        self.camera_names: tuple[str, ...] = tuple(c.name for c in specs)
        self._frame_ids = {
            "torso": self.frame_id(config.torso_frame),
            "imu": self.frame_id(self.imu_frame),
            "camera": self.frame_id(specs[0].frame),
            "left": self.frame_id(config.sole_frames[0]),
            "right": self.frame_id(config.sole_frames[1]),
        }
        for i, spec in enumerate(specs[1:], 1):
            self._frame_ids[camera_key(i)] = self.frame_id(spec.frame)
        self._sole_offset = np.asarray(config.sole_offset, dtype=float)
        self._R_camera_optical_all = [
            np.eye(3) if c.convention == "optical" else R_BODY_OPTICAL for c in specs
        ]
        self._R_camera_optical = self._R_camera_optical_all[0]

    @classmethod
    def load(
        cls,
        robot: str | Path,
        config: str | Path | None = None,
        offsets: Sequence[str] | None = None,
    ) -> RobotModel:
        """A model from a URDF path or bundled name, and an optional config file."""
        return cls(resolve_config(robot, config), offsets)

    # -- names ---------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of a link/frame name (raises with close names)."""
        # a link's BODY frame: a joint of the same name (a joint renamed 'l_sole') has a
        # JOINT frame too, and getFrameId(name) then fails with "Several frames match"
        if self.model.existFrame(name, pin.FrameType.BODY):
            return self.model.getFrameId(name, pin.FrameType.BODY)
        if not self.model.existFrame(name):
            valid = [f.name for f in self.model.frames if not f.name.startswith("ipmcal_offset__")]
            raise UnknownNameError("frame", name, valid)
        return self.model.getFrameId(name)

    def _joint_id(self, name: str) -> int:
        # getJointId returns njoints for unknown names instead of raising
        if not self.model.existJointName(name):
            raise UnknownNameError("joint", name, self.joint_names)
        return self.model.getJointId(name)

    # -- configurations ------------------------------------------------------
    def configuration(
        self,
        joints: Mapping[str, np.ndarray | float],
        offsets: np.ndarray | Sequence[float] | None = None,
        *,
        where: str = "joints",
    ) -> np.ndarray:
        """Configuration vectors (F, nq) of the augmented model.

        Args:
            joints: URDF joint name -> (F,) positions [rad or m]; joints the
                robot config fixes may be missing. Unknown names are an error.
            offsets: (K,) offset values [rad], lengths [m], in the order of
                ``self.offsets`` (default zeros).
        """
        unknown = sorted(set(joints) - set(self.joint_names))
        if unknown:
            raise UnknownNameError("joint", unknown[0], self.joint_names, where=where)
        values = {**self.config.fixed_joints, **joints}
        missing = [name for name in self.joint_names if name not in values]
        if missing:
            raise JointVectorError(
                f"{where}: missing joint(s) {missing}; give them or fix them with "
                "fixed_joints in the robot config"
            )
        columns = {
            name: np.atleast_1d(np.asarray(values[name], dtype=float)) for name in self.joint_names
        }
        n_frames = max(len(c) for c in columns.values())
        q = np.tile(pin.neutral(self.model), (n_frames, 1))
        for name, column in columns.items():
            if column.ndim != 1 or len(column) not in (1, n_frames):
                raise JointVectorError(
                    f"{where}: joint '{name}' has {column.shape} values, expected ({n_frames},)"
                )
            if not np.all(np.isfinite(column)):
                raise JointVectorError(f"{where}: joint '{name}' has non-finite values")
            self._set(q, self._joint_id(name), column)
        offset_values = np.zeros(len(self.sites)) if offsets is None else np.asarray(offsets, float)
        if offset_values.shape != (len(self.sites),) or not np.all(np.isfinite(offset_values)):
            raise JointVectorError(
                f"offsets: expected {len(self.sites)} finite values for {list(self.offsets)}, "
                f"got {offset_values.tolist()}"
            )
        for joint_id, value in zip(self._virtual_ids, offset_values, strict=True):
            self._set(q, joint_id, np.full(n_frames, value))
        return q

    def _set(self, q: np.ndarray, joint_id: int, values: np.ndarray) -> None:
        joint = self.model.joints[joint_id]
        if joint.nq == 2:  # continuous joint: (cos, sin)
            q[:, joint.idx_q] = np.cos(values)
            q[:, joint.idx_q + 1] = np.sin(values)
        else:
            q[:, joint.idx_q] = values

    # -- forward kinematics (Pinocchio, frame by frame) ---------------------
    def frame_placement(self, q: np.ndarray, frame: str) -> pin.SE3:
        """Placement of ``frame`` in the model root at configuration ``q`` (nq,)."""
        frame_id = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[frame_id].copy()

    def _forward(self, q: np.ndarray, with_jacobians: bool, with_offset_joints: bool):  # noqa: ANN202
        """One Pinocchio pass over F configurations (F, nq).

        Returns the root-frame placements ``{role: (R (F,3,3), t (F,3))}`` of the
        torso, IMU, camera and soles; with ``with_jacobians`` their
        LOCAL_WORLD_ALIGNED Jacobian columns of the offset joints ``{role: (F,6,K)}``;
        with ``with_offset_joints`` the offset joints' own placements (R (F,K,3,3),
        t (F,K,3)).
        """
        n = len(q)
        ids = self._frame_ids
        out = {key: (np.empty((n, 3, 3)), np.empty((n, 3))) for key in ids}
        columns = [self.model.joints[j].idx_v for j in self._virtual_ids]
        k = len(columns)
        jac = {key: np.zeros((n, 6, k)) for key in ids}
        joints = (np.empty((n, k, 3, 3)), np.empty((n, k, 3)))
        for f in range(n):
            if with_jacobians:
                pin.computeJointJacobians(self.model, self.data, q[f])
                pin.updateFramePlacements(self.model, self.data)
            else:
                pin.framesForwardKinematics(self.model, self.data, q[f])
            for key, frame_id in ids.items():
                placement = self.data.oMf[frame_id]
                out[key][0][f] = placement.rotation
                out[key][1][f] = placement.translation
                if with_jacobians:
                    full = pin.getFrameJacobian(
                        self.model, self.data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
                    )
                    jac[key][f] = full[:, columns]
            if with_offset_joints:
                for i, joint_id in enumerate(self._virtual_ids):
                    joints[0][f, i] = self.data.oMi[joint_id].rotation
                    joints[1][f, i] = self.data.oMi[joint_id].translation
        return out, jac, joints

    def camera_index(self, cameras: Sequence[str] | np.ndarray | None, n_frames: int) -> np.ndarray:
        """(F,) index into :attr:`camera_names` of each frame's camera (None: the first).

        ``cameras`` holds camera names or indices (F,); unknown names raise."""
        if cameras is None:
            return np.zeros(n_frames, dtype=int)
        values = np.asarray(cameras)
        if values.shape != (n_frames,):
            raise JointVectorError(f"cameras: expected ({n_frames},) values, got {values.shape}")
        if values.dtype.kind in "iu":
            if values.size and (values.min() < 0 or values.max() >= len(self.camera_names)):
                raise JointVectorError(
                    f"cameras: index out of range for {list(self.camera_names)}"
                )
            return values.astype(int)
        index = {name: i for i, name in enumerate(self.camera_names)}
        for name in np.unique(values):
            if str(name) not in index:
                raise UnknownNameError("camera", str(name), self.camera_names)
        return np.array([index[str(v)] for v in values], dtype=int)

    def torso_kinematics(  # noqa: ANN201
        self,
        q: np.ndarray,
        with_derivative: bool = False,
        cameras: Sequence[str] | np.ndarray | None = None,
    ):
        """Torso-relative FK of F configurations (F, nq) via Pinocchio.

        Returns :class:`TorsoKinematics`, and with ``with_derivative`` also a
        :class:`TorsoKinematicsDerivative` from Pinocchio frame Jacobians
        (columns of the offset virtual joints). ``cameras`` (F,): each frame's
        camera (names or indices; default the first camera).
        """
        q = np.atleast_2d(q)
        out, jac, _ = self._forward(q, with_derivative, False)
        index = self.camera_index(cameras, len(q))
        return self._torso_relative(out, jac if with_derivative else None, index)

    def _torso_relative(  # noqa: ANN202
        self, out: dict, jac: dict | None, cameras: np.ndarray | None = None
    ):
        """:meth:`torso_kinematics` from the root-frame output of :meth:`_forward`;
        the camera of frame f is camera ``cameras[f]`` (default the first)."""
        if cameras is not None and np.any(cameras):
            # each frame's own camera: select its placement (and Jacobian) per frame
            keys = [camera_key(i) for i in range(len(self.camera_names))]
            rows = np.arange(len(cameras))
            out = dict(out)
            R_all = np.stack(
                [out[k][0] @ self._R_camera_optical_all[i] for i, k in enumerate(keys)]
            )
            t_all = np.stack([out[k][1] for k in keys])
            # (the optical rotation is applied below: undo it for the first camera's slot)
            out["camera"] = (
                R_all[cameras, rows] @ self._R_camera_optical.T,
                t_all[cameras, rows],
            )
            if jac is not None:
                jac = dict(jac)
                jac["camera"] = np.stack([jac[k] for k in keys])[cameras, rows]
        R_root_torso, t_root_torso = out["torso"]
        R_torso_root = np.swapaxes(R_root_torso, -1, -2)

        def rel(key: str) -> tuple[np.ndarray, np.ndarray]:
            R, t = out[key]
            return R_torso_root @ R, np.einsum("fij,fj->fi", R_torso_root, t - t_root_torso)

        soles = [rel("left"), rel("right")]
        sole_points = np.stack([t + R @ self._sole_offset for R, t in soles])
        R_imu, _ = rel("imu")
        R_cam, t_cam = rel("camera")
        kinematics = TorsoKinematics(
            R_torso_imu=R_imu,
            R_torso_camera=R_cam @ self._R_camera_optical,
            t_torso_camera=t_cam,
            sole_rotations=np.stack([R for R, _ in soles]),
            sole_points=sole_points,
        )
        if jac is None:
            return kinematics

        # LOCAL_WORLD_ALIGNED: linear rows = velocity of the frame origin. The
        # torso moves too when an offset joint sits between it and the common
        # ancestor (a waist joint with the legs on the root): subtract its motion.
        def rotate(vectors: np.ndarray) -> np.ndarray:  # (F, 3, K) root -> (F, K, 3) torso
            return np.einsum("fji,fjk->fki", R_root_torso, vectors)

        lin_torso, ang_torso = jac["torso"][:, :3], jac["torso"][:, 3:]

        def angular(key: str) -> np.ndarray:
            return rotate(jac[key][:, 3:] - ang_torso)

        def point_derivative(key: str, point_torso: np.ndarray) -> np.ndarray:
            R, t = out[key]
            lin, ang = jac[key][:, :3], jac[key][:, 3:]
            # velocity of a point rigidly attached to the frame: v + w x (p - origin),
            # minus that of the same point moving with the torso
            point_root = t_root_torso + np.einsum("fij,fj->fi", R_root_torso, point_torso)
            velocity = lin + np.cross(ang, (point_root - t)[:, :, None], axis=1)
            velocity -= lin_torso + np.cross(
                ang_torso, (point_root - t_root_torso)[:, :, None], axis=1
            )
            return rotate(velocity)

        derivative = TorsoKinematicsDerivative(
            phi_imu=angular("imu"),
            phi_camera=angular("camera"),
            d_camera=point_derivative("camera", t_cam),
            phi_soles=np.stack([angular(s) for s in ("left", "right")]),
            d_soles=np.stack(
                [point_derivative(s, sole_points[i]) for i, s in enumerate(("left", "right"))]
            ),
        )
        return kinematics, derivative

    def velocity_vector(self, rates: Mapping[str, np.ndarray], n_frames: int) -> np.ndarray:
        """(F, nv) velocity vectors of the augmented model from URDF joint rates.

        ``rates``: joint name -> (F,) [rad/s or m/s]; joints not named (and the
        offset joints) move at 0.
        """
        v = np.zeros((n_frames, self.model.nv))
        for name, rate in rates.items():
            joint = self.model.joints[self._joint_id(name)]
            v[:, joint.idx_v] = np.broadcast_to(np.asarray(rate, dtype=float), (n_frames,))
        return v

    def torso_kinematics_rate(  # noqa: ANN201
        self,
        q: np.ndarray,
        v: np.ndarray,
        cameras: Sequence[str] | np.ndarray | None = None,
    ):
        """Torso-relative FK of F configurations (F, nq) and its time derivative
        along the joint velocities ``v`` (F, nv), via Pinocchio frame velocities.

        Returns (:class:`TorsoKinematics`, :class:`TorsoKinematicsDerivative`
        with one column, K = 1: the rate of change per second). ``cameras``
        (F,): each frame's camera, as in :meth:`torso_kinematics`.
        """
        q, v = np.atleast_2d(q), np.atleast_2d(v)
        n = len(q)
        ids = self._frame_ids
        out = {key: (np.empty((n, 3, 3)), np.empty((n, 3))) for key in ids}
        jac = {key: np.zeros((n, 6, 1)) for key in ids}
        aligned = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for f in range(n):
            pin.forwardKinematics(self.model, self.data, q[f], v[f])
            pin.updateFramePlacements(self.model, self.data)
            for key, frame_id in ids.items():
                placement = self.data.oMf[frame_id]
                out[key][0][f] = placement.rotation
                out[key][1][f] = placement.translation
                # the same layout as a Jacobian column: [linear; angular]
                velocity = pin.getFrameVelocity(self.model, self.data, frame_id, aligned)
                jac[key][f, :3, 0] = velocity.linear
                jac[key][f, 3:, 0] = velocity.angular
        return self._torso_relative(out, jac, self.camera_index(cameras, n))

    # -- camera poses ----------------------------------------------------------
    def camera_poses(
        self,
        joints: Mapping[str, np.ndarray],
        imu_quaternions: np.ndarray,
        placement: tuple[float, float, float] = (0.0, 0.0, 0.0),
        offsets: np.ndarray | Sequence[float] | None = None,
        cameras: Sequence[str] | np.ndarray | None = None,
    ) -> CameraPoses:
        """Camera poses of F frames via Pinocchio FK (the reference path).

        Args:
            joints: URDF joint name -> (F,) positions [rad].
            imu_quaternions: (F, 4) measured IMU orientations (x, y, z, w).
            placement: feet centre on the carpet (x [m], y [m], yaw [rad]).
            offsets: (K,) offsets [rad], lengths [m], in the order of ``self.offsets``.
            cameras: (F,) each frame's camera (names or indices; default the first).
        """
        q = self.configuration(joints, offsets)
        kinematics = self.torso_kinematics(q, cameras=cameras)
        R, t, _ = camera_pose_chain(
            kinematics, quaternions_to_matrices(imu_quaternions, len(q)), placement
        )
        return CameraPoses(R, t)

    def pose_function(
        self,
        joints: Mapping[str, np.ndarray],
        imu_quaternions: np.ndarray,
        placement: tuple[float, float, float] = (0.0, 0.0, 0.0),
        cameras: Sequence[str] | np.ndarray | None = None,
    ) -> OffsetPoseFunction:
        """The camera poses of these frames (frame f seen by camera ``cameras[f]``,
        default the first) as a fast function of the offsets."""
        q = self.configuration(joints)
        return OffsetPoseFunction(
            self, q, quaternions_to_matrices(imu_quaternions, len(q)), placement, cameras
        )


def quaternions_to_matrices(quaternions: np.ndarray, n_frames: int) -> np.ndarray:
    """(F, 4) quaternions (x, y, z, w) -> (F, 3, 3); checks shape and finiteness."""
    quaternions = np.asarray(quaternions, dtype=float)
    if quaternions.shape != (n_frames, 4):
        raise JointVectorError(
            f"imu_quaternions: expected shape ({n_frames}, 4), got {quaternions.shape}"
        )
    norms = np.linalg.norm(quaternions, axis=1)
    if not np.all(np.isfinite(quaternions)) or np.any(norms < 1e-9):
        raise JointVectorError("imu_quaternions: non-finite or zero quaternion")
    from scipy.spatial.transform import Rotation  # scipy.spatial costs 0.3 s at start-up

    return Rotation.from_quat(quaternions).as_matrix()


class OffsetPoseFunction:
    """Camera poses of F fixed frames as a function of the offsets x (K,).

    Built once from Pinocchio FK at x = 0: each offset joint's screw axis
    (a Pinocchio joint-Jacobian column) in the torso frame, per frame. Then
    for any x the product of exponentials gives every target placement
    exactly, and its derivatives, with vectorised numpy, no per-frame loop:
    ``T_torso_X(x) = exp(xi_1 x_1) ... exp(xi_m x_m) T_torso_X(0)`` over the
    offset joints above X, root to leaf. A revolute joint's screw turns about
    its axis through its origin; a prismatic joint's (a camera position
    offset, x in [m]) is a pure translation along its axis, which moves the
    points after it by the axis and turns nothing.
    """

    def __init__(
        self,
        robot: RobotModel,
        q: np.ndarray,
        R_world_imu: np.ndarray,
        placement: tuple[float, float, float],
        cameras: Sequence[str] | np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.R_world_imu = R_world_imu
        self.placement = tuple(float(v) for v in placement)
        self.n_frames = len(q)
        self.n_offsets = len(robot.sites)
        #: (F,) index into robot.camera_names of each frame's camera
        self.cameras = robot.camera_index(cameras, len(q))
        used = sorted(set(self.cameras.tolist())) or [0]
        self._camera_keys = [camera_key(i) for i in used]
        # each frame's slot in self._camera_keys (None: every frame the first camera)
        self._camera_slot = None if used == [0] else np.searchsorted(used, self.cameras)
        # one Pinocchio pass: the targets and each offset joint's screw at x = 0
        placements, _, (R_root_joint, t_root_joint) = robot._forward(q, False, True)
        kinematics = robot._torso_relative(placements, None)
        model = robot.model
        ids = robot._frame_ids
        targets = {
            "imu": ids["imu"],
            **{key: ids[key] for key in self._camera_keys},
            "left": ids["left"],
            "right": ids["right"],
        }
        # Offset joints between the torso and each target, in product order:
        # T_torso_X(x) = prod_{above the torso only, torso first} exp(-xi x)
        #                * prod_{above X only, root first} exp(xi x) * T_torso_X(0),
        # joints above both cancel (joint ids grow root -> leaf).
        torso_support = set(model.supports[model.frames[ids["torso"]].parentJoint])
        by_id = sorted(enumerate(robot._virtual_ids), key=lambda p: p[1])
        self._chains: dict[str, list[tuple[int, float]]] = {}
        for key, frame_id in targets.items():
            support = set(model.supports[model.frames[frame_id].parentJoint])
            torso_side = [(k, -1.0) for k, j in reversed(by_id) if j in torso_support - support]
            target_side = [(k, 1.0) for k, j in by_id if j in support - torso_support]
            self._chains[key] = torso_side + target_side
        R_root_torso, t_root_torso = placements["torso"]
        site_axes = np.array([site.axis for site in robot.sites]).reshape(-1, 3)
        axes = np.einsum("fji,fkjl,kl->fki", R_root_torso, R_root_joint, site_axes)
        points = np.einsum("fji,fkj->fki", R_root_torso, t_root_joint - t_root_torso[:, None])
        self._axes = axes / np.linalg.norm(axes, axis=-1, keepdims=True)
        self._points = points
        #: (K,) which offset joints are prismatic (their x [m], a translation along the axis)
        self._prismatic = np.array([site.prismatic for site in robot.sites], dtype=bool)
        # targets at x = 0, torso frame
        self._R0 = {
            "imu": kinematics.R_torso_imu,
            "left": kinematics.sole_rotations[0],
            "right": kinematics.sole_rotations[1],
        }
        self._p0 = {
            "imu": np.zeros((self.n_frames, 3)),
            "left": kinematics.sole_points[0],
            "right": kinematics.sole_points[1],
        }
        for index, key in zip(used, self._camera_keys, strict=True):
            seen = kinematics
            if index:
                seen = robot._torso_relative(placements, None, np.full(self.n_frames, index))
            self._R0[key] = seen.R_torso_camera
            self._p0[key] = seen.t_torso_camera

    def _check(self, x: np.ndarray | Sequence[float]) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_offsets,) or not np.all(np.isfinite(x)):
            raise JointVectorError(
                f"offsets: expected {self.n_offsets} finite values for {list(self.robot.offsets)}, got {x.tolist()}"
            )
        return x

    def _targets(self, x: np.ndarray, with_derivative: bool):  # noqa: ANN202
        n, k_all = self.n_frames, self.n_offsets
        rotations = [
            None if self._prismatic[k] else rotation_about(self._axes[:, k], x[k])
            for k in range(k_all)
        ]
        result_R, result_p, phis, dps = {}, {}, {}, {}
        for key, chain in self._chains.items():
            R_pre = np.broadcast_to(np.eye(3), (n, 3, 3))
            t_pre = np.zeros((n, 3))
            phi = np.zeros((n, k_all, 3))
            moved_points = np.zeros((n, k_all, 3))
            shifts = {}  # prismatic k: d p / d x_k, the axis as the joints before it turn it
            for k, sign in chain:
                axis, point = sign * self._axes[:, k], self._points[:, k]
                if self._prismatic[k]:  # exp of a pure translation: T_k = (I, axis x_k)
                    shifts[k] = np.einsum("fij,fj->fi", R_pre, axis)
                    t_pre = shifts[k] * x[k] + t_pre
                    continue
                phi[:, k] = np.einsum("fij,fj->fi", R_pre, axis)
                moved_points[:, k] = np.einsum("fij,fj->fi", R_pre, point) + t_pre
                R_k = rotations[k] if sign > 0 else np.swapaxes(rotations[k], -1, -2)
                t_k = point - np.einsum("fij,fj->fi", R_k, point)
                t_pre = np.einsum("fij,fj->fi", R_pre, t_k) + t_pre
                R_pre = R_pre @ R_k
            result_R[key] = R_pre @ self._R0[key]
            result_p[key] = np.einsum("fij,fj->fi", R_pre, self._p0[key]) + t_pre
            if with_derivative:
                phis[key] = phi
                dps[key] = np.cross(phi, result_p[key][:, None, :] - moved_points)
                for k, shift in shifts.items():
                    dps[key][:, k] = shift
        if self._camera_slot is not None:  # each frame's own camera
            rows, slot = np.arange(n), self._camera_slot
            for result in (result_R, result_p, phis, dps):
                if result:
                    result["camera"] = np.stack([result[k] for k in self._camera_keys])[
                        slot, rows
                    ]
        kinematics = TorsoKinematics(
            R_torso_imu=result_R["imu"],
            R_torso_camera=result_R["camera"],
            t_torso_camera=result_p["camera"],
            sole_rotations=np.stack([result_R["left"], result_R["right"]]),
            sole_points=np.stack([result_p["left"], result_p["right"]]),
        )
        if not with_derivative:
            return kinematics, None
        derivative = TorsoKinematicsDerivative(
            phi_imu=phis["imu"],
            phi_camera=phis["camera"],
            d_camera=dps["camera"],
            phi_soles=np.stack([phis["left"], phis["right"]]),
            d_soles=np.stack([dps["left"], dps["right"]]),
        )
        return kinematics, derivative

    def torso_kinematics(self, x: np.ndarray | Sequence[float], with_derivative: bool = False):  # noqa: ANN201
        """Torso-relative FK at offsets x (and derivatives), like RobotModel.torso_kinematics."""
        kinematics, derivative = self._targets(self._check(x), with_derivative)
        return (kinematics, derivative) if with_derivative else kinematics

    def __call__(self, x: np.ndarray | Sequence[float]) -> CameraPoses:
        """Camera poses at offsets x (K,) [rad], lengths [m]."""
        kinematics, _ = self._targets(self._check(x), False)
        R, t, _ = camera_pose_chain(kinematics, self.R_world_imu, self.placement)
        return CameraPoses(R, t)

    def with_jacobian(self, x: np.ndarray | Sequence[float]) -> tuple[CameraPoses, np.ndarray]:
        """Camera poses at x and their (F, K, 6) derivative [phi_world_camera, d t_world_camera]."""
        kinematics, derivative = self._targets(self._check(x), True)
        R, t, jacobian = camera_pose_chain(kinematics, self.R_world_imu, self.placement, derivative)
        assert jacobian is not None
        return CameraPoses(R, t), jacobian
