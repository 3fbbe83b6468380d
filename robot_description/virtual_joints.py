"""Offsets as virtual joints: rewrite a URDF tree so each offset is a revolute joint.

The rewritten URDF is what Pinocchio loads as the *augmented* model. Each
virtual joint's position is its offset [rad]:

- ``neck_yaw`` / ``neck_pitch`` / ``joint:<name>``: a joint with the same axis
  right after the real joint (the encoder zero moves).
- ``neck_roll``: a joint about the camera's forward axis (optical z, or body
  x) at the camera frame, after the camera mount joint (which must be fixed).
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

from robot_description.config import RobotConfig
from robot_description.exceptions import OffsetError, UnknownNameError
from robot_description.offsets import JOINT_PREFIX, check_offset_names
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

    @property
    def virtual_joint(self) -> str:
        return VIRTUAL_PREFIX + self.offset.replace(":", "__")


def camera_forward_axis(config: RobotConfig) -> np.ndarray:
    """The camera's forward axis in the camera frame: optical z or body x."""
    return (
        np.array([0.0, 0.0, 1.0])
        if config.camera_convention == "optical"
        else np.array([1.0, 0.0, 0.0])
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
    below_torso = {
        j.name
        for frame in (config.camera_frame, config.imu, *config.sole_frames)
        for j in tree.path(config.torso_frame, frame)
    }
    sites: list[OffsetSite] = []
    real_joints: dict[str, str] = {}
    for offset in offsets:
        if offset in ("neck_yaw", "neck_pitch") or offset.startswith(JOINT_PREFIX):
            if offset == "neck_yaw":
                name = config.neck_yaw_joint
            elif offset == "neck_pitch":
                name = config.neck_pitch_joint
            else:
                name = offset[len(JOINT_PREFIX) :]
            if name not in tree.joints:
                raise UnknownNameError("joint", name, tree.joints, where=f"offset '{offset}'")
            joint = tree.joints[name]
            if joint.type not in ("revolute", "continuous"):
                raise OffsetError(
                    f"offset '{offset}': joint '{name}' is {joint.type}; offsets apply to "
                    "revolute joints only"
                )
            if name not in below_torso:
                raise OffsetError(
                    f"offset '{offset}': joint '{name}' is not between the torso and the "
                    "camera, IMU or soles, so no data can constrain it"
                )
            if name in real_joints:
                raise OffsetError(
                    f"offsets '{real_joints[name]}' and '{offset}' both act on joint '{name}'"
                )
            real_joints[name] = offset
            sites.append(OffsetSite(offset, name, joint.axis.copy()))
        elif offset == "neck_roll":
            mount = tree.parent_joint(config.camera_frame)
            if mount is None or mount.type != "fixed":
                raise OffsetError(
                    f"offset 'neck_roll': the camera mount joint (child '{config.camera_frame}') "
                    "must be a fixed joint"
                )
            sites.append(OffsetSite(offset, mount.name, camera_forward_axis(config)))
        else:  # torso_roll / torso_pitch
            axis = (
                np.array([-1.0, 0.0, 0.0]) if offset == "torso_roll" else np.array([0.0, -1.0, 0.0])
            )
            mount_name = imu_mount_joint(config, tree) or ADDED_IMU_JOINT
            sites.append(OffsetSite(offset, mount_name, axis))
    # Each insertion goes right after the real joint, so inserting roll first
    # leaves the chain mount -> pitch -> roll -> IMU: R_TI * Ry(-p) * Rx(-r).
    order = {"torso_roll": 0, "torso_pitch": 1}
    sites.sort(key=lambda s: order.get(s.offset, -1))
    return sites


def _format(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def augmented_urdf(
    robot: ET.Element, config: RobotConfig, tree: UrdfTree, offsets: tuple[str, ...]
) -> tuple[ET.Element, list[OffsetSite], str]:
    """A copy of the URDF with one virtual revolute joint per offset.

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
    for site in sites:
        real = elements[site.joint]
        child = real.find("child")
        assert child is not None  # checked by UrdfTree
        original_child = child.get("link", "")
        link_name = site.virtual_joint + "_link"
        ET.SubElement(robot, "link", name=link_name)
        child.set("link", link_name)
        virtual = ET.SubElement(robot, "joint", name=site.virtual_joint, type="revolute")
        ET.SubElement(virtual, "parent", link=link_name)
        ET.SubElement(virtual, "child", link=original_child)
        ET.SubElement(virtual, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(virtual, "axis", xyz=_format(site.axis))
        # Pinocchio refuses revolute joints without <limit>
        ET.SubElement(virtual, "limit", lower="-3.14159", upper="3.14159", effort="0", velocity="0")
    by_name = {s.offset: s for s in sites}
    return robot, [by_name[o] for o in offsets], imu_frame
