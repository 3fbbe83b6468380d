"""Camera position offsets (camera_x, camera_y, camera_z [m]): prismatic virtual joints
along the camera's forward, left and up axes, their pose derivatives against finite
differences and Pinocchio, the export against yourdfpy, and the offsets file."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from robot_description.config import load_config
from robot_description.exceptions import OffsetError
from robot_description.export import calibrated_urdf_text, export_calibrated_urdf
from robot_description.model import RobotModel
from robot_description.offsets import (
    check_offset_names,
    file_unit,
    is_length,
    is_mount,
    offsets_mapping,
    parse_offset_list,
    read_offsets,
    shown_offset,
    split_camera,
    write_offsets,
)
from tests.conftest import EXAMPLES, THIRD_PARTY
from tests.robot_description.helpers import load_yourdfpy, random_joints

G1_URDF, G1_CONFIG = THIRD_PARTY["g1"]
TWO_CAMERAS = (EXAMPLES / "kidsize_two_cameras.urdf", EXAMPLES / "kidsize_two_cameras.yaml")

KIDSIZE_OFFSETS = (
    "torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw",
    "camera_x", "camera_y", "camera_z",
)  # fmt: skip
TWO_CAMERA_OFFSETS = (
    "torso_roll", "torso_pitch", "top/camera_roll", "neck_pitch", "neck_yaw",
    "top/camera_x", "top/camera_z",
    "bottom/camera_pitch", "bottom/camera_x", "bottom/camera_y", "bottom/camera_z",
)  # fmt: skip
G1_OFFSETS = (
    "torso_roll", "torso_pitch", "camera_roll", "camera_yaw",
    "camera_x", "camera_y", "camera_z", "joint:waist_pitch_joint",
)  # fmt: skip
#: (robot, config, offsets): the bundled robot, two cameras, a camera without a neck
#: (body convention, a waist between the torso and the legs' root)
CASES = [
    pytest.param(("kidsize", None, KIDSIZE_OFFSETS), id="kidsize"),
    pytest.param((*TWO_CAMERAS, TWO_CAMERA_OFFSETS), id="two-cameras"),
    pytest.param(
        (G1_URDF, G1_CONFIG, G1_OFFSETS),
        id="g1-no-neck",
        marks=pytest.mark.skipif(
            not G1_URDF.is_file(),
            reason=f"third-party URDF not found at {G1_URDF} (../shared/urdf)",
        ),
    ),
]


@pytest.fixture(params=CASES)
def case(request: pytest.FixtureRequest) -> tuple:
    return request.param


def _frames(model: RobotModel, rng: np.random.Generator, n: int):  # noqa: ANN202
    joints = random_joints(model, rng, n)
    quats = Rotation.from_euler("xyz", rng.normal(0, 0.08, (n, 3))).as_quat()
    cameras = rng.integers(0, len(model.camera_names), n)
    return joints, quats, cameras


def _pose_fd(function, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:  # noqa: ANN001
    jac = np.zeros((function.n_frames, len(x), 6))
    for k in range(len(x)):
        step = np.zeros_like(x)
        step[k] = eps
        plus, minus = function(x + step), function(x - step)
        delta = plus.R_world_camera @ np.swapaxes(minus.R_world_camera, -1, -2)
        jac[:, k, :3] = Rotation.from_matrix(delta).as_rotvec() / (2 * eps)
        jac[:, k, 3:] = (plus.t_world_camera - minus.t_world_camera) / (2 * eps)
    return jac


def test_length_columns_match_finite_differences_and_pinocchio(case) -> None:
    robot, config, offsets = case
    model = RobotModel.load(robot, config, offsets=offsets)
    assert [s.prismatic for s in model.sites] == [is_length(o) for o in offsets]
    rng = np.random.default_rng(11)
    joints, quats, cameras = _frames(model, rng, 30)
    function = model.pose_function(joints, quats, (0.1, -0.2, 0.3), cameras)
    x = rng.uniform(-0.1, 0.1, len(offsets))  # angles [rad] and lengths [m] alike
    poses, jac = function.with_jacobian(x)
    reference = model.camera_poses(joints, quats, (0.1, -0.2, 0.3), x, cameras)
    np.testing.assert_allclose(poses.R_world_camera, reference.R_world_camera, atol=1e-12)
    np.testing.assert_allclose(poses.t_world_camera, reference.t_world_camera, atol=1e-12)
    fd = _pose_fd(function, x)
    lengths = [k for k, o in enumerate(offsets) if is_length(o)]
    # (F, K): whether offset k belongs to frame f's camera (an unprefixed one: the only camera)
    owner = [split_camera(o)[0] for o in offsets]
    own = np.array([[c in (None, model.camera_names[i]) for c in owner] for i in cameras])
    scale = np.abs(jac[:, :, 3:]).max()
    assert np.abs(jac - fd).max() / scale < 1e-6
    # a shift turns nothing; it moves its own camera's frames by a unit vector, others not
    assert np.abs(jac[:, lengths, :3]).max() < 1e-12
    norms = np.linalg.norm(jac[:, lengths, 3:], axis=-1)
    np.testing.assert_allclose(norms[own[:, lengths]], 1.0, atol=1e-9)
    assert np.all(norms[~own[:, lengths]] == 0.0)
    # Pinocchio's frame Jacobians give the same torso-relative derivatives
    _, fast = function.torso_kinematics(x, with_derivative=True)
    q = model.configuration(joints, x)
    _, slow = model.torso_kinematics(q, with_derivative=True, cameras=cameras)
    for field in dataclasses.fields(slow):
        np.testing.assert_allclose(
            getattr(fast, field.name), getattr(slow, field.name), atol=1e-12, err_msg=field.name
        )


def test_shift_is_along_the_camera_axes_before_the_mount_rotations(case) -> None:
    """camera_x / y / z move the camera along its forward (optical z), left (optical -x)
    and up (optical -y) axes as the URDF mounts it; the mount rotations turn it about
    its shifted origin (they do not move it)."""
    robot, config, _ = case
    base = RobotModel.load(robot, config)
    prefix = f"{base.camera_names[-1]}/" if base.config.multi_camera else ""
    rotations = ("camera_roll", "camera_pitch", "camera_yaw")
    offsets = tuple(f"{prefix}{n}" for n in ("camera_x", "camera_y", "camera_z", *rotations))
    model = RobotModel.load(robot, config, offsets=offsets)
    rng = np.random.default_rng(12)
    joints, quats, _ = _frames(model, rng, 8)
    cameras = np.full(8, len(model.camera_names) - 1)
    function = model.pose_function(joints, quats, (0.0, 0.0, 0.0), cameras)
    zero = function(np.zeros(6))
    optical = zero.R_world_camera
    for k, axis in enumerate((optical[:, :, 2], -optical[:, :, 0], -optical[:, :, 1])):
        x = np.zeros(6)
        x[k] = 0.01
        np.testing.assert_allclose(
            function(x).t_world_camera - zero.t_world_camera, 0.01 * axis, atol=1e-12
        )
    shifted = np.array([0.01, -0.02, 0.015, 0.0, 0.0, 0.0])
    turned = np.array([0.01, -0.02, 0.015, 0.03, -0.02, 0.05])
    np.testing.assert_allclose(
        function(turned).t_world_camera, function(shifted).t_world_camera, atol=1e-12
    )
    np.testing.assert_allclose(
        function(turned).R_world_camera, function(turned * [0, 0, 0, 1, 1, 1]).R_world_camera,
        atol=1e-12,
    )  # fmt: skip


def test_export_adds_the_shift_to_the_mount_joint(case, tmp_path) -> None:
    """FK of the exported URDF at zero offsets equals the augmented model at the found
    offsets (Pinocchio and yourdfpy, 1e-9), every camera."""
    robot, config, offsets = case
    model = RobotModel.load(robot, config, offsets=offsets)
    rng = np.random.default_rng(13)
    for trial in range(3):
        x = rng.uniform(-0.1, 0.1, len(offsets))
        path = tmp_path / f"calibrated_{trial}.urdf"
        export_calibrated_urdf(model, dict(zip(offsets, x, strict=True)), path)
        exported = RobotModel(
            dataclasses.replace(model.config, urdf=path, imu_frame=model.imu_frame), offsets=()
        )
        reference = load_yourdfpy(path)
        frames = [c.frame for c in model.config.camera_specs] + [model.imu_frame]
        for _ in range(5):
            joints = {k: float(v[0]) for k, v in random_joints(model, rng).items()}
            pin.framesForwardKinematics(model.model, model.data, model.configuration(joints, x)[0])
            pin.framesForwardKinematics(
                exported.model, exported.data, exported.configuration(joints)[0]
            )
            reference.update_cfg(joints)
            for frame in frames:
                expected = model.data.oMf[model.frame_id(frame)].homogeneous
                np.testing.assert_allclose(
                    exported.data.oMf[exported.frame_id(frame)].homogeneous, expected, atol=1e-9
                )
                np.testing.assert_allclose(
                    reference.get_transform(frame, reference.base_link), expected, atol=1e-9
                )


def test_export_of_a_shift_changes_only_the_mount_translation(tmp_path) -> None:
    model = RobotModel.load("kidsize", offsets=("camera_x", "camera_z"))
    path = tmp_path / "c.urdf"
    path.write_text(calibrated_urdf_text(model, {"camera_x": 0.01, "camera_z": -0.01}))
    before = model.tree.joints
    after = RobotModel(dataclasses.replace(model.config, urdf=path), offsets=()).tree.joints
    mount = model.sites[0].joint
    moved = [n for n in after if not np.allclose(after[n].xyz, before[n].xyz)]
    turned = [n for n in after if not np.allclose(after[n].rotation, before[n].rotation)]
    assert moved == [mount] and turned == []
    # 1 cm forward (optical z) and 1 cm down (optical +y), in the mount origin's rotation
    np.testing.assert_allclose(
        after[mount].xyz - before[mount].xyz,
        before[mount].rotation @ np.array([0.0, 0.01, 0.01]),
        atol=1e-15,
    )


def test_names_of_length_offsets() -> None:
    assert check_offset_names(["camera_x", "camera_y", "camera_z"]) == (
        "camera_x", "camera_y", "camera_z",
    )  # fmt: skip
    assert parse_offset_list("torso_roll,top/camera_z") == ("torso_roll", "top/camera_z")
    assert is_length("top/camera_x") and not is_length("camera_yaw")
    assert not is_length("joint:camera_x") and is_mount("camera_y")
    assert [file_unit(n) for n in ("camera_z", "neck_yaw")] == ["m", "deg"]
    assert shown_offset("camera_x", 0.0123) == "+12.30 mm"
    assert shown_offset("neck_yaw", math.radians(1.4)) == "+1.4000 deg"
    with pytest.raises(OffsetError, match="unknown offset 'top/camera_w'"):
        check_offset_names(["top/camera_w"])
    with pytest.raises(OffsetError, match="a robot with one camera names its mount offsets"):
        RobotModel.load("kidsize", offsets=["top/camera_x"])
    with pytest.raises(OffsetError, match="this robot has several cameras; name the camera"):
        RobotModel.load(*TWO_CAMERAS, offsets=["camera_x"])


def test_a_config_lists_length_offsets(tmp_path) -> None:
    text = TWO_CAMERAS[1].read_text() + (
        "offsets: [torso_roll, torso_pitch, top/camera_roll, neck_pitch, neck_yaw, "
        "top/camera_x, bottom/camera_z]\n"
    )
    path = tmp_path / "two.yaml"
    path.write_text(text.replace("urdf: kidsize_two_cameras.urdf", f"urdf: {TWO_CAMERAS[0]}"))
    config = load_config(path)
    assert config.offsets[-2:] == ("top/camera_x", "bottom/camera_z")
    model = RobotModel(config)
    assert [s.kind for s in model.sites][-2:] == ["prismatic", "prismatic"]


def test_offsets_file_with_angles_and_lengths(tmp_path) -> None:
    path = tmp_path / "offsets.yaml"
    values = {"torso_roll": 0.12, "camera_x": 0.01, "neck_yaw": -0.024, "camera_z": -0.01}
    write_offsets(path, values, note="x")
    mapping = offsets_mapping(values)
    assert mapping["offsets_deg"] == pytest.approx(
        {"torso_roll": math.degrees(0.12), "neck_yaw": math.degrees(-0.024)}
    )
    assert mapping["offsets_m"] == {"camera_x": 0.01, "camera_z": -0.01}
    read = read_offsets(path)
    assert list(read) == ["torso_roll", "neck_yaw", "camera_x", "camera_z"]  # angles first
    assert read == pytest.approx(values, abs=1e-15)
    assert "offsets_m" not in offsets_mapping({"torso_roll": 0.1})  # angles only: as before
    head = "format: ipm-calibration-offsets\nversion: 1\n"
    path.write_text(head + "offsets_m: {camera_y: 0.002}\n")
    assert read_offsets(path) == {"camera_y": 0.002}


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("offsets_deg: {camera_x: 1.0}\n",
         r"key 'offsets_deg.camera_x': camera_x is a length; give it in metres under 'offsets_m'"),
        ("offsets_deg: {}\noffsets_m: {torso_roll: 0.1}\n",
         r"key 'offsets_m.torso_roll': torso_roll is an angle; give it in degrees"),
        ("offsets_deg: {}\noffsets_m: {camera_x: .nan}\n",
         r"key 'offsets_m.camera_x' must be a finite number of metres \(\|value\| <= 10\)"),
        ("offsets_deg: {}\noffsets_m: [camera_x]\n",
         r"key 'offsets_m' must map offset names to metres"),
        ("offsets_deg: {}\noffsets_m: {camera_x: 0.1, 1: 2}\n",
         r"key 'offsets_m': 1 is not an offset name"),
        ("offsets_deg: {camera_x: 1}\noffsets_m: {camera_x: 0.1}\n",
         r"keys 'offsets_deg', 'offsets_m': offset\(s\) \['camera_x'\] given more than once"),
        ("notes: 1\n", r"key 'offsets_deg' must map offset names to degrees"),
    ],
)  # fmt: skip
def test_bad_offsets_files_name_the_key(tmp_path, body, message) -> None:
    path = tmp_path / "offsets.yaml"
    path.write_text("format: ipm-calibration-offsets\nversion: 1\n" + body)
    with pytest.raises(OffsetError, match=r"offsets\.yaml: " + message):
        read_offsets(path)
