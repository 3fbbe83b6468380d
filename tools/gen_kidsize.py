"""Generate the bundled kidsize URDF (kept as a developer script in tools/)."""

import math
import sys


def inertial(mass, xyz, box):
    a, b, c = box
    ixx = mass * (b * b + c * c) / 12
    iyy = mass * (a * a + c * c) / 12
    izz = mass * (a * a + b * b) / 12
    return (
        f'    <inertial>\n      <origin xyz="{xyz}" rpy="0 0 0"/>\n      <mass value="{mass}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>\n    </inertial>\n'
    )


def link(name, mass=None, com="0 0 0", box=(0.03, 0.03, 0.03), visual=True):
    s = f'  <link name="{name}">\n'
    if mass is not None:
        s += inertial(mass, com, box)
        if visual:
            s += (
                f'    <visual>\n      <origin xyz="{com}" rpy="0 0 0"/>\n      <geometry><box size="{box[0]} {box[1]} {box[2]}"/></geometry>\n'
                f'      <material name="grey"/>\n    </visual>\n'
            )
    s += "  </link>\n"
    return s


def joint(name, kind, parent, child, xyz, rpy="0 0 0", axis=None, lower=-2.6, upper=2.6):
    s = f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n    <origin xyz="{xyz}" rpy="{rpy}"/>\n'
    if axis:
        s += f'    <axis xyz="{axis}"/>\n    <limit lower="{lower}" upper="{upper}" effort="6.0" velocity="6.0"/>\n'
    s += "  </joint>\n"
    return s


out = [
    '<?xml version="1.0"?>\n<!-- ipmcal bundled kid-size humanoid "kidsize" (20 DOF). Written for ipmcal, Apache-2.0.\n'
    "     Regenerate with tools/gen_kidsize.py. Standing straight, the soles are 0.310 m below the torso origin\n"
    '     and the camera is 0.500 m above the ground. -->\n<robot name="kidsize">\n'
    '  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>\n'
]
out.append(link("torso", 1.2, "0 0 0.06", (0.09, 0.14, 0.14)))
out.append(link("imu_link", 0.005, "0 0 0", (0.01, 0.01, 0.003), visual=False))
out.append(joint("imu_joint", "fixed", "torso", "imu_link", "-0.02 0.0 0.05"))
for side, sgn in (("l", 1), ("r", -1)):
    out.append(link(f"{side}_hip_yaw_link", 0.05, "0 0 -0.01", (0.03, 0.03, 0.02)))
    out.append(link(f"{side}_hip_roll_link", 0.08, "0 0 -0.01", (0.04, 0.03, 0.03)))
    out.append(link(f"{side}_thigh", 0.25, "0 0 -0.06", (0.04, 0.04, 0.12)))
    out.append(link(f"{side}_shank", 0.2, "0 0 -0.06", (0.035, 0.035, 0.12)))
    out.append(link(f"{side}_ankle_link", 0.05, "0 0 0", (0.03, 0.03, 0.03)))
    out.append(link(f"{side}_foot", 0.12, "0.01 0 -0.02", (0.14, 0.08, 0.02)))
    out.append(link(f"{side}_sole"))
    out.append(
        joint(
            f"{side}_hip_yaw",
            "revolute",
            "torso",
            f"{side}_hip_yaw_link",
            f"0 {sgn * 0.05} -0.02",
            axis="0 0 1",
            lower=-1.0,
            upper=1.0,
        )
    )
    out.append(
        joint(
            f"{side}_hip_roll",
            "revolute",
            f"{side}_hip_yaw_link",
            f"{side}_hip_roll_link",
            "0 0 -0.02",
            axis="1 0 0",
            lower=-0.8,
            upper=0.8,
        )
    )
    out.append(
        joint(
            f"{side}_hip_pitch",
            "revolute",
            f"{side}_hip_roll_link",
            f"{side}_thigh",
            "0 0 0",
            axis="0 1 0",
            lower=-2.0,
            upper=1.0,
        )
    )
    out.append(
        joint(
            f"{side}_knee",
            "revolute",
            f"{side}_thigh",
            f"{side}_shank",
            "0 0 -0.12",
            axis="0 1 0",
            lower=0.0,
            upper=2.6,
        )
    )
    out.append(
        joint(
            f"{side}_ankle_pitch",
            "revolute",
            f"{side}_shank",
            f"{side}_ankle_link",
            "0 0 -0.12",
            axis="0 1 0",
            lower=-1.4,
            upper=1.4,
        )
    )
    out.append(
        joint(
            f"{side}_ankle_roll",
            "revolute",
            f"{side}_ankle_link",
            f"{side}_foot",
            "0 0 0",
            axis="1 0 0",
            lower=-0.8,
            upper=0.8,
        )
    )
    out.append(joint(f"{side}_sole_joint", "fixed", f"{side}_foot", f"{side}_sole", "0.01 0 -0.03"))
    out.append(link(f"{side}_shoulder_link", 0.04, "0 0 0", (0.03, 0.03, 0.03)))
    out.append(link(f"{side}_upper_arm", 0.1, "0 0 -0.05", (0.03, 0.03, 0.10)))
    out.append(link(f"{side}_lower_arm", 0.08, "0 0 -0.05", (0.03, 0.03, 0.10)))
    out.append(
        joint(
            f"{side}_shoulder_pitch",
            "revolute",
            "torso",
            f"{side}_shoulder_link",
            f"0 {sgn * 0.085} 0.10",
            axis="0 1 0",
            lower=-3.0,
            upper=3.0,
        )
    )
    out.append(
        joint(
            f"{side}_shoulder_roll",
            "revolute",
            f"{side}_shoulder_link",
            f"{side}_upper_arm",
            f"0 {sgn * 0.015} 0",
            axis="1 0 0",
            lower=-1.6 if sgn > 0 else -0.3,
            upper=0.3 if sgn > 0 else 1.6,
        )
    )
    out.append(
        joint(
            f"{side}_elbow",
            "revolute",
            f"{side}_upper_arm",
            f"{side}_lower_arm",
            "0 0 -0.10",
            axis="0 1 0",
            lower=-2.4,
            upper=0.2,
        )
    )
out.append(link("neck_link", 0.04, "0 0 0.02", (0.03, 0.03, 0.04)))
out.append(link("head", 0.25, "0.01 0 0.03", (0.08, 0.09, 0.08)))
out.append(link("camera_link", 0.01, "0 0 0", (0.02, 0.03, 0.02), visual=False))
out.append(link("camera_optical"))
out.append(
    joint(
        "neck_yaw",
        "revolute",
        "torso",
        "neck_link",
        "0 0 0.13",
        axis="0 0 1",
        lower=-2.1,
        upper=2.1,
    )
)
out.append(
    joint(
        "neck_pitch",
        "revolute",
        "neck_link",
        "head",
        "0 0 0.04",
        axis="0 1 0",
        lower=-0.6,
        upper=1.3,
    )
)
out.append(joint("camera_joint", "fixed", "head", "camera_link", "0.03 0 0.03"))
out.append(
    joint(
        "camera_optical_joint",
        "fixed",
        "camera_link",
        "camera_optical",
        "0 0 0",
        rpy=f"{-math.pi / 2!r} 0 {-math.pi / 2!r}",
    )
)
out.append("</robot>\n")

open(sys.argv[1], "w").write("".join(out))
