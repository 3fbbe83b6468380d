"""Several cameras: robot config v2, dataset v2, the model, one joint solve.

The robot is ``examples/robots/kidsize_two_cameras.urdf``: the bundled kid-size
robot plus a second camera on the head, 4 cm lower and pitched 40 deg down.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.exceptions import DatasetError
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.settings import SimulationSettings, default_camera
from calibrate.targets.carpet.simulator import simulate
from ipm.camera import CameraModel
from robot_description.config import load_config, resolve_config
from robot_description.exceptions import RobotConfigError
from robot_description.model import RobotModel
from robot_description.plumbing.errors import IpmcalError
from tests.conftest import REPO

EXAMPLES = REPO / "examples" / "robots"
TWO_URDF = EXAMPLES / "kidsize_two_cameras.urdf"
TWO_CONFIG = EXAMPLES / "kidsize_two_cameras.yaml"
BUNDLED_URDF = REPO / "robot_description" / "bundled" / "kidsize.urdf"


def two_camera_model(offsets=None) -> RobotModel:
    return RobotModel.load(TWO_URDF, TWO_CONFIG, offsets=offsets)


#: a true offset for every default offset of the two-camera kid-size robot [deg]
TRUTH_DEG = {
    "torso_roll": 7.0, "torso_pitch": -1.2, "top/camera_roll": 0.6, "neck_pitch": 0.9,
    "neck_yaw": 1.4, "bottom/camera_roll": -0.5, "bottom/camera_pitch": 0.8,
    "bottom/camera_yaw": -0.7,
}  # fmt: skip


def cameras() -> dict[str, CameraModel]:
    bottom = dataclasses.replace(
        default_camera(), camera_matrix=np.array([[470.0, 0, 321.0], [0, 471.0, 238.0], [0, 0, 1]])
    )
    return {"top": default_camera(), "bottom": bottom}


# ------------------------------------------------------------------ robot config v2


def test_example_urdf_is_the_bundled_robot_plus_a_camera() -> None:
    """The example is the bundled URDF with only the second camera's links and joints added."""
    bundled, example = BUNDLED_URDF.read_text(), TWO_URDF.read_text()
    kept = [line for line in example.splitlines() if "bottom_camera" not in line]
    assert set(bundled.splitlines()) <= set(kept)
    assert example.count('name="bottom_camera') == 4  # 2 links, 2 joints


def test_config_v2_cameras_and_default_offsets() -> None:
    config = load_config(TWO_CONFIG)
    assert config.camera_names == ("top", "bottom")
    assert config.multi_camera
    assert config.camera_spec("bottom").frame == "bottom_camera_optical"
    assert config.camera_frame == "camera_optical"  # the first camera's
    assert config.offsets == tuple(TRUTH_DEG)
    mapping = config.to_mapping()
    assert mapping["version"] == 2 and "camera_frame" not in mapping
    assert mapping["cameras"]["bottom"] == {"frame": "bottom_camera_optical", "convention": "optical"}


def test_config_v1_is_one_camera_named_camera() -> None:
    config = resolve_config("kidsize")
    assert config.camera_names == ("camera",)
    assert not config.multi_camera
    assert config.to_mapping()["version"] == 1
    assert RobotModel(config).camera_names == ("camera",)


def test_config_v2_round_trip(tmp_path) -> None:
    config = load_config(TWO_CONFIG)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(config.to_mapping(), sort_keys=False))
    again = load_config(path)
    assert again.camera_specs == config.camera_specs
    assert again.offsets == config.offsets


def _write_config(tmp_path, **changes) -> Path:
    mapping = yaml.safe_load(TWO_CONFIG.read_text())
    mapping["urdf"] = str(TWO_URDF)
    for key, value in changes.items():
        if value is None:
            mapping.pop(key, None)
        else:
            mapping[key] = value
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(mapping, sort_keys=False))
    return path


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"version": 1}, r"unknown key\(s\) \['cameras'\]"),
        ({"camera_frame": "camera_optical"}, r"key 'camera_frame' and key 'cameras' both given"),
        ({"cameras": {"top": {"frame": "nope"}}}, r"key 'cameras.top.frame'.*'nope'"),
        ({"cameras": {"top": {"frame": "camera_optical", "convention": "x"}}}, r"convention"),
        ({"cameras": {"a b": {"frame": "camera_optical"}}}, r"'a b' is not a camera name"),
        ({"cameras": None}, r"missing key 'cameras'"),
        (
            {"offsets": ["torso_roll", "camera_roll"]},
            r"offset 'camera_roll': this robot has several cameras; name the camera "
            r"\(top/camera_roll, bottom/camera_roll\)",
        ),
        ({"offsets": ["torso_roll", "side/camera_roll"]}, r"camera 'side' does not exist; close names: bottom, top"),
        ({"offsets": ["top/torso_roll"]}, r"a camera prefix goes with a mount offset"),
        ({"offsets": ["top/neck_roll", "top/camera_roll"]}, r"are the same offset"),
    ],
)
def test_config_v2_errors(tmp_path, changes, message) -> None:
    with pytest.raises(IpmcalError, match=message):
        load_config(_write_config(tmp_path, **changes))


def test_one_camera_config_refuses_camera_prefix(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    mapping = yaml.safe_load((BUNDLED_URDF.with_suffix(".yaml")).read_text())
    mapping.update(urdf=str(BUNDLED_URDF), offsets=["torso_roll", "camera/camera_roll"])
    path.write_text(yaml.safe_dump(mapping))
    with pytest.raises(RobotConfigError, match=r"one camera names its mount offsets without"):
        load_config(path)


# ------------------------------------------------------------------------- dataset v2


def small_session(n_frames: int = 30, seed: int = 0, **settings):
    model = two_camera_model()
    truth = {k: math.radians(v) for k, v in TRUTH_DEG.items()}
    return simulate(
        model,
        truth,
        SimulationSettings(n_frames=n_frames, seed=seed, **settings),
        cameras=cameras(),
        robot_reference=str(TWO_URDF),
        robot_config_reference=str(TWO_CONFIG),
    )


def test_dataset_v2_round_trip(tmp_path) -> None:
    dataset = small_session().dataset
    assert dataset.camera_names == ("top", "bottom")
    write_dataset(dataset, tmp_path / "d")
    text = (tmp_path / "d" / "dataset.yaml").read_text()
    mapping = yaml.safe_load(text)
    assert mapping["version"] == 2 and set(mapping["cameras"]) == {"top", "bottom"}
    assert "camera" not in mapping
    header = (tmp_path / "d" / "frames.csv").read_text().splitlines()[0].split(",")
    assert "camera" in header
    loaded = load_dataset(tmp_path / "d")
    assert loaded.camera_names == ("top", "bottom")
    np.testing.assert_array_equal(loaded.frame_cameras(), dataset.frame_cameras())
    for name, model in dataset.camera_models.items():
        np.testing.assert_array_equal(loaded.camera_models[name].camera_matrix, model.camera_matrix)
    np.testing.assert_array_equal(loaded.detections.pixels, dataset.detections.pixels)
    for key, values in dataset.frames.joints.items():
        np.testing.assert_array_equal(loaded.frames.joints[key], values)


def _edit(folder: Path, name: str, old: str, new: str) -> None:
    path = folder / name
    path.write_text(path.read_text().replace(old, new, 1))


def test_dataset_v2_errors(tmp_path) -> None:
    write_dataset(small_session(n_frames=4).dataset, tmp_path / "d")
    folder = tmp_path / "d"
    frames = (folder / "frames.csv").read_text()
    _edit(folder, "frames.csv", ",bottom\n", ",side\n")
    with pytest.raises(DatasetError, match=r"frames.csv:3: column 'camera': camera 'side' is not"):
        load_dataset(folder)
    lines = frames.splitlines()
    column = lines[0].split(",").index("camera")
    stripped = [",".join(f for i, f in enumerate(line.split(",")) if i != column) for line in lines]
    (folder / "frames.csv").write_text("\n".join(stripped) + "\n")
    with pytest.raises(DatasetError, match=r"frames.csv:1: missing column 'camera'"):
        load_dataset(folder)
    (folder / "frames.csv").write_text(frames)
    _edit(folder, "dataset.yaml", "version: 2", "version: 1")
    with pytest.raises(DatasetError, match=r"cameras: several cameras need 'version: 2'"):
        load_dataset(folder)
    _edit(folder, "dataset.yaml", "version: 1", "version: 2")
    _edit(folder, "dataset.yaml", "  bottom:\n    width: 640", "  bottom:\n    width: -1")
    with pytest.raises(DatasetError, match=r"dataset.yaml: cameras.bottom"):
        load_dataset(folder)


def test_dataset_v1_has_one_camera_named_camera(tmp_path) -> None:
    model = RobotModel.load("kidsize")
    dataset = simulate(model, {}, SimulationSettings(n_frames=3)).dataset
    assert dataset.cameras is None and dataset.camera_names == ("camera",)
    write_dataset(dataset, tmp_path / "d")
    mapping = yaml.safe_load((tmp_path / "d" / "dataset.yaml").read_text())
    assert mapping["version"] == 1 and "camera" in mapping and "cameras" not in mapping
    assert "camera" not in (tmp_path / "d" / "frames.csv").read_text().splitlines()[0].split(",")


# ------------------------------------------------------------------------- the model


def _random_frames(model: RobotModel, rng: np.random.Generator, n: int):
    from scipy.spatial.transform import Rotation

    joints = {k: rng.uniform(-0.4, 0.4, n) for k in model.joint_names}
    quaternions = Rotation.from_euler("xy", rng.normal(0.0, 0.05, (n, 2))).as_quat()
    return joints, quaternions


def test_pose_function_per_camera_matches_one_camera_models() -> None:
    """Each frame's pose is its camera's: the same as a one-camera (v1) config of that
    camera gives with the same offsets, and the Jacobian matches finite differences."""
    model = two_camera_model()
    rng = np.random.default_rng(4)
    joints, quaternions = _random_frames(model, rng, 8)
    cameras_of = np.array([0, 1, 1, 0, 1, 0, 0, 1])
    x = rng.normal(0.0, 0.05, len(model.offsets))
    poses = model.pose_function(joints, quaternions, (0.1, -0.2, 0.3), cameras_of)
    reference = model.camera_poses(joints, quaternions, (0.1, -0.2, 0.3), x, cameras=cameras_of)
    np.testing.assert_allclose(poses(x).R_world_camera, reference.R_world_camera, atol=1e-12)
    np.testing.assert_allclose(poses(x).t_world_camera, reference.t_world_camera, atol=1e-12)
    values = dict(zip(model.offsets, x, strict=True))
    for index, name in enumerate(model.camera_names):
        spec = model.config.camera_spec(name)
        single = dataclasses.replace(
            model.config, cameras=(), camera_frame=spec.frame, camera_convention=spec.convention
        )
        mine = {n: v for n, v in values.items() if "/" not in n or n.startswith(name + "/")}
        one = RobotModel(single, offsets=[n.removeprefix(name + "/") for n in mine])
        rows = cameras_of == index
        expected = one.camera_poses(
            {k: v[rows] for k, v in joints.items()}, quaternions[rows], (0.1, -0.2, 0.3),
            list(mine.values()),
        )  # fmt: skip
        np.testing.assert_allclose(reference.t_world_camera[rows], expected.t_world_camera, atol=1e-12)
        np.testing.assert_allclose(reference.R_world_camera[rows], expected.R_world_camera, atol=1e-12)
    assert np.abs(np.diff(reference.t_world_camera[[0, 1]], axis=0)).max() > 0.01
    _, jacobian = poses.with_jacobian(x)
    for k in range(len(x)):
        step = np.zeros_like(x)
        step[k] = 1e-6
        plus, minus = poses(x + step), poses(x - step)
        dt = (plus.t_world_camera - minus.t_world_camera) / 2e-6
        np.testing.assert_allclose(jacobian[:, k, 3:], dt, atol=1e-7)
        dR = (plus.R_world_camera - minus.R_world_camera) / 2e-6 @ np.swapaxes(
            reference.R_world_camera, 1, 2
        )
        phi = np.stack([dR[:, 2, 1], dR[:, 0, 2], dR[:, 1, 0]], axis=1)
        np.testing.assert_allclose(jacobian[:, k, :3], phi, atol=1e-7)
        mount = model.offsets[k].partition("/")[0] if "/" in model.offsets[k] else None
        if mount is not None:  # a camera's mount moves that camera's frames only
            other = cameras_of != model.camera_names.index(mount)
            assert np.abs(jacobian[other, k]).max() == 0.0


def check_export(model: RobotModel, offsets: dict[str, float], path: Path) -> None:
    """The exported URDF (yourdfpy FK) equals the augmented model at ``offsets`` for every
    camera frame and the IMU, to 1e-9."""
    import pinocchio as pin

    from robot_description.export import export_calibrated_urdf
    from tests.robot_description.test_model import load_yourdfpy

    export_calibrated_urdf(model, offsets, path)
    reference = load_yourdfpy(path)
    x = np.array([offsets.get(n, 0.0) for n in model.offsets])
    rng = np.random.default_rng(5)
    frames = [c.frame for c in model.config.camera_specs] + [model.imu_frame]
    for _ in range(10):
        joints = {k: float(rng.uniform(-0.5, 0.5)) for k in model.joint_names}
        pin.framesForwardKinematics(model.model, model.data, model.configuration(joints, x)[0])
        reference.update_cfg(joints)
        for frame in frames:
            np.testing.assert_allclose(
                reference.get_transform(frame, reference.base_link),
                model.data.oMf[model.frame_id(frame)].homogeneous,
                atol=1e-9,
            )


def test_export_writes_every_camera_mount(tmp_path) -> None:
    model = two_camera_model()
    rng = np.random.default_rng(6)
    check_export(
        model, dict(zip(model.offsets, rng.uniform(-0.1, 0.1, len(model.offsets)), strict=True)),
        tmp_path / "calibrated.urdf",
    )  # fmt: skip
    text = (tmp_path / "calibrated.urdf").read_text()
    original = TWO_URDF.read_text()
    for joint in ("camera_joint", "bottom_camera_joint"):  # both mounts moved
        line = next(i for i in text.splitlines() if f'name="{joint}"' in i)
        start = text.index(line)
        assert text[start : start + 300] != original[original.index(line) : original.index(line) + 300]


# -------------------------------------------------------------------- one joint solve


def _run(dataset, **kwargs):
    from calibrate.pipeline import CalibrationSettings, calibrate_dataset

    dataset = dataclasses.replace(dataset, root=Path("."))
    return calibrate_dataset(dataset, CalibrationSettings(**kwargs))


def test_joint_calibration(tmp_path) -> None:
    from calibrate.output.summary import summary_table
    from calibrate.results import write_results

    simulation = small_session(n_frames=80, seed=2)
    run = _run(simulation.dataset)
    se = run.selfcheck.uncertainty.standard_errors
    for (name, value), s in zip(run.result.offsets.items(), se, strict=True):
        error = abs(value - simulation.truth[name])
        assert error < max(4 * s, math.radians(0.01)), (name, math.degrees(error))
    assert [r.name for r in run.cameras] == ["top", "bottom"]
    for r in run.cameras:
        assert r.detections_used > 500 and r.after["rms_m"] < 0.01 < r.before["rms_m"]
        assert r.alone_x is not None and "torso_roll" in r.alone_offsets
    assert run.cameras[1].mount_offsets == (
        "bottom/camera_roll", "bottom/camera_pitch", "bottom/camera_yaw"
    )
    table = summary_table(run)
    assert "per camera" in table and "bottom alone" in table
    paths = write_results(run, tmp_path / "out")
    written = yaml.safe_load(paths["calibration"].read_text())
    assert set(written["cameras"]) == {"top", "bottom"}
    assert set(written["offsets_deg"]) == set(TRUTH_DEG)
    assert written["robot_config"]["version"] == 2
    check_export(run.bound.robot, run.offsets, tmp_path / "again.urdf")
    assert (tmp_path / "again.urdf").read_text() == paths["urdf"].read_text()


def test_joint_standard_errors_smaller_than_either_camera_alone() -> None:
    """Shared offsets: the joint fit's standard errors are below those of each camera
    alone (both cameras with the paper's five, so both alone fits estimate the same).

    Averaged over three seeds: both cameras' images of one robot state share its
    encoder and IMU errors (the standard errors cluster by state), so a second
    camera cannot average those out, and in a single session the joint s.e. of
    a torso offset can come out just above the better camera's (seed 3:
    torso_roll 0.0234 against 0.0211 deg)."""
    offsets = (
        "torso_roll", "torso_pitch", "neck_pitch", "neck_yaw", "top/camera_roll",
        "bottom/camera_roll",
    )  # fmt: skip
    model = two_camera_model(offsets)
    truth = {n: math.radians(TRUTH_DEG[n]) for n in offsets}
    joint: dict[str, list[float]] = {n: [] for n in offsets[:4]}
    alone: dict[tuple[str, str], list[float]] = {}
    for seed in (3, 4, 5):
        simulation = simulate(
            model, truth, SimulationSettings(n_frames=80, seed=seed), cameras=cameras(),
            robot_reference=str(TWO_URDF), robot_config_reference=str(TWO_CONFIG),
        )  # fmt: skip
        run = _run(simulation.dataset, offsets=offsets)
        se = dict(zip(run.problem.offsets, run.selfcheck.uncertainty.standard_errors, strict=True))
        for name in offsets[:4]:
            joint[name].append(se[name])
        for camera in run.cameras:
            own = dict(zip(camera.alone_offsets, camera.alone_standard_errors, strict=True))
            assert set(own) == {*offsets[:4], f"{camera.name}/camera_roll"}
            for name in offsets[:4]:
                alone.setdefault((camera.name, name), []).append(own[name])
    for (camera, name), values in alone.items():
        assert np.mean(joint[name]) < np.mean(values), (camera, name, joint[name], values)


def test_version_1_and_one_camera_version_2_agree(tmp_path) -> None:
    """A one-camera dataset written as version 2 (cameras: {camera: ...}, a camera
    column) calibrates exactly as the same data in version 1."""
    model = RobotModel.load("kidsize")
    from calibrate.simulation.truth import paper_truth

    dataset = simulate(model, paper_truth(model.offsets), SimulationSettings(n_frames=60)).dataset
    write_dataset(dataset, tmp_path / "v1")
    v2 = dataclasses.replace(
        dataset,
        cameras={"camera": dataset.camera},
        frames=dataclasses.replace(
            dataset.frames, cameras=np.full(len(dataset.frames), "camera", dtype=object)
        ),
    )
    write_dataset(v2, tmp_path / "v2")
    assert yaml.safe_load((tmp_path / "v2" / "dataset.yaml").read_text())["version"] == 2
    from calibrate.pipeline import calibrate_dataset

    a = calibrate_dataset(load_dataset(tmp_path / "v1"))
    b = calibrate_dataset(load_dataset(tmp_path / "v2"))
    np.testing.assert_array_equal(a.result.x, b.result.x)
    assert a.problem.n_detections == b.problem.n_detections
    assert b.cameras == []


# ------------------------------------------------------------- rendered sessions, bags


@cache
def rendered_session():
    """A small rendered two-camera session: 12 robot states, 24 images."""
    return small_session(n_frames=12, seed=5, render=True)


def _check_rendered_run(run, truth: dict[str, float], tmp_path: Path, sigmas: float = 4.0) -> None:
    """Every offset within ``sigmas`` standard errors of the truth (these sessions are
    small: tools/cameras_accuracy.py measures big ones); every camera calibrated alone
    too; the exported URDF exact."""
    se = dict(zip(run.problem.offsets, run.selfcheck.uncertainty.standard_errors, strict=True))
    for name, value in run.result.offsets.items():
        assert abs(value - truth[name]) < sigmas * se[name], (name, math.degrees(value - truth[name]))
    assert len(run.cameras) == 2 and all(c.alone_x is not None for c in run.cameras)
    check_export(run.bound.robot, run.offsets, tmp_path / "calibrated.urdf")


def test_rendered_two_camera_kidsize(tmp_path) -> None:
    simulation = rendered_session()
    assert simulation.images is not None and len(simulation.images) == 24
    counts = {c: int((simulation.dataset.detection_cameras() == c).sum()) for c in ("top", "bottom")}
    assert min(counts.values()) > 60, counts
    _check_rendered_run(_run(simulation.dataset), simulation.truth, tmp_path)


ROMEO = Path("/work/shared/urdf/romeo/romeo_small.urdf")
if not ROMEO.is_file():  # the repository's sibling folder (tests/conftest.py)
    from tests.conftest import SHARED_URDF

    ROMEO = SHARED_URDF / "romeo" / "romeo_small.urdf"


@pytest.mark.skipif(not ROMEO.is_file(), reason=f"third-party URDF not found at {ROMEO}")
def test_rendered_romeo_stereo(tmp_path) -> None:
    model = RobotModel.load(ROMEO, EXAMPLES / "romeo_stereo.yaml")
    assert model.camera_names == ("left", "right")
    truth = {n: math.radians(v) for n, v in zip(model.offsets, TRUTH_DEG.values(), strict=True)}
    truth["torso_roll"] = math.radians(2.0)
    simulation = simulate(
        model, truth, SimulationSettings(n_frames=8, seed=6, render=True),
        cameras={"left": default_camera(), "right": default_camera()},
        robot_reference=str(ROMEO), robot_config_reference=str(EXAMPLES / "romeo_stereo.yaml"),
    )  # fmt: skip
    _check_rendered_run(_run(simulation.dataset), simulation.truth, tmp_path)


def test_detect_per_camera_folder(tmp_path) -> None:
    """A rendered two-camera dataset keeps each camera's images in images/<camera>/;
    ipmcal detect finds the same markers in them as the simulator's detector did."""
    from calibrate.cli.program import main
    from calibrate.simulation.writer import write_simulation

    simulation = rendered_session()
    write_simulation(simulation, tmp_path / "d")
    assert sorted(p.name for p in (tmp_path / "d" / "images").iterdir()) == ["bottom", "top"]
    assert (tmp_path / "d" / "images" / "bottom" / "frame_0001.png").is_file()
    assert "image" not in (tmp_path / "d" / "frames.csv").read_text().splitlines()[0].split(",")
    (tmp_path / "d" / "detections.csv").unlink()
    assert main(["detect", str(tmp_path / "d")]) == 0
    detected = load_dataset(tmp_path / "d").detections
    np.testing.assert_array_equal(detected.frame_ids, simulation.dataset.detections.frame_ids)
    np.testing.assert_allclose(detected.pixels, simulation.dataset.detections.pixels, atol=1e-9)


def _two_camera_bag(path: Path, simulation) -> Path:
    """The session as a robot publishes it: two image topics with their CameraInfo, joint
    states and the IMU orientation at 100 Hz on the cameras' clock."""
    from rosbags.rosbag2 import Writer
    from scipy.interpolate import CubicSpline
    from scipy.spatial.transform import Rotation, Slerp

    from tests.calibrate.session.rosbag.bags import (
        EPOCH_NS,
        NS,
        TS,
        image_msg,
        imu_msg,
        info_msg,
        joint_msg,
    )

    dataset = simulation.dataset
    frames = dataset.frames
    states = np.flatnonzero(frames.cameras == "top")
    stamps = frames.stamps[states]
    grid = np.round(np.arange(stamps[0] - 0.3, stamps[-1] + 0.3, 0.01), 9)
    names = list(frames.joints)
    joints = CubicSpline(stamps, np.column_stack([frames.joints[n][states] for n in names]))(grid)
    rotations = Rotation.from_quat(frames.imu_quaternions[states])
    orientation = Slerp(stamps, rotations)(np.clip(grid, stamps[0], stamps[-1])).as_quat()
    ns = lambda t: int(EPOCH_NS + round(float(t) * NS))  # noqa: E731
    messages = []
    for row, image in enumerate(simulation.images):
        camera, t = str(frames.cameras[row]), ns(frames.stamps[row])
        model = dataset.camera_models[camera]
        messages.append((f"/{camera}/image_raw", "sensor_msgs/msg/Image", t, image_msg(image, t)))
        messages.append(
            (f"/{camera}/camera_info", "sensor_msgs/msg/CameraInfo", t, info_msg(model, t))
        )
    for k, t in enumerate(grid):
        messages.append(
            ("/joint_states", "sensor_msgs/msg/JointState", ns(t), joint_msg(names, joints[k], ns(t)))
        )
        messages.append(
            ("/imu/data", "sensor_msgs/msg/Imu", ns(t),
             imu_msg(ns(t), orientation[k], (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), 1e-4))
        )  # fmt: skip
    messages.sort(key=lambda m: m[2])
    with Writer(path, version=9) as writer:
        connections = {}
        for topic, kind, t, message in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, kind, typestore=TS)
            writer.write(connections[topic], t + 1_000_000, TS.serialize_cdr(message, kind))
    return path


def test_two_camera_bag_through_from_bag_and_calibrate(tmp_path) -> None:
    from calibrate.cli.program import main

    simulation = rendered_session()
    direct = _run(simulation.dataset).result.offsets
    bag = _two_camera_bag(tmp_path / "bag", simulation)
    code = main([
        "from-bag", str(bag), "--out", str(tmp_path / "ds"), "--robot", str(TWO_URDF),
        "--config", str(TWO_CONFIG), "--camera", "top:/top/image_raw:/top/camera_info",
        "--camera", "bottom:/bottom/image_raw:/bottom/camera_info", "--no-joint-stream",
    ])  # fmt: skip
    assert code == 0
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.camera_names == ("top", "bottom")
    assert dataset.images[1] == "images/bottom/frame_0001.png"
    np.testing.assert_array_equal(dataset.frame_cameras(), simulation.dataset.frame_cameras())
    assert len(dataset.detections) == len(simulation.dataset.detections)
    calibrate = ["calibrate", str(tmp_path / "ds"), "--out", str(tmp_path / "cal"), "--no-report"]
    assert main(calibrate) == 0
    from robot_description.offsets import read_offsets

    found = read_offsets(tmp_path / "cal" / "calibration.yaml")
    error = {k: math.degrees(found[k] - direct[k]) for k in direct}
    assert set(found) == set(direct) and max(map(abs, error.values())) < 0.005, error


def test_camera_only_mode_against_known_torso_offsets(tmp_path) -> None:
    """A second camera calibrated later: --fix-from the first camera's calibration holds
    the torso and neck offsets, only the new camera's mount is estimated."""
    from calibrate.cli.program import main
    from calibrate.results import write_results
    from robot_description.offsets import read_offsets

    model = two_camera_model()
    truth = {k: math.radians(v) for k, v in TRUTH_DEG.items()}

    def session(camera: str, seed: int):
        return simulate(
            model, truth, SimulationSettings(n_frames=60, seed=seed),
            cameras={camera: cameras()[camera]},
            robot_reference=str(TWO_URDF), robot_config_reference=str(TWO_CONFIG),
        ).dataset  # fmt: skip

    first = _run(session("top", 7))  # the default set without the absent camera's mount
    assert first.problem.offsets == (
        "torso_roll", "torso_pitch", "top/camera_roll", "neck_pitch", "neck_yaw"
    )
    write_results(first, tmp_path / "top")
    write_dataset(session("bottom", 8), tmp_path / "bottom")
    args = ["calibrate", str(tmp_path / "bottom"), "--out", str(tmp_path / "cal"), "--no-report"]
    assert main([*args, "--fix-from", str(tmp_path / "top" / "calibration.yaml")]) == 0
    written = yaml.safe_load((tmp_path / "cal" / "calibration.yaml").read_text())
    known = read_offsets(tmp_path / "top" / "calibration.yaml")
    assert set(written["fixed_offsets_deg"]) == set(known)
    found = read_offsets(tmp_path / "cal" / "calibration.yaml")
    for name in ("bottom/camera_roll", "bottom/camera_pitch", "bottom/camera_yaw"):
        assert abs(math.degrees(found[name] - truth[name])) < 0.1, name
        assert written["standard_errors_deg"][name] > 0
    for name, value in known.items():  # held, not estimated: exactly the given values
        assert found[name] == pytest.approx(value, abs=1e-12)
        assert written["standard_errors_deg"][name] == 0.0
    check_export(model, found, tmp_path / "again.urdf")
    assert (tmp_path / "again.urdf").read_text() == (tmp_path / "cal" / "calibrated.urdf").read_text()
    # --fix NAME=DEG: explicit values; NAME alone: 0 (or the --fix-from file's)
    from calibrate.cli.options import fixed_offsets

    assert fixed_offsets("torso_roll=7,torso_pitch", None) == {
        "torso_roll": math.radians(7.0), "torso_pitch": 0.0
    }
    assert fixed_offsets("neck_yaw", str(tmp_path / "top" / "calibration.yaml")) == {
        "neck_yaw": known["neck_yaw"]
    }
    assert main([*args, "--fix", "torso_roll=abc"]) == 2


def test_ipm_and_ground_mapper_per_camera(tmp_path) -> None:
    """ipmcal ipm maps each detection with its camera; GroundMapper(camera="bottom")
    gives the same point for a frame of that camera, and the true markers."""
    from calibrate.cli.program import main
    from calibrate.results import write_results
    from ipm.exceptions import IpmError
    from ipm.runtime import GroundMapper

    simulation = small_session(n_frames=40, seed=9, noise_px=0.0)
    dataset = simulation.dataset
    write_dataset(dataset, tmp_path / "d")
    run = _run(dataset)
    write_results(run, tmp_path / "cal")
    calibration = tmp_path / "cal" / "calibration.yaml"
    assert main(["ipm", str(tmp_path / "d"), "--offsets", str(calibration),
                 "--out", str(tmp_path / "ipm.csv")]) == 0  # fmt: skip
    lines = (tmp_path / "ipm.csv").read_text().splitlines()
    assert lines[0] == "frame,marker_id,u,v,x,y,valid,camera"
    rows = [line.split(",") for line in lines[1:]]
    targets = dataset.marker_positions()
    xy = np.array([[float(r[4]), float(r[5])] for r in rows])
    assert np.median(np.linalg.norm(xy - targets, axis=1)) < 0.01
    row = next(i for i, r in enumerate(rows) if r[7] == "bottom")
    frame = dataset.frames.row_of([int(rows[row][0])])[0]
    joints = {k: float(v[frame]) for k, v in dataset.frames.joints.items()}
    mapper = GroundMapper(
        TWO_URDF, dataset.camera_models["bottom"], camera="bottom", config=TWO_CONFIG,
        offsets=calibration,
    )  # fmt: skip
    point = mapper.ground_point(
        [float(rows[row][2]), float(rows[row][3])], joints, dataset.frames.imu_quaternions[frame]
    )
    np.testing.assert_allclose(point[:2], xy[row], atol=1e-9)
    with pytest.raises(IpmError, match=r"the robot has cameras top, bottom; name one"):
        GroundMapper(TWO_URDF, dataset.camera_models["top"], config=TWO_CONFIG)


def test_report_per_camera() -> None:
    """report.md of a joint calibration: a Cameras section with each camera's numbers and
    its calibration alone, and every figure per camera (Figs. 6/7 from its own clusters).
    (The figures are built, not saved: saving them is the report's own tests' work.)"""
    import matplotlib.pyplot as plt

    from calibrate.output.report import cameras_markdown
    from calibrate.output.report_figures import camera_figures

    simulation = small_session(n_frames=20, seed=10, false_positive_rate=0.05)
    run = _run(simulation.dataset)
    figures = camera_figures(run)
    assert set(figures) == {"top", "bottom"}
    carpet_ids = set(simulation.dataset.carpet.ids.tolist())
    for camera, figs in figures.items():
        assert {"fig5", "fig7", "fig8", "fig9", "coverage"} <= set(figs)
        assert figs["fig9"].file == f"{camera}_fig9_after_calibration.png"
        assert figs["fig7"].caption.startswith(f"Camera {camera}:")
        assert figs["fig7"].layers["marker_id"] in carpet_ids
        # the camera's own detections only
        view = run.problem.camera_view(camera)
        assert int(figs["coverage"].layers["counts"].sum()) == view.n_detections
    text = "\n".join(cameras_markdown(run, figures))
    assert "## Cameras" in text and "### Camera top" in text and "bottom alone" in text
    for figs in figures.values():
        for fig in figs.values():
            plt.close(fig.figure)


def test_report_command_rebuilds_joint_and_camera_only_runs(tmp_path) -> None:
    """ipmcal report rebuilds a joint calibration and a camera-only one from their
    calibration.yaml: the same offsets and statistics."""
    from calibrate.pipeline import CalibrationSettings, calibrate_dataset, rebuild_run
    from calibrate.results import write_results

    simulation = small_session(n_frames=20, seed=11)
    write_dataset(simulation.dataset, tmp_path / "d")
    dataset = load_dataset(tmp_path / "d")
    held = {"torso_roll": math.radians(7.0), "torso_pitch": math.radians(-1.2)}
    for name, fixed in (("joint", None), ("held", held)):
        run = calibrate_dataset(dataset, CalibrationSettings(fixed=fixed))
        write_results(run, tmp_path / name, dataset_path=str(tmp_path / "d"))
        again, _ = rebuild_run(tmp_path / name)
        assert again.problem.offsets == run.problem.offsets
        np.testing.assert_allclose(again.result.x, run.result.x, atol=1e-12)
        assert again.after["rms_m"] == pytest.approx(run.after["rms_m"], rel=1e-9)
        assert again.offsets == pytest.approx(run.offsets, abs=1e-12)


def test_several_cameras_with_a_joint_stream_and_held_offsets() -> None:
    """Composes with the latency: a two-camera session with joints.csv and late image
    stamps gives the time offset, with and without held offsets."""
    model = two_camera_model()
    truth = {k: math.radians(v) for k, v in TRUTH_DEG.items()}
    dataset = simulate(
        model, truth, SimulationSettings(n_frames=50, seed=4, latency=0.025), cameras=cameras(),
        robot_reference=str(TWO_URDF), robot_config_reference=str(TWO_CONFIG),
    ).dataset  # fmt: skip
    assert dataset.joint_stream is not None and dataset.version == 2
    for fixed in (None, {"torso_roll": truth["torso_roll"]}):
        run = _run(dataset, fixed=fixed)
        assert run.bound.time_offset == pytest.approx(-0.025, abs=0.002)
        assert ("torso_roll" in run.problem.offsets) == (fixed is None)
        assert run.offsets["torso_roll"] == pytest.approx(truth["torso_roll"], abs=math.radians(0.1))
