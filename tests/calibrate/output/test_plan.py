"""``ipmcal plan``: the trajectory (limits, coverage, order), its files, its prediction,
and ``ipmcal simulate --plan`` following it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from calibrate.cli.program import main
from calibrate.output.plan import (
    PlanError,
    Trajectory,
    _limits,
    _visible_counts,
    joint_trajectory_mapping,
    layout_rows,
    plan_trajectory,
    read_waypoints,
    stance,
    waypoints_csv,
)
from calibrate.session.dataset import Placement
from calibrate.session.reader import load_dataset
from calibrate.simulation.settings import default_camera
from calibrate.simulation.sweep import feet_level_quaternions, neck_sweep
from calibrate.simulation.truth import PAPER_TRUTH_DEG
from calibrate.targets.carpet.layout import default_carpet
from calibrate.targets.carpet.simulator import project_markers
from robot_description.model import RobotModel
from tests.conftest import THIRD_PARTY


def _robot(spec):  # noqa: ANN001, ANN202
    return RobotModel.load("kidsize") if spec == "kidsize" else RobotModel.load(*THIRD_PARTY[spec])


@pytest.mark.parametrize(
    "spec",
    [
        "kidsize",
        *(
            pytest.param(
                name, marks=pytest.mark.skipif(not THIRD_PARTY[name][0].is_file(), reason="no URDF")
            )
            for name in ("op3", "wolfgang")
        ),
    ],
)
def test_trajectory_within_limits_covers_carpet_short(spec, tmp_path) -> None:
    robot = _robot(spec)
    carpet, camera = default_carpet(), default_camera()
    layout = layout_rows(robot, carpet, camera, Placement())
    trajectory = plan_trajectory(layout, 40.0)
    assert trajectory.times[0] == 0.0 and trajectory.duration == pytest.approx(40.0)
    assert np.all(np.diff(trajectory.times) > 0)
    for j, name in enumerate(trajectory.joints):  # inside the URDF limits
        lo, hi = _limits(robot, name)
        assert lo - 1e-9 <= trajectory.positions[:, j].min()
        assert trajectory.positions[:, j].max() <= hi + 1e-9
    # no jumps: every 0.1 s step is small
    assert np.degrees(np.abs(np.diff(trajectory.positions, axis=0))).max() < 3.0
    # frames along the plan see the carpet, and together nearly every marker
    t = np.arange(0.0, 40.0, 0.5)
    joints = {k: np.full(len(t), v) for k, v in stance(robot).items()}
    joints.update(trajectory(t))
    counts = _visible_counts(robot, carpet, camera, Placement(), joints)
    assert counts.min() >= 5
    poses = robot.camera_poses(joints, feet_level_quaternions(robot, joints))
    ids = project_markers(carpet, camera, poses, 12.0).ids
    assert len(set(ids.tolist())) >= 0.9 * len(carpet.markers)
    # ordered to be short: less joint travel than the demo's sweep (its rows x its yaw span)
    frames = 401
    base = {k: np.full(frames, v) for k, v in stance(robot).items()}
    sweep = neck_sweep(robot, frames, np.random.default_rng(0), base)
    yaw = sweep[trajectory.joints[0]]
    demo_travel = min(6, frames // 20) * (yaw.max() - yaw.min())
    assert trajectory.path_length() < 0.8 * demo_travel


def test_waypoints_and_joint_trajectory_files(tmp_path) -> None:
    trajectory = Trajectory(
        ("neck_yaw", "neck_pitch"),
        np.array([0.0, 0.5, 1.25]),
        np.array([[0, 0.3], [0.2, 0.3], [0.2, 0.5]]),
    )
    path = tmp_path / "w.csv"
    path.write_text(waypoints_csv(trajectory))
    again = read_waypoints(path, RobotModel.load("kidsize"))
    assert again.joints == trajectory.joints
    np.testing.assert_allclose(again.times, trajectory.times)
    np.testing.assert_allclose(again.positions, trajectory.positions, atol=1e-6)
    np.testing.assert_allclose(again(np.array([0.25]))["neck_yaw"], [0.1], atol=1e-6)
    message = joint_trajectory_mapping(trajectory)
    assert message["joint_names"] == ["neck_yaw", "neck_pitch"]
    stamps = [
        p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
        for p in message["points"]
    ]
    np.testing.assert_allclose(stamps, trajectory.times)
    assert message["points"][0]["velocities"] == [0.0, 0.0]
    assert 0.0 < message["points"][1]["velocities"][0] < 0.4  # between the two slopes
    edge = Trajectory(("neck_yaw",), np.array([0.0, 1.9999999999, 3.0]), np.zeros((3, 1)))
    stamp = joint_trajectory_mapping(edge)["points"][1]["time_from_start"]
    assert stamp == {"sec": 2, "nanosec": 0}  # never nanosec = 1e9


@pytest.mark.parametrize(
    "text, message",
    [
        ("t,neck_yaw\n0,0\n1,0\n", "line 1 must be the header"),
        ("time_s,neck_yow\n0,0\n1,0\n", "column 'neck_yow' is not a movable joint"),
        ("time_s,neck_yaw\n0,0\n0,1\n", "line 3: time_s must start at >= 0 and increase"),
        ("time_s,neck_yaw\n0,0\n1,x\n", "line 3: not a number"),
        ("time_s,neck_yaw\n0,0\n1,0,2\n", "line 3: 3 values"),
        ("time_s,neck_yaw\n0,0\n", "needs two waypoints"),
    ],
)
def test_bad_waypoints_one_line_exit_2(tmp_path, capsys, text, message) -> None:
    plan = tmp_path / "waypoints.csv"
    plan.write_text(text)
    assert main(["simulate", "--plan", str(plan), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "d").exists()


def test_default_plan_no_longer_than_demo_sweep_prediction_holds(tmp_path, capsys) -> None:
    """The default plan (automatic duration, 30 Hz, a joint stream; one predicting
    session to be fast): at most as long as the default ``ipmcal demo`` sweep (its own
    settings), every offset predicted within 0.02 deg (3 s.e.), and a session simulated
    along it, recorded as the plan assumes, whose reported s.e. are within 1.3x of the
    prediction and whose every offset is within 0.02 deg (20 sessions per robot:
    tools/plan_check.py, docs/plan.md)."""
    from calibrate.targets.carpet.target import demo_settings

    demo = demo_settings()
    demo_sweep = demo.n_frames * demo.frame_interval  # the demo's sweep spans this [s]
    out = tmp_path / "plan"
    assert main(["plan", "--out", str(out), "--sessions", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    saved = yaml.safe_load((out / "plan.yaml").read_text())
    assert saved["format"] == "ipm-calibration-plan"
    assert saved["duration_s"] <= demo_sweep + 1e-9, (saved["duration_s"], demo_sweep)
    assert saved["frame_rate_hz"] == 30.0 and saved["joint_stream"] is True
    assert saved["frames"] == round(saved["duration_s"] * 30) + 1
    assert any("independent" in line for line in saved["assumes"])
    assert result["predicted_standard_errors_deg"] == saved["predicted_standard_errors_deg"]
    predicted = saved["predicted_standard_errors_deg"]
    assert set(predicted) == {"torso_roll", "torso_pitch", "neck_roll", "neck_pitch", "neck_yaw"}
    assert saved["target_met"] is True and 3 * max(predicted.values()) <= 0.02
    message = yaml.safe_load((out / "trajectory.yaml").read_text())
    assert message["joint_names"] == ["neck_yaw", "neck_pitch"]
    data = tmp_path / "data"
    waypoints = str(out / "waypoints.csv")
    simulate = ["simulate", "--plan", waypoints, "--frame-rate", "30", "--latency", "0"]
    assert main([*simulate, "--out", str(data), "--seed", "5"]) == 0
    dataset = load_dataset(data)
    assert len(dataset.frames) == saved["frames"] and dataset.joint_stream is not None
    planned = read_waypoints(waypoints)
    stamps = dataset.frames.stamps - dataset.frames.stamps[0]
    recorded = dataset.frame_joints()["neck_pitch"]
    # the encoders read the plan minus the offset, plus noise
    expected = planned(stamps)["neck_pitch"] - math.radians(0.9)
    assert np.abs(recorded - expected).max() < 0.01
    calib = tmp_path / "calib"
    assert main(["calibrate", str(data), "--out", str(calib), "--no-report"]) == 0
    calibration = yaml.safe_load((calib / "calibration.yaml").read_text())
    measured = calibration["standard_errors_deg"]
    for name, value in predicted.items():
        assert 1 / 1.3 <= measured[name] / value <= 1.3, (name, measured[name], value)
    for name, value in calibration["offsets_deg"].items():  # the paper-like truth
        assert abs(value - PAPER_TRUTH_DEG[name]) <= 0.02, (name, value)
    # --frames beyond the plan's length is an error
    too_many = str(saved["frames"] + 1)
    assert main([*simulate, "--out", str(tmp_path / "x"), "--frames", too_many]) == 2
    assert f"lasts {saved['duration_s']:g} s" in capsys.readouterr().err


def test_short_plan_per_frame_joints_says_target_missed(tmp_path, capsys) -> None:
    """A 10 s plan at the demo's 10 Hz with one joint reading per frame misses the
    target and says how long would do."""
    out = tmp_path / "plan"
    args = ["plan", "--out", str(out), "--duration", "10", "--frame-rate", "10"]
    assert main([*args, "--per-frame-joints", "--sessions", "1"]) == 0
    printed = capsys.readouterr().out
    assert (
        "NOT every offset within 0.02 deg" in printed and "one joint reading per frame" in printed
    )
    saved = yaml.safe_load((out / "plan.yaml").read_text())
    assert saved["frames"] == 101 and saved["joint_stream"] is False
    assert saved["target_met"] is False and saved["duration_for_target_s"] > 10


def test_plan_errors(tmp_path, capsys) -> None:
    assert main(["plan", "--out", str(tmp_path / "p"), "--duration", "-1"]) == 2
    assert "--duration must be > 0" in capsys.readouterr().err
    assert main(["plan", "--out", str(tmp_path / "p"), "--rows", "0"]) == 2
    assert "--rows must be >= 1" in capsys.readouterr().err
    assert main(["plan", "--out", str(tmp_path / "p"), "--camera", str(tmp_path / "no.yaml")]) == 2
    assert "no.yaml: cannot read camera file" in capsys.readouterr().err
    # a robot placed far from the carpet sees nothing of it
    with pytest.raises(PlanError, match="sees"):
        layout_rows(
            RobotModel.load("kidsize"), default_carpet(), default_camera(), Placement(x=-30.0)
        )
