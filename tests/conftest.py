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
