"""The calibrated URDF: the offsets folded into joint origins.

Same links, joints and names; only joint origins change (ipm-model.md,
"Export"), and everything else in the file is kept (meshes, gazebo and
transmission tags, comments):

- ``neck_yaw`` / ``neck_pitch`` / ``joint:<name>`` with axis ``a``, offset ``d``:
  origin becomes ``origin * Rot(a, d)``.
- ``camera_roll`` (``neck_roll``), ``camera_pitch``, ``camera_yaw``: the camera
  mount joint's origin is post-multiplied by ``Rz(yaw) * Ry(pitch) * Rx(roll)``
  about the camera's up, left and forward axes.
- ``camera_x``, ``camera_y``, ``camera_z`` [m]: added to the camera mount
  joint's translation along the camera's forward, left and up axes as the
  origin mounts it: ``xyz += R_origin * shift`` (the shifts come before the
  mount rotations in the chain, so the origin's rotation is the URDF's own).
- ``torso_roll`` / ``torso_pitch``: the torso -> IMU fixed joint gets rotation
  ``R_torso_imu * Ry(-pitch) * Rx(-roll)``. A URDF whose IMU is the torso gets
  a link ``ipmcal_imu_link`` on a fixed joint ``ipmcal_imu_link_joint``; the
  robot's IMU orientation then belongs to that link.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from robot_description.exceptions import OffsetError
from robot_description.kinematics import rotation_about
from robot_description.model import RobotModel
from robot_description.plumbing.files import atomic_write_text
from robot_description.urdf import matrix_to_rpy, rpy_to_matrix
from robot_description.virtual_joints import ADDED_IMU_JOINT, ADDED_IMU_LINK, chain_order

#: A document type declaration, with an optional internal subset ``[...]``.
_DOCTYPE = re.compile(r"<!DOCTYPE(?:[^\[>]|\[[^\]]*\])*>[ \t]*\n?", re.IGNORECASE)


def _parse_keeping_comments(text: str) -> ET.Element:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    parser.feed(text)
    return parser.close()


def _origin(joint: ET.Element) -> ET.Element:
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    return origin


def calibrated_urdf_text(robot: RobotModel, offsets_rad: Mapping[str, float]) -> str:
    """The URDF text of ``robot`` with ``offsets_rad`` [rad] (camera position offsets
    [m]) folded into joint origins.

    ``offsets_rad`` may name any subset of ``robot.offsets``; others are zero.
    """
    unknown = sorted(set(offsets_rad) - set(robot.offsets))
    if unknown:
        raise OffsetError(
            f"offsets {unknown} are not in the model's offset set {list(robot.offsets)}"
        )
    root = _parse_keeping_comments(robot.urdf_text)
    joints = {j.get("name"): j for j in root.findall("joint")}
    if robot.imu_frame == ADDED_IMU_LINK and any(
        name in offsets_rad for name in ("torso_roll", "torso_pitch")
    ):
        ET.SubElement(root, "link", name=ADDED_IMU_LINK)
        joint = ET.SubElement(root, "joint", name=ADDED_IMU_JOINT, type="fixed")
        ET.SubElement(joint, "parent", link=robot.config.torso_frame)
        ET.SubElement(joint, "child", link=ADDED_IMU_LINK)
        ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
        joints[ADDED_IMU_JOINT] = joint
    # fold in chain order: R_torso_imu * Ry(-pitch) * Rx(-roll) and
    # T_mount * Trans(x, y, z) * Rz(yaw) * Ry(pitch) * Rx(roll)
    for site in chain_order(list(robot.sites)):
        value = float(offsets_rad.get(site.offset, 0.0))
        if value == 0.0:
            continue
        origin = _origin(joints[site.joint])
        rpy = np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
        if site.prismatic:  # Trans(xyz) Rot(rpy) Trans(a d) = Trans(xyz + Rot(rpy) a d) Rot(rpy)
            xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            xyz = xyz + rpy_to_matrix(rpy) @ (site.axis * value)
            origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
            continue
        rotation = rpy_to_matrix(rpy) @ rotation_about(site.axis, value)
        origin.set("rpy", " ".join(repr(float(v)) for v in matrix_to_rpy(rotation)))
    # ElementTree drops what precedes the root (declaration, header comments): keep it
    start = re.search(r"<robot[\s>]", robot.urdf_text)
    prologue = robot.urdf_text[: start.start()] if start else '<?xml version="1.0"?>\n'
    # ... but not a <!DOCTYPE>: its SYSTEM/PUBLIC URL (or entities) would make every
    # reader of the calibrated URDF fetch or expand it; URDF has no DTD
    prologue = _DOCTYPE.sub("", prologue)
    return prologue + ET.tostring(root, encoding="unicode") + "\n"


def export_calibrated_urdf(
    robot: RobotModel, offsets_rad: Mapping[str, float], path: str | Path
) -> None:
    """Write the calibrated URDF to ``path`` atomically."""
    atomic_write_text(path, calibrated_urdf_text(robot, offsets_rad))
