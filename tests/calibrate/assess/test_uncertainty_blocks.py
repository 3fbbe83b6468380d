"""Time-block clusters: with the EKF's orientation the sandwich clusters by seconds, not frames.

The EKF's roll/pitch error is correlated over about a second (its
autocorrelation is 0.4 at 1 s and below 0.1 at 2 s on the simulator's
BMI088, docs/report.md), so every frame of a couple of seconds errs together
and a frame-clustered sandwich is too small (spread / s.e. up to 1.3,
tools/se_honesty.py). ``orientation: imu`` clusters by time blocks of
``EKF_BLOCK_SECONDS``; ``orientation: frames`` (per-frame errors) by robot state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibrate.assess.selfcheck import run_loss, run_uncertainty
from calibrate.assess.uncertainty import (
    EKF_BLOCK_SECONDS,
    cluster_labels,
    reported_uncertainty,
    resolve_block_seconds,
)
from calibrate.exceptions import CalibrationError
from calibrate.pipeline import calibrate_dataset
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel


def session(orientation: str, frames: int, seed: int):  # noqa: ANN201
    robot = RobotModel.load("kidsize")
    truth = paper_truth(robot.offsets)
    sim = simulate(
        robot, truth, SimulationSettings(n_frames=frames, orientation=orientation, seed=seed)
    )
    return sim, np.array([truth[k] for k in robot.offsets])


def test_imu_sessions_cluster_by_time_blocks_and_frames_sessions_by_state() -> None:
    imu, _ = session("imu", 50, 0)  # 5 s at 10 Hz
    run = calibrate_dataset(imu.dataset)
    problem = run.fitted
    assert resolve_block_seconds(problem, None) == EKF_BLOCK_SECONDS == 2.0
    labels = cluster_labels(problem, EKF_BLOCK_SECONDS)
    stamps = imu.dataset.frames.stamps[problem.pose_index]
    # consecutive frames share a block: 0-2 s, 2-4 s, 4-5 s of the session
    assert sorted(set(labels.tolist())) == [0, 1, 2]
    np.testing.assert_array_equal(labels, np.floor((stamps - stamps.min()) / 2.0))
    uncertainty = run_uncertainty(run)
    assert uncertainty.block_seconds == 2.0 and uncertainty.n_frames == 3
    assert uncertainty.to_mapping()["cluster_block_s"] == 2.0
    # one robot state per cluster on request, and for per-frame orientation
    np.testing.assert_array_equal(cluster_labels(problem, 0.0), problem.pose_index)
    frames, _ = session("frames", 50, 0)
    frames_run = calibrate_dataset(frames.dataset)
    assert resolve_block_seconds(frames_run.fitted, None) == 0.0
    assert run_uncertainty(frames_run).n_frames == len(np.unique(frames_run.fitted.pose_index))
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(CalibrationError, match="block_seconds"):
            resolve_block_seconds(problem, bad)


def test_ekf_sessions_time_blocks_widen_the_se_and_cover_the_truth() -> None:
    """30-s EKF sessions, seeds 0-4: the reported (time-block) s.e. are wider than the
    frame-clustered ones, and every offset of every seed lies within 3 of them; with
    frame clusters one does not (seed 4: neck_roll 3.2 s.e. off)."""
    worst_blocks, worst_frames, ratios = 0.0, 0.0, []
    for seed in range(5):
        sim, truth = session("imu", 300, seed)
        run = calibrate_dataset(sim.dataset)
        x = run.result.x
        loss, scale = run_loss(run)
        blocks = run_uncertainty(run)
        frames = reported_uncertainty(run.fitted, x, loss=loss, scale=scale, block_seconds=0.0)
        assert blocks.block_seconds == 2.0 and frames.block_seconds == 0.0
        assert blocks.n_frames <= 16 < frames.n_frames
        ratios.append(blocks.standard_errors / frames.standard_errors)
        worst_blocks = max(worst_blocks, float(np.max(np.abs(x - truth) / blocks.standard_errors)))
        worst_frames = max(worst_frames, float(np.max(np.abs(x - truth) / frames.standard_errors)))
    assert float(np.exp(np.mean(np.log(ratios)))) > 1.15
    assert worst_blocks <= 3.0 < worst_frames


def test_a_session_of_few_time_blocks_says_its_standard_errors_are_uncertain() -> None:
    """60 frames at 10 Hz with the EKF: 6 s, three 2-s blocks; the t factor of one or two
    degrees of freedom makes such s.e. useless as a yardstick, and the line says so. The
    same frames with per-frame orientation errors are 60 clusters: no caveat."""
    imu, _ = session("imu", 60, 4)
    frames, _ = session("frames", 60, 4)
    few = calibrate_dataset(imu.dataset).selfcheck.uncertainty
    many = calibrate_dataset(frames.dataset).selfcheck.uncertainty
    assert few.n_frames == 3 and many.n_frames == 60
    message = few.frames_needed().message
    assert message.endswith(
        "; but these standard errors rest on only 3 time blocks of 2 s (the EKF's orientation "
        "errors are correlated over seconds), so they are themselves uncertain several times "
        "over: record at least 20 s"
    ), message
    assert "rest on only" not in many.frames_needed().message
    assert few.frames_needed().to_mapping()["message"] == message
