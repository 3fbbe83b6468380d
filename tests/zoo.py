"""A robot zoo: seeded random humanoid trees with their robot configs.

``generate_robot(seed)`` returns the URDF text, the robot-config mapping and a
description of the features drawn:

- root at the ``pelvis`` (legs on the pelvis, a waist chain up to the torso)
  or at the ``torso`` (legs on the torso, waist joints between the torso and
  a ``chest`` that carries the head);
- 0-3 waist joints and 0-4 head joints, each about x, y or z (either sign),
  revolute with wide limits or continuous; together they always hold a yaw
  (z) and a pitch (y) joint between the feet and the camera, which the
  simulator sweeps;
- neck joints named in the config (both, one, or none of them; only head
  joints, yaw before pitch, are named);
- a camera on a fixed mount, body (x forward) or optical (z forward)
  convention; an optical frame is either a child of the body frame rotated by
  rpy (-pi/2, 0, -pi/2) or mounted directly;
- an IMU link fixed to the torso (possibly rotated, possibly with a second
  IMU link on the pelvis the config does not name), or none (the torso is the
  IMU: ``imu_frame`` is omitted);
- two legs of 3-6 joints with flat feet at zero angles, ending in sole links,
  or in ankle links with a ``sole_offset``;
- optional arms (joints that move nothing the calibration sees).

The robot stands with its camera 0.55-1.25 m above the ground, looking
forward and 0-35 deg down at zero joint angles.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

#: URDF rpy of an optical camera frame in its body frame (x forward, z up).
OPTICAL_IN_BODY_RPY = (-math.pi / 2, 0.0, -math.pi / 2)
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
_AXIS_ROLE = {"x": "roll", "y": "pitch", "z": "yaw"}


class ZooRobot(NamedTuple):
    """One generated robot: URDF text, robot-config mapping, features drawn."""

    urdf: str
    config: dict[str, Any]
    description: dict[str, Any]


def _fmt(values: Any) -> str:
    return " ".join(repr(float(v)) for v in values)


def _rpy_matrix(rpy: Any) -> np.ndarray:
    # URDF rpy is Rz(yaw) Ry(pitch) Rx(roll): scipy's extrinsic "xyz"
    return Rotation.from_euler("xyz", rpy).as_matrix()


def _matrix_rpy(matrix: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(v) for v in Rotation.from_matrix(matrix).as_euler("xyz"))  # type: ignore[return-value]


class _UrdfWriter:
    """Links and joints as URDF text, tracking each link's placement at zero angles."""

    def __init__(self, name: str, root: str, rng: np.random.Generator) -> None:
        self.name = name
        self.rng = rng
        self.parts: list[str] = []
        self.pose: dict[str, tuple[np.ndarray, np.ndarray]] = {root: (np.eye(3), np.zeros(3))}
        self.joints: dict[str, dict[str, Any]] = {}
        self.link(root)

    def link(self, name: str) -> None:
        mass = float(self.rng.uniform(0.02, 0.5))
        i = mass * 0.02**2
        self.parts.append(
            f'  <link name="{name}">\n'
            f'    <inertial>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
            f'      <mass value="{mass:.4f}"/>\n'
            f'      <inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/>\n'
            f"    </inertial>\n  </link>\n"
        )

    def joint(
        self,
        name: str,
        kind: str,
        parent: str,
        child: str,
        xyz: Any,
        rpy: Any = (0.0, 0.0, 0.0),
        axis: Any = None,
        limits: tuple[float, float] | None = None,
    ) -> None:
        self.link(child)
        text = (
            f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        )
        if kind != "fixed":
            text += f'    <axis xyz="{_fmt(axis)}"/>\n'
        if kind == "revolute":
            assert limits is not None
            text += (
                f'    <limit lower="{limits[0]!r}" upper="{limits[1]!r}" effort="10.0" '
                'velocity="6.0"/>\n'
            )
        self.parts.append(text + "  </joint>\n")
        R_parent, p_parent = self.pose[parent]
        self.pose[child] = (
            R_parent @ _rpy_matrix(rpy),
            p_parent + R_parent @ np.asarray(xyz, dtype=float),
        )
        self.joints[name] = {"type": kind, "parent": parent, "child": child, "axis": axis}

    def text(self) -> str:
        return (
            '<?xml version="1.0"?>\n'
            f"<!-- ipmcal test zoo robot '{self.name}' (tests/zoo.py) -->\n"
            f'<robot name="{self.name}">\n' + "".join(self.parts) + "</robot>\n"
        )


def _chain_axes(rng: np.random.Generator, n_waist: int, n_head: int) -> list[str]:
    """Axis letters of the waist + head joints (root to camera), holding a z and a y."""
    assert n_waist + n_head >= 2
    while True:
        axes = [
            str(a) for a in rng.choice(["x", "y", "z"], size=n_waist + n_head, p=[0.2, 0.4, 0.4])
        ]
        if n_head >= 2 and rng.random() < 0.5:  # a neck: yaw then pitch, then any
            axes[n_waist : n_waist + 2] = ["z", "y"]
        if "z" in axes and "y" in axes:
            return axes


def _limits(rng: np.random.Generator) -> tuple[float, float]:
    """Wide limits: the sweep needs +-72 deg of yaw and up to 60 deg of pitch down."""
    return (round(float(-rng.uniform(1.6, 2.6)), 3), round(float(rng.uniform(1.6, 2.6)), 3))


def _leg(
    urdf: _UrdfWriter,
    rng: np.random.Generator,
    root: str,
    side: str,
    hip_xyz: np.ndarray,
    thigh: float,
    shank: float,
) -> str:
    """One leg from ``root``: 3-6 joints, straight and with a level foot at zero angles.
    Returns the last link (the ankle/foot link)."""
    sign = 1.0 if side == "l" else -1.0
    # (name, axis, position of the joint along the leg below the hip [m])
    pattern = [
        ("hip_yaw", "z", 0.0, rng.random() < 0.6),
        ("hip_roll", "x", 0.02, rng.random() < 0.7),
        ("hip_pitch", "y", 0.03, True),
        ("knee", "y", 0.03 + thigh, True),
        ("ankle_pitch", "y", 0.03 + thigh + shank, True),
        ("ankle_roll", "x", 0.03 + thigh + shank, rng.random() < 0.7),
    ]
    parent, depth = root, 0.0
    used = [p for p in pattern if p[3]]
    for index, (name, axis, position, _) in enumerate(used):
        child = f"{side}_ankle" if index == len(used) - 1 else f"{side}_{name}_link"
        xyz = (hip_xyz if parent == root else np.zeros(3)) + np.array([0.0, 0.0, depth - position])
        direction = np.array(_AXES[axis]) * (sign if axis != "y" else 1.0)
        urdf.joint(
            f"{side}_{name}", "revolute", parent, child, xyz, axis=direction, limits=(-1.5, 1.5)
        )
        parent, depth = child, position
    return parent


def generate_robot(seed: int) -> ZooRobot:
    """A random humanoid tree and its robot config; the features drawn are in ``description``.

    The counts are cycled by the seed so that seeds 0..23 cover every
    combination listed in the module docstring; everything else is drawn
    from ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    root_kind = ("pelvis", "torso")[seed % 2]
    n_waist = (seed // 2) % 4
    n_head = seed % 5
    if n_waist + n_head < 2:  # a yaw and a pitch joint are needed to sweep the camera
        n_head = 2 - n_waist
    name = f"zoo_{seed:02d}"
    urdf = _UrdfWriter(name, root_kind, rng)
    axes = _chain_axes(rng, n_waist, n_head)
    continuous = [bool(rng.random() < 0.3) for _ in axes]

    camera_height = float(rng.uniform(0.55, 1.25))
    k = camera_height  # body proportions scale with the height [m]
    foot_height = float(rng.uniform(0.025, 0.05))
    hip_drop = k * float(rng.uniform(0.03, 0.06))
    waist_step = [k * float(rng.uniform(0.03, 0.05)) for _ in range(n_waist)]
    torso_height = k * float(rng.uniform(0.1, 0.2))  # torso (or chest) origin to the neck
    head_step = [k * float(rng.uniform(0.01, 0.04)) for _ in range(n_head)]
    camera_up = k * float(rng.uniform(0.02, 0.06))
    upper = hip_drop + sum(waist_step) + torso_height + sum(head_step) + camera_up
    thigh = shank = (camera_height - upper - foot_height - 0.03) / 2
    assert thigh > 0.05, (seed, thigh)

    # -- the chain from the root to the body that carries the head --------------
    chain_joints: list[dict[str, Any]] = []

    def chain_joint(parent: str, child: str, xyz: np.ndarray, index: int, part: str) -> None:
        axis = axes[index]
        direction = np.array(_AXES[axis]) * float(rng.choice([1.0, -1.0]))
        joint_name = f"{part}_{_AXIS_ROLE[axis]}_{index}"
        kind = "continuous" if continuous[index] else "revolute"
        limits = None if continuous[index] else _limits(rng)
        urdf.joint(joint_name, kind, parent, child, xyz, axis=direction, limits=limits)
        chain_joints.append(
            {"name": joint_name, "axis": axis, "type": kind, "part": part, "index": index}
        )

    if root_kind == "pelvis":
        parent = "pelvis"
        offset = np.array([0.0, 0.0, hip_drop])
        for i in range(n_waist):
            child = "torso" if i == n_waist - 1 else f"waist_{i}_link"
            chain_joint(parent, child, offset + [0.0, 0.0, waist_step[i]], i, "waist")
            parent, offset = child, np.zeros(3)
        if n_waist == 0:
            urdf.joint("torso_joint", "fixed", "pelvis", "torso", offset)
        top, hips_on = "torso", "pelvis"
        hip_xyz = np.array([0.0, 0.0, 0.0])
    else:
        parent = "torso"
        for i in range(n_waist):
            child = "chest" if i == n_waist - 1 else f"waist_{i}_link"
            chain_joint(parent, child, np.array([0.0, 0.0, waist_step[i]]), i, "waist")
            parent = child
        top, hips_on = parent, "torso"
        hip_xyz = np.array([0.0, 0.0, -hip_drop])
    hip_width = float(rng.uniform(0.04, 0.1))

    # -- IMU --------------------------------------------------------------------
    has_imu = bool(rng.random() < 0.6)
    imu_rotated = False
    if has_imu:
        base = [(0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2), (math.pi, 0.0, 0.0), (0.0, 0.0, -math.pi)]
        choice = int(rng.integers(len(base)))
        imu_rotated = choice != 0
        rpy = np.array(base[choice]) + rng.normal(0.0, 0.02, 3)
        urdf.joint("imu_joint", "fixed", "torso", "imu_link", rng.uniform(-0.05, 0.05, 3), rpy)
    decoy_imu = root_kind == "pelvis" and bool(rng.random() < 0.5)
    if decoy_imu:
        urdf.joint("pelvis_imu_joint", "fixed", "pelvis", "imu_in_pelvis", (0.0, 0.0, 0.02))

    # -- head -------------------------------------------------------------------
    parent = top
    offset = np.array([0.0, 0.0, torso_height])
    for j in range(n_head):
        index = n_waist + j
        child = "head" if j == n_head - 1 else f"neck_{j}_link"
        chain_joint(parent, child, offset + [0.0, 0.0, head_step[j]], index, "head")
        parent, offset = child, np.zeros(3)
    camera_parent = parent

    # -- camera -----------------------------------------------------------------
    convention = ("optical", "body")[int(rng.integers(2))]
    tilt = float(rng.uniform(0.0, math.radians(35)))
    body_rpy = (float(rng.normal(0.0, 0.03)), tilt, float(rng.normal(0.0, 0.03)))
    mount_xyz = offset + [float(rng.uniform(0.02, 0.1)), float(rng.normal(0.0, 0.01)), camera_up]
    optical_mount = None
    if convention == "body":
        urdf.joint("camera_joint", "fixed", camera_parent, "camera_link", mount_xyz, body_rpy)
        camera_frame = "camera_link"
    else:
        optical_mount = ("child", "direct")[int(rng.integers(2))]
        if optical_mount == "child":
            urdf.joint("camera_joint", "fixed", camera_parent, "camera_link", mount_xyz, body_rpy)
            urdf.joint(
                "camera_optical_joint", "fixed", "camera_link", "camera_optical",
                (0.0, 0.0, 0.0), OPTICAL_IN_BODY_RPY,
            )  # fmt: skip
        else:
            rpy = _matrix_rpy(_rpy_matrix(body_rpy) @ _rpy_matrix(OPTICAL_IN_BODY_RPY))
            urdf.joint("camera_joint", "fixed", camera_parent, "camera_optical", mount_xyz, rpy)
        camera_frame = "camera_optical"

    # -- legs and feet ----------------------------------------------------------
    sole_links = bool(rng.random() < 0.5)
    sole_point = np.array([float(rng.uniform(-0.01, 0.03)), 0.0, -foot_height])
    soles = []
    for side, sign in (("l", 1.0), ("r", -1.0)):
        ankle = _leg(urdf, rng, hips_on, side, hip_xyz + [0.0, sign * hip_width, 0.0], thigh, shank)
        if sole_links:
            urdf.joint(f"{side}_sole_joint", "fixed", ankle, f"{side}_sole", sole_point)
            soles.append(f"{side}_sole")
        else:
            soles.append(ankle)

    # -- arms (move nothing the calibration sees) ------------------------------
    arms = bool(rng.random() < 0.5)
    if arms:
        for side, sign in (("l", 1.0), ("r", -1.0)):
            urdf.joint(
                f"{side}_shoulder_pitch", "revolute", top, f"{side}_upper_arm",
                (0.0, sign * 0.08, torso_height * 0.8), axis=(0, 1, 0), limits=(-3.0, 3.0),
            )  # fmt: skip
            urdf.joint(
                f"{side}_elbow", "revolute", f"{side}_upper_arm", f"{side}_forearm",
                (0.0, 0.0, -0.1), axis=(0, 1, 0), limits=(-2.4, 0.2),
            )  # fmt: skip

    # -- neck joints named in the config ----------------------------------------
    head_joints = [j for j in chain_joints if j["part"] == "head"]
    yaw_candidates = [j for j in head_joints if j["axis"] == "z"]
    neck_yaw = yaw_candidates[-1]["name"] if yaw_candidates else None
    start = yaw_candidates[-1]["index"] if yaw_candidates else -1
    pitch_candidates = [j for j in head_joints if j["axis"] == "y" and j["index"] > start]
    neck_pitch = pitch_candidates[0]["name"] if pitch_candidates else None
    modes = ["none"]
    if neck_yaw and neck_pitch:
        modes += ["both", "both"]
    if neck_yaw:
        modes.append("yaw")
    if neck_pitch:
        modes.append("pitch")
    neck = modes[int(rng.integers(len(modes)))]
    if neck not in ("both", "yaw"):
        neck_yaw = None
    if neck not in ("both", "pitch"):
        neck_pitch = None

    config: dict[str, Any] = {
        "format": "ipm-calibration-robot",
        "version": 1,
        "urdf": f"{name}.urdf",
        "torso_frame": "torso",
        "camera_frame": camera_frame,
        "camera_convention": convention,
        "sole_frames": soles,
    }
    if has_imu:
        config["imu_frame"] = "imu_link"
    if not sole_links:
        config["sole_offset"] = [float(v) for v in sole_point]
    if neck_yaw:
        config["neck_yaw_joint"] = neck_yaw
    if neck_pitch:
        config["neck_pitch_joint"] = neck_pitch

    R_camera, p_camera = urdf.pose[camera_frame]
    R_root_sole, p_root_sole = urdf.pose[soles[0]]
    ground = (p_root_sole + R_root_sole @ (sole_point if not sole_links else np.zeros(3)))[2]
    forward = R_camera @ (
        np.array([0, 0, 1.0]) if convention == "optical" else np.array([1.0, 0, 0])
    )
    description = {
        "seed": seed,
        "name": name,
        "root": root_kind,
        "n_waist": n_waist,
        "n_head": n_head,
        "chain": [f"{j['name']} ({j['type']})" for j in chain_joints],
        "continuous": [j["name"] for j in chain_joints if j["type"] == "continuous"],
        "neck": neck,
        "camera_convention": convention,
        "optical_mount": optical_mount,
        "camera_on": camera_parent,
        "imu": has_imu,
        "imu_rotated": imu_rotated,
        "decoy_imu": decoy_imu,
        "soles": "sole links" if sole_links else "ankle links + sole_offset",
        "arms": arms,
        "camera_height": float(p_camera[2] - ground),
        "camera_depression_deg": float(math.degrees(-math.asin(forward[2]))),
    }
    return ZooRobot(urdf.text(), config, description)


def write_robot(seed: int, directory: str | Path) -> tuple[Path, Path, dict[str, Any]]:
    """Write robot ``seed``'s URDF and config into ``directory``: (urdf, config, description)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    robot = generate_robot(seed)
    urdf_path = directory / robot.config["urdf"]
    config_path = directory / f"{robot.description['name']}.yaml"
    urdf_path.write_text(robot.urdf)
    config_path.write_text(yaml.safe_dump(robot.config, sort_keys=False))
    return urdf_path, config_path, robot.description
