"""Tests of robot_description.urdf: URDF text read safely, errors naming file and line."""

from __future__ import annotations

import pytest

from robot_description.exceptions import UrdfParseError
from robot_description.urdf import parse_urdf_text, read_urdf


def test_malformed_xml_names_file_and_line(tmp_path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(UrdfParseError, match=r"bad\.urdf:4: malformed XML"):
        read_urdf(path)


def test_other_root_element_is_not_a_robot() -> None:
    with pytest.raises(UrdfParseError, match="expected <robot>"):
        parse_urdf_text("<sdf/>", "x.urdf")


def test_external_entities_are_refused() -> None:
    text = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY e SYSTEM "file:///etc/passwd">]><robot name="r">&e;</robot>'
    with pytest.raises(UrdfParseError, match="ENTITY"):
        parse_urdf_text(text, "evil.urdf")
