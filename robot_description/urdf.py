"""URDF text loading: safe XML parsing, bundled robot names, tree queries.

The XML parser never resolves external entities: a URDF with a DOCTYPE that
declares entities is refused (a URDF never needs one). ``*.xacro`` files are
expanded first (:mod:`robot_description.xacro`).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from robot_description.exceptions import UnknownNameError, UrdfParseError
from robot_description.plumbing.text import TextDecodeError, decode_text
from robot_description.xacro import (
    check_not_xacro,
    expand_xacro,
    is_xacro_file,
    resolve_package_url,
)

#: Robots shipped with ipmcal, addressable by name instead of a path.
BUNDLED_ROBOTS: tuple[str, ...] = ("kidsize",)

_ENTITY = re.compile(r"<!DOCTYPE[^>]*\[|<!ENTITY", re.IGNORECASE)


def bundled_path(name: str) -> Path:
    """Path of a bundled robot's URDF (the config YAML lies beside it)."""
    if name not in BUNDLED_ROBOTS:
        raise UnknownNameError("bundled robot", name, BUNDLED_ROBOTS)
    return Path(str(resources.files("robot_description") / "bundled" / f"{name}.urdf"))


def resolve_robot(spec: str | Path) -> Path:
    """A URDF (or ``*.xacro``) path from a path, ``package://pkg/file`` or a bundled robot name."""
    if isinstance(spec, str) and spec in BUNDLED_ROBOTS:
        return bundled_path(spec)
    path = resolve_package_url(spec) if str(spec).startswith("package://") else Path(spec)
    if not path.is_file():
        raise UrdfParseError(
            str(spec),
            "no such URDF file (bundled robots: " + ", ".join(BUNDLED_ROBOTS) + ")",
        )
    return path


def parse_urdf_text(text: str, source: str = "<urdf>") -> ET.Element:
    """Parse URDF text into its ``<robot>`` element, refusing entity declarations."""
    if _ENTITY.search(text):
        raise UrdfParseError(source, "DOCTYPE/ENTITY declarations are not allowed in a URDF")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        line = error.position[0] if hasattr(error, "position") else None
        raise UrdfParseError(source, f"malformed XML: {error}", line=line) from None
    if root.tag != "robot":
        raise UrdfParseError(source, f"root element is <{root.tag}>, expected <robot>")
    return root


def read_urdf(path: str | Path) -> tuple[str, ET.Element]:
    """Read a URDF file: its text and its parsed ``<robot>`` element.

    A ``*.xacro`` file is expanded (``$(find)`` and ``package://`` through the
    package path, see :mod:`robot_description.xacro`) and the URDF text it
    gives is returned. Any other file holding xacro is refused, naming the line.
    """
    path = Path(path)
    if is_xacro_file(path):
        if not path.is_file():
            raise UrdfParseError(str(path), "no such xacro file")
        text = expand_xacro(path)
    else:
        try:
            raw = path.read_bytes()
        except OSError as error:
            raise UrdfParseError(str(path), f"cannot read: {error.strerror}") from None
        try:
            text = decode_text(raw)
        except TextDecodeError as error:
            raise UrdfParseError(str(path), str(error)) from None
        check_not_xacro(text, str(path))
    return text, parse_urdf_text(text, str(path))


def _floats(text: str | None, count: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(count, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise UrdfParseError(where, f"expected {count} numbers, got '{text}'") from None
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise UrdfParseError(where, f"expected {count} finite numbers, got '{text}'")
    return values


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw [rad] -> (3, 3) rotation Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> URDF roll-pitch-yaw [rad] (inverse of :func:`rpy_to_matrix`)."""
    r = rotation
    pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
    if np.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: put everything in roll
        return np.array([np.arctan2(-r[1, 2], r[1, 1]), pitch, 0.0])
    return np.array([np.arctan2(r[2, 1], r[2, 2]), pitch, np.arctan2(r[1, 0], r[0, 0])])


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF: kinematics only."""

    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray  # (3,) [m]
    rotation: np.ndarray  # (3, 3) origin rotation
    axis: np.ndarray  # (3,) unit axis (x by default, as URDF says)
    #: (lower, upper) of ``<limit>`` [rad or m] for revolute / prismatic joints; None when
    #: absent, unreadable or empty (lower >= upper: some URDFs write 0 0 for "unknown")
    limits: tuple[float, float] | None = None


def _limits(element: ET.Element) -> tuple[float, float] | None:
    if element.get("type") not in ("revolute", "prismatic"):
        return None
    limit = element.find("limit")
    if limit is None:
        return None
    try:
        lower, upper = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
    except ValueError:
        return None  # urdfdom names the bad number when the model is built
    if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
        return None
    return lower, upper


def _check_tree(links: tuple[str, ...], joints: dict[str, UrdfJoint], source: str) -> None:
    """Refuse what is not a tree: duplicate links, joints naming unknown links, a link
    with two parent joints, a cycle (each would make tree walks wrong or endless)."""
    known = set(links)
    if len(known) != len(links):
        twice = sorted({link for link in links if links.count(link) > 1})
        raise UrdfParseError(source, f"link(s) {twice} defined more than once")
    parent_of: dict[str, UrdfJoint] = {}
    for joint in joints.values():
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in known:
                raise UnknownNameError(
                    "link", link, links, where=f"{source}: joint '{joint.name}' <{role}>"
                )
        if joint.child in parent_of:
            other = parent_of[joint.child].name
            raise UrdfParseError(
                source,
                f"link '{joint.child}' is the child of two joints, '{other}' and '{joint.name}' "
                "(a kinematic loop; a URDF must be a tree)",
            )
        parent_of[joint.child] = joint
    done: set[str] = set()
    for start in links:
        chain: list[str] = []
        link: str | None = start
        while link is not None and link not in done:
            if link in chain:
                loop = chain[chain.index(link) :] + [link]
                raise UrdfParseError(
                    source, f"kinematic loop through links {' -> '.join(loop[::-1])}"
                )
            chain.append(link)
            joint = parent_of.get(link)
            link = joint.parent if joint is not None else None
        done.update(chain)


@dataclass(frozen=True)
class UrdfTree:
    """The link/joint tree of a URDF, for role detection and path queries."""

    name: str
    links: tuple[str, ...]
    joints: dict[str, UrdfJoint]
    root: str
    source: str = "<urdf>"  # the file, for messages

    @classmethod
    def from_element(cls, robot: ET.Element, source: str = "<urdf>") -> UrdfTree:
        links = tuple(link.get("name", "") for link in robot.findall("link"))
        joints: dict[str, UrdfJoint] = {}
        for element in robot.findall("joint"):
            name = element.get("name", "")
            where = f"{source}: joint '{name}'"
            parent, child = element.find("parent"), element.find("child")
            if parent is None or child is None:
                raise UrdfParseError(source, f"joint '{name}' lacks <parent> or <child>")
            origin = element.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, 3, 0.0, where)
            rpy = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0, where)
            axis_element = element.find("axis")
            axis = _floats(
                axis_element.get("xyz") if axis_element is not None else None, 3, 0.0, where
            )
            if axis_element is None:
                axis = np.array([1.0, 0.0, 0.0])
            scale = float(np.max(np.abs(axis)))  # 1e308 components would overflow the norm
            axis = axis / scale if scale > 0 else axis
            norm = np.linalg.norm(axis)
            if element.get("type") in ("revolute", "continuous", "prismatic") and norm < 1e-12:
                raise UrdfParseError(source, f"joint '{name}' has a zero axis")
            if name in joints:
                raise UrdfParseError(source, f"two joints are named '{name}'")
            joints[name] = UrdfJoint(
                name=name,
                type=element.get("type", ""),
                parent=parent.get("link", ""),
                child=child.get("link", ""),
                xyz=xyz,
                rotation=rpy_to_matrix(rpy),
                axis=axis / norm if norm > 0 else axis,
                limits=_limits(element),
            )
        _check_tree(links, joints, source)
        children = {j.child for j in joints.values()}
        roots = [link for link in links if link not in children]
        if len(roots) != 1:
            raise UrdfParseError(source, f"expected one root link, found {roots}")
        return cls(
            name=robot.get("name", ""), links=links, joints=joints, root=roots[0], source=source
        )

    def parent_joint(self, link: str) -> UrdfJoint | None:
        """The joint whose child is ``link`` (None for the root)."""
        for joint in self.joints.values():
            if joint.child == link:
                return joint
        return None

    def path_from_root(self, link: str) -> list[UrdfJoint]:
        """Joints from the root down to ``link``."""
        if link not in self.links:
            raise UnknownNameError("link", link, self.links)
        path: list[UrdfJoint] = []
        joint = self.parent_joint(link)
        while joint is not None:
            path.append(joint)
            joint = self.parent_joint(joint.parent)
        return path[::-1]

    def path(self, ancestor: str, link: str) -> list[UrdfJoint]:
        """Joints from ``ancestor`` down to ``link``; raises if not an ancestor."""
        full = self.path_from_root(link)
        if ancestor == self.root:
            return full
        for index, joint in enumerate(full):
            if joint.parent == ancestor:
                return full[index:]
        if ancestor == link:
            return []
        raise UrdfParseError(
            self.source, f"link '{ancestor}' is not an ancestor of '{link}' (robot '{self.name}')"
        )

    def common_ancestor(self, a: str, b: str) -> str:
        """The deepest link that is an ancestor of (or equal to) both ``a`` and ``b``."""
        above_a = [self.root] + [j.child for j in self.path_from_root(a)]
        above_b = set([self.root] + [j.child for j in self.path_from_root(b)])
        return [link for link in above_a if link in above_b][-1]

    def joints_between(self, a: str, b: str) -> tuple[list[UrdfJoint], list[UrdfJoint]]:
        """The joints on the tree path from ``a`` to ``b`` through their common ancestor.

        Returns ``(up, down)``: ``up`` the joints above ``a`` below the ancestor
        (nearest ``a`` first), ``down`` the joints from the ancestor to ``b``.
        """
        ancestor = self.common_ancestor(a, b)
        return self.path(ancestor, a)[::-1], self.path(ancestor, b)

    def placement_between(self, a: str, b: str) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of ``b`` in ``a`` at joint positions zero, through the common ancestor."""
        ancestor = self.common_ancestor(a, b)
        R_c_a, p_c_a = self.fixed_placement(ancestor, a)
        R_c_b, p_c_b = self.fixed_placement(ancestor, b)
        return R_c_a.T @ R_c_b, R_c_a.T @ (p_c_b - p_c_a)

    def fixed_placement(self, ancestor: str, link: str) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of ``link`` in ``ancestor`` at joint positions zero."""
        rotation, position = np.eye(3), np.zeros(3)
        for joint in self.path(ancestor, link):
            position = position + rotation @ joint.xyz
            rotation = rotation @ joint.rotation
        return rotation, position

    def moving_joints(self) -> list[str]:
        """Names of revolute, continuous and prismatic joints, in file order."""
        return [
            j.name
            for j in self.joints.values()
            if j.type in ("revolute", "continuous", "prismatic")
        ]
