"""Shared fixtures: the bundled robot and the third-party URDFs in ../shared/urdf."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_URDF = REPO.parent / "shared" / "urdf"
EXAMPLES = REPO / "examples" / "robots"

#: (robot, config) for every robot the geometry is checked on.
THIRD_PARTY = {
    "op3": (SHARED_URDF / "robotis_op3" / "robotis_op3.urdf", EXAMPLES / "robotis_op3.yaml"),
    "wolfgang": (SHARED_URDF / "wolfgang_op" / "wolfgang.urdf", EXAMPLES / "wolfgang.yaml"),
}


def robot_cases() -> list:
    """pytest params: the bundled robot, plus OP3 and Wolfgang (skipped when absent)."""
    cases = [pytest.param(("kidsize", None), id="kidsize")]
    for name, (urdf, config) in THIRD_PARTY.items():
        marks = pytest.mark.skipif(
            not urdf.is_file(), reason=f"third-party URDF not found at {urdf} (../shared/urdf)"
        )
        cases.append(pytest.param((urdf, config), id=name, marks=marks))
    return cases


@pytest.fixture(params=robot_cases())
def robot_spec(request: pytest.FixtureRequest) -> tuple:
    return request.param


def roll_mount_urdf(robot, tmp_path: Path) -> Path:  # noqa: ANN001 - a RobotModel
    """The robot's URDF with camera_joint made revolute about the optical axis.

    Such a mount joint rotates the camera exactly as neck_roll does, so the two
    offsets cannot be told apart by any data.
    """
    fixed = (
        '<joint name="camera_joint" type="fixed">\n    <parent link="head"/>\n'
        '    <child link="camera_link"/>\n    <origin xyz="0.03 0 0.03" rpy="0 0 0"/>\n'
    )
    revolute = (
        '<joint name="camera_joint" type="revolute">\n    <parent link="head"/>\n'
        '    <child link="camera_link"/>\n    <origin xyz="0.03 0 0.03" rpy="0 0 0"/>\n'
        '    <axis xyz="1 0 0"/>\n    <limit lower="-1" upper="1" effort="1" velocity="1"/>\n'
    )
    assert fixed in robot.urdf_text
    path = tmp_path / "roll_mount.urdf"
    path.write_text(robot.urdf_text.replace(fixed, revolute))
    return path
