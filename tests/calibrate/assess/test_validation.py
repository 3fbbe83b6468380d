"""Held-out validation, error tables by distance / bearing, misplaced markers."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest

from calibrate.assess.validation import (
    error_by_bearing,
    error_by_distance,
    error_stats,
    held_out_mask,
    held_out_validation,
    main_cluster,
    misplaced_markers,
    misread_detections,
    robot_polar,
)
from calibrate.exceptions import CalibrationError
from calibrate.pipeline import calibrate_dataset
from calibrate.session.dataset import Placement
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.layout import Carpet
from calibrate.targets.carpet.simulator import simulate
from robot_description.model import RobotModel

MOVED_ID = 37


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def simulation(false_positives: float = 0.05):  # noqa: ANN201
    robot = kidsize()
    settings = SimulationSettings(n_frames=300, seed=5, false_positive_rate=false_positives)
    return simulate(robot, paper_truth(robot.offsets), settings)


@cache
def moved_carpet(dx: float, dy: float) -> Carpet:
    """The default carpet with marker MOVED_ID moved by (dx, dy) [m] in the layout only."""
    carpet = simulation().dataset.carpet
    markers = [
        dataclasses.replace(m, x=m.x + dx, y=m.y + dy) if m.id == MOVED_ID else m
        for m in carpet.markers
    ]
    return Carpet(carpet.dictionary, carpet.size, tuple(markers))


@cache
def run(moved: tuple[float, float] | None = None):  # noqa: ANN201
    dataset = simulation().dataset
    if moved is not None:
        dataset = dataclasses.replace(dataset, carpet=moved_carpet(*moved))
    return calibrate_dataset(dataset)


# ----------------------------------------------------------------------------- misplaced markers
@pytest.mark.parametrize("shift", [(0.05, 0.0), (0.03, -0.04), (0.0, 0.05)])
def test_marker_moved_5cm_in_the_layout_is_flagged(shift) -> None:
    r = run(shift)
    result = misplaced_markers(r.problem, r.result.x)
    assert [m.marker_id for m in result.flagged] == [MOVED_ID]
    flagged = result.flagged[0]
    # the detections put the marker where it really is (the simulation's position)
    real = simulation().dataset.carpet.marker(MOVED_ID)
    np.testing.assert_allclose(flagged.apparent_position, (real.x, real.y), atol=0.005)
    np.testing.assert_allclose(flagged.offset, -np.array(shift), atol=0.005)
    assert flagged.z >= result.z_limit and np.linalg.norm(flagged.offset) >= result.min_offset_m


def test_no_marker_flagged_on_a_correct_layout() -> None:
    r = run()
    result = misplaced_markers(r.problem, r.result.x)
    assert result.flagged == []
    inlier_ids = r.problem.marker_ids_all[r.problem.inlier_index]
    assert len(result.markers) + len(result.untested) == len(np.unique(inlier_ids))


def test_misplaced_statistic_matches_an_independent_computation() -> None:
    r = run((0.05, 0.0))
    p, x = r.problem, r.result.x
    result = misplaced_markers(p, x, neighbours=4)
    points, _ = p.ground_points(x)
    ids = p.marker_ids_all[p.inlier_index]
    carpet = p.bound.dataset.carpet
    means = {}
    for marker_id in np.unique(ids):
        position = carpet.positions[carpet.index_of([marker_id])[0]]
        means[int(marker_id)] = (points[ids == marker_id, :2] - position).mean(axis=0)
    m = result.by_id(MOVED_ID)
    np.testing.assert_allclose(m.mean, means[MOVED_ID], atol=1e-12)
    own = carpet.positions[carpet.index_of([MOVED_ID])[0]]
    others = [k for k in means if k != MOVED_ID]
    gaps = [np.linalg.norm(carpet.positions[carpet.index_of([k])[0]] - own) for k in others]
    nearest = [others[i] for i in np.argsort(gaps, kind="stable")[:4]]
    reference = np.median([means[k] for k in nearest], axis=0)
    np.testing.assert_allclose(m.reference, reference, atol=1e-12)
    errors = points[ids == MOVED_ID, :2] - own
    spread = math.sqrt(np.mean(np.sum((errors - errors.mean(axis=0)) ** 2, axis=1)))
    assert m.z == pytest.approx(
        np.linalg.norm(m.mean - reference) / (spread / math.sqrt(len(errors)))
    )


def test_misplaced_thresholds_and_errors() -> None:
    r = run((0.05, 0.0))
    lenient = misplaced_markers(r.problem, r.result.x, min_offset_m=0.06)
    assert lenient.flagged == []  # 5 cm is below a 6 cm materiality limit
    few = misplaced_markers(r.problem, r.result.x, min_detections=10**6)
    assert few.markers == () and len(few.untested) > 0
    with pytest.raises(CalibrationError, match="min_detections must be >= 2"):
        misplaced_markers(r.problem, r.result.x, min_detections=1)
    with pytest.raises(CalibrationError, match="marker 9999 was not tested"):
        lenient.by_id(9999)


# ----------------------------------------------------------------------------- held out
def test_held_out_markers_are_left_out_of_the_fit_and_measured() -> None:
    r = run()
    p = r.problem
    held, ids = held_out_mask(p, "markers", 0.2)
    carpet = p.bound.dataset.carpet
    seen = np.unique(p.marker_ids_all)
    assert len(ids) == len(seen[2::5])  # every 5th marker by distance
    assert set(np.unique(p.marker_ids_all[held])) == set(ids.tolist())
    distance, _ = robot_polar(carpet.positions[carpet.index_of(ids)], p.bound.dataset.placement)
    assert distance.min() < 0.5 and distance.max() > 1.5  # spread over the distance bands
    v = held_out_validation(p, split="markers")
    assert v.n_total == int(held.sum())
    assert v.after.count == len(v.targets) == v.n_total - v.n_removed
    assert v.after.rms_m < 0.05 * v.before.rms_m
    assert v.generalisation_ratio < 1.5
    # fitted without them: close to, but not the same as, the full fit
    assert not np.array_equal(v.x_train, r.result.x)
    assert np.max(np.abs(np.degrees(v.x_train - r.result.x))) < 0.05
    # the numbers are the errors of the stored detections, at x = 0 and at x_train
    assert v.after == error_stats(v.errors_after) and v.before == error_stats(v.errors_before)
    for band in v.by_distance:
        assert band.after.count == band.before.count
    assert sum(b.after.count for b in v.by_distance) == v.after.count
    assert sum(b.after.count for b in v.by_bearing) == v.after.count


def test_held_out_poses_are_blocks_of_consecutive_frames() -> None:
    r = run()
    p = r.problem
    held, frame_ids = held_out_mask(p, "poses", 0.2)
    frames = p.bound.dataset.frames
    rows = np.sort(frames.row_of(frame_ids))
    blocks = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)
    assert len(blocks) == 4  # 20 blocks, every 5th held out
    assert all(len(b) >= 10 for b in blocks)
    assert set(np.unique(p.pose_index_all[held])) <= set(rows.tolist())
    v = held_out_validation(p, split="poses")
    assert v.after.rms_m < 0.05 * v.before.rms_m
    assert v.generalisation_ratio < 1.5
    # false detections in held-out frames are still removed (against all of their marker's)
    assert v.after.max_m < 0.1


def test_held_out_arguments_are_checked() -> None:
    p = run().problem
    with pytest.raises(CalibrationError, match=r"split must be one of \('markers', 'poses'\)"):
        held_out_validation(p, split="frames")
    with pytest.raises(CalibrationError, match=r"fraction must be in \(0, 0.5\]"):
        held_out_validation(p, fraction=0.7)


def test_held_out_validation_leaves_the_problem_untouched() -> None:
    p = run().problem
    keep = p.inlier.copy(), p.outlier_x.copy(), len(p.bound.dataset.detections)
    held_out_validation(p, split="markers")
    np.testing.assert_array_equal(p.inlier, keep[0])
    np.testing.assert_array_equal(p.outlier_x, keep[1])
    assert len(p.bound.dataset.detections) == keep[2]


# ----------------------------------------------------------------------------- error tables
def test_error_bands_by_distance_and_bearing() -> None:
    placement = Placement(x=0.1, y=0.2, yaw=math.radians(90))  # robot looks along +y
    # targets at known distance / bearing in the robot frame, rotated into the carpet
    distance = np.array([0.2, 0.7, 0.7, 1.2, 1.7, 2.5, 0.3])
    bearing = np.radians([0.0, 45.0, -45.0, 80.0, -80.0, 10.0, 135.0])
    local = np.column_stack([distance * np.cos(bearing), distance * np.sin(bearing)])
    rotation = np.array([[0.0, -1.0], [1.0, 0.0]])
    targets = local @ rotation.T + (placement.x, placement.y)
    d, b = robot_polar(targets, placement)
    np.testing.assert_allclose(d, distance, atol=1e-12)
    np.testing.assert_allclose(b, bearing, atol=1e-12)
    after = np.column_stack([np.arange(1, 8) * 0.001, np.zeros(7)])
    before = 10 * after
    bands = error_by_distance(targets, before, after, placement)
    assert [x.label for x in bands] == ["0-0.5 m", "0.5-1 m", "1-1.5 m", "1.5-2 m", "> 2 m"]
    assert [x.after.count for x in bands] == [2, 2, 1, 1, 1]
    assert bands[1].after.rms_m == pytest.approx(math.sqrt((0.002**2 + 0.003**2) / 2))
    assert bands[1].before.rms_m == pytest.approx(10 * bands[1].after.rms_m)
    by_bearing = error_by_bearing(targets, before, after, placement)
    counts = {x.label: x.after.count for x in by_bearing}
    assert counts == {
        "-90--60 deg": 1, "-60--30 deg": 1, "-30-0 deg": 0, "0-30 deg": 2,
        "30-60 deg": 1, "60-90 deg": 1, "outside": 1,
    }  # fmt: skip
    empty = next(x for x in by_bearing if x.label == "-30-0 deg")
    assert empty.after.count == 0 and math.isnan(empty.after.rms_m)
    assert error_stats(np.zeros((0, 2))).to_mapping()["rms_m"] is None


# ----------------------------------------------------------------------------- wrong ids
@cache
def wrong_id_run(moved: tuple[float, float] | None = None):  # noqa: ANN201
    """300 frames, 20 % false detections of the simulator's wrong-id kind."""
    robot = kidsize()
    settings = SimulationSettings(
        n_frames=300, seed=5, false_positive_rate=0.2, false_kind="wrong-id"
    )
    sim = simulate(robot, paper_truth(robot.offsets), settings)
    dataset = sim.dataset
    if moved is not None:
        dataset = dataclasses.replace(dataset, carpet=moved_carpet(*moved))
    return sim, calibrate_dataset(dataset)


def test_wrong_ids_are_not_read_as_misplaced_markers() -> None:
    sim, r = wrong_id_run()
    result = misplaced_markers(r.problem, r.result.x)
    assert result.flagged == [] and result.misread == []
    if "wrong-id" in set(getattr(sim, "detection_kinds", ())):
        # the misreads kept by the outlier rule land on their real marker: left out
        p = r.problem
        tested = np.isin(p.marker_ids_all[p.inlier_index], [m.marker_id for m in result.markers])
        kept_false = int(sim.false_mask[p.inlier_index][tested].sum())
        assert kept_false > 500
        assert sum(m.n_misread for m in result.markers) >= 0.95 * kept_false


def test_a_moved_marker_is_found_among_wrong_ids() -> None:
    _, r = wrong_id_run((0.05, 0.0))
    result = misplaced_markers(r.problem, r.result.x)
    assert [m.marker_id for m in result.flagged] == [MOVED_ID]
    assert np.linalg.norm(result.flagged[0].offset + np.array([0.05, 0.0])) < 0.005


def test_main_cluster_and_misread_detections() -> None:
    rng = np.random.default_rng(0)
    own = rng.normal(0.0, 0.01, (40, 2))
    other = np.array([0.3, 0.0]) + rng.normal(0.0, 0.01, (15, 2))
    main = main_cluster(np.vstack([own, other]))
    np.testing.assert_array_equal(main, np.r_[np.ones(40, bool), np.zeros(15, bool)])
    assert main_cluster(own).all()  # a marker's own cluster is kept whole
    positions = np.array([[1.0, 0.0], [1.3, 0.0]])
    points = np.array([[1.002, 0.0], [1.29, 0.01], [1.15, 0.0], [1.3, 0.05]])
    np.testing.assert_array_equal(
        misread_detections(points, np.array([1, 1, 1, 1]), positions, np.array([1, 2])),
        [False, True, False, False],
    )
