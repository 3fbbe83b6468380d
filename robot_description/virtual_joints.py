"""Offsets as virtual joints: rewrite a URDF tree so each offset is a joint.

The rewritten URDF is what Pinocchio loads as the *augmented* model. Each
virtual joint's position is its offset ([rad] for a revolute joint, [m] for a
prismatic one):

- ``neck_yaw`` / ``neck_pitch`` / ``joint:<name>``: a joint with the same axis
  right after the real joint (the encoder zero moves).
- ``camera_yaw``, ``camera_pitch``, ``camera_roll`` (``neck_roll`` is the
  paper's name of ``camera_roll``): joints at the camera frame about its up,
  left and forward axes (body convention; optical -y, -x, z), after the camera
  mount joint (which must be fixed), in that order: the mount rotation is
  ``Rz(yaw) * Ry(pitch) * Rx(roll)`` as in a URDF ``rpy``.
- ``camera_x``, ``camera_y``, ``camera_z``: prismatic joints along the
  camera's forward, left and up axes (optical z, -x, -y), right after the mount
  joint and before the mount rotations: mount -> x -> y -> z -> yaw -> pitch ->
  roll -> camera. So the shift is along the camera's axes as the URDF mounts
  it, the rotations turn the camera about its shifted origin, and the export
  writes the shift as ``xyz += R_mount * (x, y, z)`` into the mount joint's
  origin, whatever the rotations (one joint origin holds both exactly).
- ``torso_pitch``, ``torso_roll``: joints after the torso -> IMU fixed joint,
  about the IMU's -y, then -x, so that ``R_torso_imu' = R_torso_imu *
  Ry(-pitch) * Rx(-roll)`` and ``R_world_torso = R_world_imu * Rx(roll) *
  Ry(pitch) * R_imu_torso`` (design note). A URDF without an IMU link gets the
  link :data:`ADDED_IMU_LINK` (identity to the torso).
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from robot_description.config import CameraSpec, RobotConfig, check_camera_offsets
from robot_description.exceptions import OffsetError, UnknownNameError
from robot_description.offsets import (
    JOINT_PREFIX,
    canonical,
    check_offset_names,
    is_length,
    split_camera,
)
from robot_description.urdf import UrdfTree

VIRTUAL_PREFIX = "ipmcal_offset__"
#: Name of the IMU link added to a URDF whose IMU is the torso itself.
ADDED_IMU_LINK = "ipmcal_imu_link"
ADDED_IMU_JOINT = "ipmcal_imu_link_joint"


@dataclass(frozen=True)
class OffsetSite:
    """Where one offset acts: the real joint it modifies and the virtual joint's axis."""

    offset: str
    joint: str  # the URDF joint whose origin the export changes
    axis: np.ndarray  # (3,) axis of the virtual joint, in the joint's child frame
    #: ``revolute`` (an angle [rad] about ``axis``) or ``prismatic`` (a shift [m] along it)
    kind: str = "revolute"

    @property
    def prismatic(self) -> bool:
        return self.kind == "prismatic"

    @property
    def virtual_joint(self) -> str:
        return VIRTUAL_PREFIX + self.offset.replace(":", "__").replace("/", "__")


#: The camera's body axes (forward, left, up) in its own frame, by convention.
_CAMERA_AXES = {
    "optical": {"roll": (0.0, 0.0, 1.0), "pitch": (-1.0, 0.0, 0.0), "yaw": (0.0, -1.0, 0.0)},
    "body": {"roll": (1.0, 0.0, 0.0), "pitch": (0.0, 1.0, 0.0), "yaw": (0.0, 0.0, 1.0)},
}
#: The axis a position offset shifts along: x forward (the roll axis), y left, z up.
_POSITION_AXES = {"x": "roll", "y": "pitch", "z": "yaw"}
#: Insertion order of virtual joints that share a real joint. Each one goes
#: right after the real joint, so the chain is the reverse: mount -> x -> y ->
#: z -> yaw -> pitch -> roll -> camera, and torso -> IMU mount -> pitch -> roll -> IMU.
_INSERTION_ORDER = {
    "torso_roll": 0, "torso_pitch": 1, "camera_roll": 0, "camera_pitch": 1, "camera_yaw": 2,
    "camera_z": 3, "camera_y": 4, "camera_x": 5,
}  # fmt: skip


def camera_axis(config: RobotConfig, which: str, convention: str | None = None) -> np.ndarray:
    """The camera's ``roll`` (forward), ``pitch`` (left) or ``yaw`` (up) axis in its frame
    (of the config's first camera, or of a camera with ``convention``); ``x``, ``y``, ``z``
    name the same axes (forward, left, up)."""
    which = _POSITION_AXES.get(which, which)
    return np.array(_CAMERA_AXES[convention or config.camera_convention][which])


def offset_camera(config: RobotConfig, offset: str) -> CameraSpec:
    """The camera a mount offset acts on (``top/camera_roll``: top; ``camera_roll``: the one)."""
    check_camera_offsets([offset], config.camera_names, "offsets")
    camera, _ = split_camera(offset)
    return config.camera_specs[0] if camera is None else config.camera_spec(camera)


def camera_forward_axis(config: RobotConfig) -> np.ndarray:
    """The camera's forward axis in the camera frame: optical z or body x."""
    return camera_axis(config, "roll")


def chain_order(sites: list[OffsetSite]) -> list[OffsetSite]:
    """The sites in the order their virtual joints follow each other from the root side
    (the order in which the export folds them into joint origins)."""
    return sorted(
        sites, key=lambda s: -_INSERTION_ORDER.get(split_camera(canonical(s.offset))[1], 0)
    )


def imu_mount_joint(config: RobotConfig, tree: UrdfTree) -> str | None:
    """The fixed joint whose child is the IMU link (None when the IMU is the torso)."""
    if config.imu == config.torso_frame:
        return None
    joint = tree.parent_joint(config.imu)
    if joint is None or joint.type != "fixed":
        raise OffsetError(
            f"{config.source}: the IMU link '{config.imu}' must hang on a fixed joint "
            "below the torso for torso offsets"
        )
    return joint.name


def offset_sites(config: RobotConfig, tree: UrdfTree, offsets: tuple[str, ...]) -> list[OffsetSite]:
    """Resolve each offset name to the joint it modifies; validate it can be applied."""
    check_offset_names(offsets)
    # joints whose reading changes the camera, IMU or soles relative to the torso
    relevant = {
        j.name
        for frame in (*(c.frame for c in config.camera_specs), config.imu, *config.sole_frames)
        for side in tree.joints_between(config.torso_frame, frame)
        for j in side
    }
    sites: list[OffsetSite] = []
    real_joints: dict[str, str] = {}
    for offset in offsets:
        base = split_camera(canonical(offset))[1]
        if offset in ("neck_yaw", "neck_pitch") or offset.startswith(JOINT_PREFIX):
            if offset.startswith(JOINT_PREFIX):
                name = offset[len(JOINT_PREFIX) :]
            else:
                name = getattr(config, f"{offset}_joint")
                if name is None:
                    raise OffsetError(
                        f"{config.source}: offset '{offset}': the robot config names no {offset}_joint "
                        "(a camera fixed to the torso has camera_pitch / camera_yaw instead)"
                    )
            if name not in tree.joints:
                raise UnknownNameError(
                    "joint", name, tree.joints, where=f"{config.source}: offset '{offset}'"
                )
            joint = tree.joints[name]
            if joint.type not in ("revolute", "continuous"):
                raise OffsetError(
                    f"{config.source}: offset '{offset}': joint '{name}' is {joint.type}; offsets apply to "
                    "revolute joints only"
                )
            if name not in relevant:
                raise OffsetError(
                    f"{config.source}: offset '{offset}': joint '{name}' is not between the torso and the "
                    "camera, IMU or soles, so no data can constrain it"
                )
            if name in real_joints:
                raise OffsetError(
                    f"{config.source}: offsets '{real_joints[name]}' and '{offset}' both act on joint '{name}'"
                )
            real_joints[name] = offset
            sites.append(OffsetSite(offset, name, joint.axis.copy()))
        elif base.startswith("camera_"):
            spec = offset_camera(config, offset)
            mount = tree.parent_joint(spec.frame)
            if mount is None or mount.type != "fixed":
                raise OffsetError(
                    f"{config.source}: offset '{offset}': the camera mount joint (child '{spec.frame}') "
                    "must be a fixed joint"
                )
            axis = camera_axis(config, base.removeprefix("camera_"), spec.convention)
            kind = "prismatic" if is_length(offset) else "revolute"
            sites.append(OffsetSite(offset, mount.name, axis, kind))
        else:  # torso_roll / torso_pitch
            axis = (
                np.array([-1.0, 0.0, 0.0]) if offset == "torso_roll" else np.array([0.0, -1.0, 0.0])
            )
            mount_name = imu_mount_joint(config, tree) or ADDED_IMU_JOINT
            sites.append(OffsetSite(offset, mount_name, axis))
    return sites


def _format(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def augmented_urdf(
    robot: ET.Element, config: RobotConfig, tree: UrdfTree, offsets: tuple[str, ...]
) -> tuple[ET.Element, list[OffsetSite], str]:
    """A copy of the URDF with one virtual joint per offset (revolute, or prismatic for
    a camera position offset).

    Returns the new ``<robot>`` element, the offset sites (in the order of
    ``offsets``) and the name of the IMU frame in the augmented model.
    """
    robot = copy.deepcopy(robot)
    sites = offset_sites(config, tree, offsets)
    imu_frame = config.imu
    if config.imu == config.torso_frame:
        imu_frame = ADDED_IMU_LINK
        ET.SubElement(robot, "link", name=ADDED_IMU_LINK)
        joint = ET.SubElement(robot, "joint", name=ADDED_IMU_JOINT, type="fixed")
        ET.SubElement(joint, "parent", link=config.torso_frame)
        ET.SubElement(joint, "child", link=ADDED_IMU_LINK)
        ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    elements = {j.get("name"): j for j in robot.findall("joint")}
    for site in reversed(chain_order(sites)):  # insertion order
        real = elements[site.joint]
        child = real.find("child")
        assert child is not None  # checked by UrdfTree
        original_child = child.get("link", "")
        link_name = site.virtual_joint + "_link"
        ET.SubElement(robot, "link", name=link_name)
        child.set("link", link_name)
        virtual = ET.SubElement(robot, "joint", name=site.virtual_joint, type=site.kind)
        ET.SubElement(virtual, "parent", link=link_name)
        ET.SubElement(virtual, "child", link=original_child)
        ET.SubElement(virtual, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(virtual, "axis", xyz=_format(site.axis))
        # Pinocchio refuses revolute and prismatic joints without <limit> ([rad] or [m])
        bound = "1" if site.prismatic else "3.14159"
        ET.SubElement(virtual, "limit", lower=f"-{bound}", upper=bound, effort="0", velocity="0")
    by_name = {s.offset: s for s in sites}
    return robot, [by_name[o] for o in offsets], imu_frame
