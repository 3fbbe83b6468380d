"""The main job through main(argv): simulate -> calibrate -> apply / ipm, and the demo."""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
import yaml

from calibrate.cli.program import COMMANDS, build_parser, main
from robot_description.offsets import read_offsets, write_offsets
from tests.conftest import THIRD_PARTY, opencv_undistort


def test_every_command_is_registered() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)


def test_simulate_calibrate_apply(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    assert (
        main(
            ["simulate", "--robot", "kidsize", "--out", str(data), "--frames", "400", "--seed", "3"]
        )
        == 0
    )
    truth = read_offsets(data / "truth.yaml")
    assert math.degrees(truth["torso_roll"]) == pytest.approx(7.0)
    out = tmp_path / "calib"
    capsys.readouterr()
    assert main(["calibrate", str(data), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    saved = yaml.safe_load((out / "calibration.yaml").read_text())
    assert saved == result
    for key in (
        "J_before", "J_after", "reduction_percent", "J_per_detection", "rms_m", "rms_before_m",
        "mean_error_m", "detections_used", "detections_removed", "method", "iterations",
        "evaluations", "seconds", "plausible", "estimator", "loss", "loss_scale",
    ):  # fmt: skip
        assert key in saved, key
    # the default: robust, its scale from the residuals (docs/calibration.md)
    assert saved["estimator"] == "robust" and saved["loss"] == "cauchy"
    assert saved["loss_scale_from_data"] is True and saved["loss_scale_unit"] == "m"
    assert saved["reduction_percent"] > 95 and saved["plausible"] is True
    found = read_offsets(out / "calibration.yaml")
    for name, value in truth.items():
        assert abs(math.degrees(found[name] - value)) < 0.1, name
    assert (out / "calibrated.urdf").is_file()
    # apply takes calibration.yaml and gives the same URDF
    again = tmp_path / "again.urdf"
    assert (
        main(["apply", str(out / "calibration.yaml"), "--robot", "kidsize", "--out", str(again)])
        == 0
    )
    from robot_description.urdf import UrdfTree, read_urdf

    first = UrdfTree.from_element(read_urdf(out / "calibrated.urdf")[1]).joints
    second = UrdfTree.from_element(read_urdf(again)[1]).joints
    assert set(first) == set(second)
    for name, joint in first.items():  # degrees in the file: equal to the last bits
        np.testing.assert_allclose(second[name].rotation, joint.rotation, atol=1e-13)
    # ipm: with the offsets the detections land on their markers
    ground = tmp_path / "ground.csv"
    assert (
        main(["ipm", str(data), "--offsets", str(out / "calibration.yaml"), "--out", str(ground)])
        == 0
    )
    rows = list(csv.DictReader(ground.open()))
    assert rows and set(rows[0]) == {"frame", "marker_id", "u", "v", "x", "y", "valid"}


def test_implausible_offsets_write_no_urdf(tmp_path, capsys) -> None:
    truth = tmp_path / "truth.yaml"
    write_offsets(
        truth,
        {
            "torso_roll": math.radians(20.0),
            "torso_pitch": 0.0,
            "neck_roll": 0.0,
            "neck_pitch": 0.0,
            "neck_yaw": 0.0,
        },
    )
    data = tmp_path / "data"
    assert main(["simulate", "--out", str(data), "--truth", str(truth), "--frames", "300"]) == 0
    out = tmp_path / "calib"
    assert main(["calibrate", str(data), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"implausible offsets \(torso_roll \+(19\.9|20\.0)\d deg; limit 15 deg\)", err)
    assert (out / "calibration.yaml").is_file() and not (out / "calibrated.urdf").exists()
    assert yaml.safe_load((out / "calibration.yaml").read_text())["plausible"] is False
    assert main(["calibrate", str(data), "--out", str(out), "--accept-implausible"]) == 0
    assert (out / "calibrated.urdf").is_file()


def test_bad_dataset_is_one_line_error(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "--out", str(data), "--frames", "30"]) == 0
    text = (data / "detections.csv").read_text().splitlines()
    fields = text[5].split(",")
    fields[1] = "311"
    text[5] = ",".join(fields)
    (data / "detections.csv").write_text("\n".join(text) + "\n")
    capsys.readouterr()
    assert main(["calibrate", str(data), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "detections.csv:6" in err and "311" in err and "Traceback" not in err


def test_ipm_on_third_party_robot_matches_independent_pose(tmp_path) -> None:
    """ipmcal ipm on an OP3 dataset agrees with the camera pose computed independently."""
    urdf, config = THIRD_PARTY["op3"]
    if not urdf.is_file():
        pytest.skip(f"third-party URDF not found at {urdf} (../shared/urdf)")
    import yourdfpy
    from scipy.spatial.transform import Rotation

    from calibrate.session.reader import load_dataset

    data = tmp_path / "op3"
    args = [
        "simulate",
        "--robot",
        str(urdf),
        "--config",
        str(config),
        "--out",
        str(data),
        "--frames",
        "40",
    ]
    assert main(args) == 0
    ground = tmp_path / "ground.csv"
    assert main(["ipm", str(data), "--out", str(ground)]) == 0
    rows = list(csv.DictReader(ground.open()))
    dataset = load_dataset(data)
    assert len(rows) == len(dataset.detections) > 50
    # independent chain: yourdfpy FK + the design note's steps in plain numpy + cv2 undistortion
    robot = yourdfpy.URDF.load(
        str(urdf), load_meshes=False, build_scene_graph=True, load_collision_meshes=False
    )
    cam = dataset.camera
    frames = dataset.frames
    worst = 0.0
    for i, row in enumerate(rows):
        f = int(np.flatnonzero(frames.frame_ids == int(row["frame"]))[0])
        robot.update_cfg({k: float(v[f]) for k, v in frames.joints.items()})
        T_body = {
            n: robot.get_transform(n, "body_link")
            for n in ("cam_link", "l_ank_roll_link", "r_ank_roll_link")
        }
        R_wi = Rotation.from_quat(frames.imu_quaternions[f]).as_matrix()  # IMU = body (no IMU link)
        soles = [
            T_body[s][:3, :3] @ [0, 0, -0.0305] + T_body[s][:3, 3]
            for s in ("l_ank_roll_link", "r_ank_roll_link")
        ]
        headings = [
            math.atan2(*(R_wi @ T_body[s][:3, 0])[[1, 0]])
            for s in ("l_ank_roll_link", "r_ank_roll_link")
        ]
        heading = math.atan2(sum(map(math.sin, headings)), sum(map(math.cos, headings)))
        c, s = math.cos(-heading), math.sin(-heading)
        R_wt = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ R_wi
        p_wt = -R_wt @ ((soles[0] + soles[1]) / 2)
        R_wc = R_wt @ T_body["cam_link"][:3, :3]
        t_wc = p_wt + R_wt @ T_body["cam_link"][:3, 3]
        xn = opencv_undistort(cam, np.array([[float(row["u"]), float(row["v"])]]))[0]
        d = R_wc @ np.array([xn[0], xn[1], 1.0])
        p = t_wc + (0 - t_wc[2]) / d[2] * d
        if row["valid"] == "1":
            worst = max(worst, abs(p[0] - float(row["x"])), abs(p[1] - float(row["y"])))
        if i > 400:
            break
    assert worst < 1e-6


@pytest.mark.slow
def test_demo_fast(tmp_path, capsys) -> None:
    assert main(["demo", "--fast", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "J [m^2]" in out and "torso_roll" in out
    saved = yaml.safe_load((tmp_path / "demo" / "calibration" / "calibration.yaml").read_text())
    assert abs(saved["offsets_deg"]["torso_roll"] - 7.0) < 0.05
    assert abs(saved["offsets_deg"]["neck_yaw"] - 1.4) < 0.05
    assert (tmp_path / "demo" / "calibration" / "calibrated.urdf").is_file()


@pytest.mark.slow
def test_demo_rendered(tmp_path, capsys) -> None:
    assert main(["demo", "--out", str(tmp_path / "demo"), "--frames", "120"]) == 0
    saved = yaml.safe_load((tmp_path / "demo" / "calibration" / "calibration.yaml").read_text())
    images = list((tmp_path / "demo" / "dataset" / "images").glob("frame_*.png"))
    assert len(images) == 120
    assert saved["reduction_percent"] > 95
    assert abs(saved["offsets_deg"]["torso_roll"] - 7.0) < 0.2
