"""Several cameras (issue #14): robot config v2, dataset v2, the model, one joint solve.

The robot is ``examples/robots/kidsize_two_cameras.urdf``: the bundled kid-size
robot plus a second camera on the head, 4 cm lower and pitched 40 deg down.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibrate.dataset import CameraModel, load_dataset, write_dataset
from calibrate.exceptions import DatasetError
from calibrate.simulate import SimulationSettings, default_camera, simulate
from robot_description.config import load_config, resolve_config
from robot_description.exceptions import IpmcalError, RobotConfigError
from robot_description.model import RobotModel

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "robots"
TWO_URDF = EXAMPLES / "kidsize_two_cameras.urdf"
TWO_CONFIG = EXAMPLES / "kidsize_two_cameras.yaml"
BUNDLED_URDF = Path(__file__).resolve().parents[1] / "robot_description" / "bundled" / "kidsize.urdf"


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
