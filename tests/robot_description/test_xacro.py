"""Xacro input: a .urdf.xacro of the kidsize robot loads like its URDF; failures are one line.

The xacro package is generated from the bundled kidsize URDF: the legs become
one ``<xacro:macro>`` used twice, some numbers ``${...}`` properties, and the
head an ``<xacro:include filename="$(find mypkg)/urdf/part.xacro"/>``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from calibrate.cli.program import main
from robot_description.config import resolve_config
from robot_description.model import RobotModel
from robot_description.urdf import bundled_path, read_urdf
from robot_description.xacro import (
    UnexpandedXacroError,
    XacroError,
    check_not_xacro,
    find_package,
    set_package_paths,
)

KIDSIZE = bundled_path("kidsize")
XACRO_NS = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'
INCLUDE = '<xacro:include filename="$(find mypkg)/urdf/part.xacro"/>'


@pytest.fixture(autouse=True)
def _clean_package_path(monkeypatch: pytest.MonkeyPatch):
    # hermetic: no package path from the machine, none left behind for other tests
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    set_package_paths([])
    yield
    set_package_paths([])


def _block(text: str, start: str, after: str, end: str) -> str:
    """The lines of ``text`` from the one holding ``start`` to the first ``end`` after ``after``."""
    first = text.rindex("\n", 0, text.index(start)) + 1
    last = text.index(end, text.index(after, first)) + len(end)
    return text[first : text.index("\n", last) + 1]


def kidsize_xacro(include: str = INCLUDE, extra: str = "", part_extra: str = "") -> tuple[str, str]:
    """(robot.urdf.xacro, part.xacro) texts that expand to the kidsize URDF."""
    urdf = KIDSIZE.read_text()
    legs = {
        side: _block(
            urdf, f'<link name="{side}_hip_yaw_link">', f'<child link="{side}_sole"/>', "</joint>"
        )
        for side in "lr"
    }
    head = urdf[urdf.index('  <link name="neck_link">') : urdf.index("</robot>")]
    assert all(block in urdf for block in (*legs.values(), head))
    body = re.sub(r'(name|link)="l_', r'\1="${side}_', legs["l"])
    body = body.replace('xyz="0 0.05 -0.02"', 'xyz="0 ${y} -0.02"')
    body = body.replace('xyz="0 0 -0.12"', 'xyz="0 0 -${shank_length}"')
    assert body.count("${shank_length}") == 2 and "${y}" in body
    macro = f'  <xacro:macro name="leg" params="side y">\n{body}  </xacro:macro>\n'
    text = urdf.replace(legs["l"], '  <xacro:leg side="l" y="0.05"/>\n')
    text = text.replace(legs["r"], '  <xacro:leg side="r" y="${-hip_y}"/>\n')
    text = text.replace(head, f"  {include}\n{extra}")
    text = text.replace('<mass value="1.2"/>', '<mass value="${torso_mass}"/>')
    properties = (
        '  <xacro:property name="torso_mass" value="1.2"/>\n'
        '  <xacro:property name="shank_length" value="0.12"/>\n'
        '  <xacro:property name="hip_y" value="0.05"/>\n'
    )
    text = text.replace(
        '<robot name="kidsize">\n', f'<robot name="kidsize" {XACRO_NS}>\n{properties}{macro}'
    )
    part = f'<?xml version="1.0"?>\n<robot {XACRO_NS}>\n{head}{part_extra}</robot>\n'
    return text, part


def make_package(root: Path, name: str = "mypkg", **texts: str) -> Path:
    """A ROS package ``root/name`` with urdf/robot.urdf.xacro and urdf/part.xacro; the xacro path."""
    robot, part = kidsize_xacro(**texts)
    package = root / name
    (package / "urdf").mkdir(parents=True)
    (package / "package.xml").write_text(
        f'<?xml version="1.0"?>\n<package format="3"><name>{name}</name></package>\n'
    )
    (package / "urdf" / "robot.urdf.xacro").write_text(robot)
    (package / "urdf" / "part.xacro").write_text(part)
    return package / "urdf" / "robot.urdf.xacro"


def frame_poses(model: pin.Model, q: np.ndarray) -> dict[str, np.ndarray]:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return {frame.name: data.oMf[i].homogeneous for i, frame in enumerate(model.frames)}


def assert_same_model(a: pin.Model, b: pin.Model) -> None:
    assert list(a.names) == list(b.names)
    assert [f.name for f in a.frames] == [f.name for f in b.frames]
    np.testing.assert_allclose([i.mass for i in a.inertias], [i.mass for i in b.inertias])
    rng = np.random.default_rng(12)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, a.nq)
        poses_a, poses_b = frame_poses(a, q), frame_poses(b, q)
        for name, pose in poses_a.items():
            np.testing.assert_allclose(pose, poses_b[name], atol=1e-12, err_msg=name)


def run_cli(argv: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capfd.readouterr()  # fd level: urdfdom's C++ output would be here too
    return code, out, err


def test_xacro_loads_like_the_urdf_through_package_path(tmp_path, capfd) -> None:
    xacro_file = make_package(tmp_path / "ws" / "src")
    for argv in (
        ["robot", str(xacro_file), "--package-path", str(tmp_path / "ws")],
        ["--package-path", str(tmp_path / "ws"), "robot", str(xacro_file)],
    ):
        code, out, err = run_cli(argv, capfd)
        assert (code, err) == (0, "")
        assert "camera_optical (optical)" in out and "20 (Pinocchio nq 20)" in out
    set_package_paths([tmp_path / "ws"])
    expanded = RobotModel(resolve_config(xacro_file))
    assert_same_model(expanded.plain_model, RobotModel(resolve_config("kidsize")).plain_model)
    assert "${" not in expanded.urdf_text and "xacro:" not in expanded.urdf_text


def test_xacro_through_ros_package_path_and_ament_prefix_path(tmp_path, capfd, monkeypatch) -> None:
    xacro_file = make_package(tmp_path / "ws")
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'nothing'}:{tmp_path / 'ws'}")
    assert run_cli(["robot", str(xacro_file)], capfd)[::2] == (0, "")
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    installed = make_package(tmp_path / "install" / "share")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "install"))
    assert run_cli(["robot", str(installed)], capfd)[::2] == (0, "")
    plain = RobotModel(resolve_config("kidsize")).plain_model
    assert_same_model(RobotModel(resolve_config(installed)).plain_model, plain)


def test_robot_given_as_package_url(tmp_path, capfd) -> None:
    make_package(tmp_path / "ws")
    argv = ["robot", "package://mypkg/urdf/robot.urdf.xacro", "--package-path", str(tmp_path)]
    assert run_cli(argv, capfd)[::2] == (0, "")


def test_relative_include_is_relative_to_the_including_file(tmp_path, monkeypatch) -> None:
    xacro_file = make_package(tmp_path / "ws", include='<xacro:include filename="part.xacro"/>')
    monkeypatch.chdir(tmp_path)  # not the file's folder
    _, robot = read_urdf(xacro_file)
    assert robot.find("link[@name='camera_optical']") is not None


def test_meshes_of_unknown_packages_do_not_stop_loading(tmp_path, capfd) -> None:
    meshes = (
        '  <link name="mesh_link"><visual><geometry>'
        '<mesh filename="package://unknown_pkg/meshes/x.stl"/></geometry></visual>'
        '<visual><geometry><mesh filename="file://$(find unknown_pkg)/meshes/y.stl"/>'
        "</geometry></visual></link>\n"
        '  <joint name="mesh_joint" type="fixed"><parent link="torso"/>'
        '<child link="mesh_link"/></joint>\n'
    )
    xacro_file = make_package(tmp_path / "ws", extra=meshes)
    code, _, err = run_cli(["robot", str(xacro_file), "--package-path", str(tmp_path)], capfd)
    assert (code, err) == (0, "")
    text, _ = read_urdf(xacro_file)
    assert "package://unknown_pkg/meshes/x.stl" in text
    assert "package://unknown_pkg/meshes/y.stl" in text  # the unresolved $(find), kept portable
    plain = tmp_path / "meshes.urdf"
    plain.write_text(
        KIDSIZE.read_text().replace(
            "</robot>", meshes.replace("$(find unknown_pkg)", "/no") + "</robot>"
        )
    )
    assert run_cli(["robot", str(plain)], capfd)[::2] == (0, "")


def _unknown_package(tmp_path: Path) -> Path:
    return make_package(tmp_path, include=INCLUDE.replace("mypkg", "nopkg"))


def _missing_include(tmp_path: Path) -> Path:
    return make_package(tmp_path, include=INCLUDE.replace("part.xacro", "missing.xacro"))


def _syntax_error(tmp_path: Path) -> Path:
    return make_package(tmp_path, part_extra='  <link name="broken">\n')


def _undefined_property(tmp_path: Path) -> Path:
    return make_package(
        tmp_path, extra='  <link name="x"><origin xyz="${no_such_property}"/></link>\n'
    )


def _plain_urdf_with_xacro(tmp_path: Path) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(KIDSIZE.read_text().replace('<mass value="1.2"/>', '<mass value="${m}"/>'))
    return path


def _urdfdom_rejects(tmp_path: Path) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(KIDSIZE.read_text().replace('<mass value="1.2"/>', '<mass value="abc"/>'))
    return path


def _urdfdom_rejects_expanded(tmp_path: Path) -> Path:
    robot, part = kidsize_xacro()
    path = make_package(tmp_path)
    path.write_text(robot.replace('value="${torso_mass}"', "value=\"${'abc'}\""))
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (_unknown_package, r"robot\.urdf\.xacro:\d+: ROS package 'nopkg' not found \(searched "),
        (
            _missing_include,
            r"robot\.urdf\.xacro:\d+: xacro: No such file or directory: \S*missing\.xacro$",
        ),
        (
            _syntax_error,
            r"part\.xacro:61: xacro: malformed XML: .*\(included from \S*robot\.urdf\.xacro\)$",
        ),
        (
            _undefined_property,
            r"robot\.urdf\.xacro:\d+: xacro: name 'no_such_property' is not defined",
        ),
        (
            _plain_urdf_with_xacro,
            r"this looks like xacro: .*robot\.urdf: line 10 has '\$\{m\}'; give the",
        ),
        (
            _urdfdom_rejects,
            r"robot\.urdf:10: urdfdom cannot load the URDF: Inertial: mass \[abc\] is not",
        ),
        (
            _urdfdom_rejects_expanded,
            r"robot\.urdf\.xacro: urdfdom cannot load the URDF: Inertial: mass",
        ),
    ],
    ids=lambda value: getattr(value, "__name__", "")[1:] or None,
)
def test_failures_are_one_line_and_exit_2(tmp_path, capfd, make, message) -> None:
    path = make(tmp_path)
    code, out, err = run_cli(["robot", str(path), "--package-path", str(tmp_path)], capfd)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1, err  # nothing else reached fd 2 (no urdfdom, no xacro)
    assert re.match(r"ipmcal robot: error: (/\S*/)?" + message, err), err
    assert "Traceback" not in err and "link.cpp" not in err


def test_undefined_property_names_the_line(tmp_path) -> None:
    xacro_file = make_package(tmp_path, extra='  <link name="x"><origin xyz="${nope}"/></link>\n')
    expected = 1 + xacro_file.read_text().split("\n").index(
        '  <link name="x"><origin xyz="${nope}"/></link>'
    )
    set_package_paths([tmp_path])
    with pytest.raises(XacroError) as raised:
        read_urdf(xacro_file)
    assert raised.value.line == expected


def test_unexpanded_xacro_only_where_urdfdom_reads() -> None:
    # as generated URDFs in the wild have: comments, element text, gazebo blocks, mesh names
    check_not_xacro(
        '<robot name="r"><!-- ${not code} <xacro:include filename="$(find x)"/> -->\n'
        '<link name="a"><visual><geometry><mesh filename="$(find x)/m.stl"/></geometry></visual>'
        '</link><gazebo><plugin filename="$(find y)/p.so"><ns>$(arg sim_ns)</ns></plugin></gazebo>'
        "<note>${text}</note></robot>",
        "r.urdf",
    )
    with pytest.raises(UnexpandedXacroError, match=r"r\.urdf: line 3 has '\$\(arg x\)'"):
        check_not_xacro('<robot name="r">\n<gazebo/>\n<joint name="$(arg x)"/></robot>', "r.urdf")
    with pytest.raises(UnexpandedXacroError, match="has '<xacro:macro'"):
        check_not_xacro('<robot name="r">\n<xacro:macro name="a"/></robot>', "r.urdf")


def test_package_search_semantics(tmp_path) -> None:
    root = tmp_path / "src"
    for relative, xml in (
        ("a/deep/named_dir", "<package><name>alpha</name></package>"),
        ("b", "<package/>"),  # no <name>: the directory's name
        ("b/inner", "<package><name>inner</name></package>"),  # inside a package: not one
        ("ignored/c", "<package><name>gamma</name></package>"),
    ):
        (root / relative).mkdir(parents=True)
        (root / relative / "package.xml").write_text(xml)
    (root / "ignored" / "COLCON_IGNORE").write_text("")
    set_package_paths([root])
    assert find_package("alpha") == (root / "a" / "deep" / "named_dir").resolve()
    assert find_package("b") == (root / "b").resolve()
    for hidden in ("inner", "gamma", "named_dir"):
        with pytest.raises(XacroError, match=f"ROS package '{hidden}' not found"):
            find_package(hidden)
    set_package_paths([root / "b"])  # the directory itself is the package
    assert find_package("b") == (root / "b").resolve()
    with pytest.raises(XacroError, match="--package-path: no such directory"):
        set_package_paths([tmp_path / "missing"])


def test_unknown_package_hint_names_the_folder_to_add(tmp_path, capfd) -> None:
    xacro_file = make_package(tmp_path / "ws")
    code, _, err = run_cli(["robot", str(xacro_file)], capfd)
    assert code == 2 and len(err.splitlines()) == 1
    assert f"add --package-path {tmp_path / 'ws'}" in err
