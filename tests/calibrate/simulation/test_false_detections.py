"""The simulator's false detections: the kinds a real ArUco detector makes, at the asked fraction."""

from __future__ import annotations

import dataclasses
from collections import Counter
from functools import cache

import numpy as np
import pytest

from calibrate.cli.program import main
from calibrate.exceptions import CalibrationError
from calibrate.session.reader import load_dataset
from calibrate.simulation.false_detections import FALSE_KINDS
from calibrate.simulation.session import Simulation
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.carpet.simulator import simulate
from ipm.ground import ground_to_pixels, pixels_to_ground
from robot_description.model import RobotModel


@cache
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@cache
def session(kind: str, fraction: float, n_frames: int = 60, seed: int = 3) -> Simulation:
    settings = SimulationSettings(
        n_frames=n_frames, seed=seed, false_positive_rate=fraction, false_kind=kind
    )
    return simulate(kidsize(), paper_truth(kidsize().offsets), settings)


def nearest_marker(sim: Simulation, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n,) carpet id whose true centre projects nearest to detection ``rows``, and that distance [px]."""
    detections, carpet = sim.dataset.detections, sim.dataset.carpet
    n, m = len(rows), len(carpet.markers)
    points = np.column_stack([carpet.positions, np.zeros(m)])
    poses = sim.true_poses
    pixels, valid = ground_to_pixels(
        sim.dataset.camera, poses.R_world_camera, poses.t_world_camera,
        np.tile(points, (n, 1)), np.repeat(detections.frame_ids[rows], m),
    )  # fmt: skip
    gap = np.linalg.norm(pixels.reshape(n, m, 2) - detections.pixels[rows, None, :], axis=-1)
    gap = np.where(valid.reshape(n, m), gap, np.inf)
    return carpet.ids[gap.argmin(axis=1)], gap.min(axis=1)


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.4])
@pytest.mark.parametrize("kind", ["wrong-id", "random", "duplicate", "mix"])
def test_false_fraction_is_of_all_detections(kind, fraction) -> None:
    sim = session(kind, fraction)
    n = len(sim.dataset.detections)
    assert sim.false_mask.shape == (n,) and sim.false_mask.dtype == bool
    assert sim.n_false == int(sim.false_mask.sum())
    assert sim.n_false / n == pytest.approx(fraction, abs=2.0 / n)
    np.testing.assert_array_equal(sim.false_mask, sim.detection_kinds != "true")
    assert sim.dataset.metadata["simulated"]["false_kind"] == kind
    assert sim.dataset.metadata["simulated"]["false_detections"] == sim.n_false
    # the true detections are those of the clean session; wrong ids replace, the others add
    clean = session("random", 0.0)
    n_wrong = int((sim.detection_kinds == "wrong-id").sum())
    assert n - sim.n_false + n_wrong == len(clean.dataset.detections)


def test_wrong_ids_are_real_detections_read_as_a_consistent_other_id() -> None:
    sim = session("wrong-id", 0.2)
    detections = sim.dataset.detections
    rows = np.flatnonzero(sim.false_mask)
    true_id, gap = nearest_marker(sim, rows)
    # at a real marker's true position, within the pixel noise (0.5 px)
    assert np.all(gap < 3.0), np.sort(gap)[-5:]
    reported = detections.marker_ids[rows]
    assert np.all(reported != true_id)
    assert set(reported.tolist()) <= set(sim.dataset.carpet.ids.tolist())
    # the confusion is consistent: a marker is misread mostly as one id
    by_marker: dict[int, Counter] = {}
    for t, r in zip(true_id.tolist(), reported.tolist(), strict=True):
        by_marker.setdefault(t, Counter())[r] += 1
    top = sum(c.most_common(1)[0][1] for c in by_marker.values())
    assert top / len(rows) >= 0.85
    misread_often = [c for c in by_marker.values() if c.total() >= 10]
    assert misread_often and all(c.most_common(1)[0][1] / c.total() >= 0.7 for c in misread_often)
    # and the true detections are where their own marker is
    true_rows = np.flatnonzero(~sim.false_mask)[:500]
    own, own_gap = nearest_marker(sim, true_rows)
    np.testing.assert_array_equal(own, detections.marker_ids[true_rows])
    assert np.all(own_gap < 3.0)


def test_wrong_ids_form_a_dense_second_cluster_for_some_ids() -> None:
    """What makes them unkind: for some ids the misreads are a big share, not a thin tail."""
    sim = session("wrong-id", 0.2)
    ids = sim.dataset.detections.marker_ids
    share = [sim.false_mask[ids == i].mean() for i in np.unique(ids)]
    assert max(share) > 0.3


def test_duplicates_share_frame_and_id_with_a_true_detection() -> None:
    sim = session("duplicate", 0.2)
    detections = sim.dataset.detections
    frames, ids = detections.frame_ids.tolist(), detections.marker_ids.tolist()
    true_at = {(frames[r], ids[r]): r for r in np.flatnonzero(~sim.false_mask)}
    ghosts = np.flatnonzero(sim.false_mask)
    twins = np.array([true_at[frames[r], ids[r]] for r in ghosts])  # KeyError: no true twin
    gaps = np.linalg.norm(detections.pixels[ghosts] - detections.pixels[twins], axis=1)
    # a ghost a few to tens of pixels off its marker (5..30 px, +-30 %, clipped at the border)
    assert np.all(gaps <= 45.0) and np.median(gaps) >= 3.0, (gaps.min(), gaps.max())
    size = np.array([sim.dataset.camera.width - 1, sim.dataset.camera.height - 1])
    assert np.all((detections.corners[ghosts] >= 0) & (detections.corners[ghosts] <= size))


def test_random_false_detections_are_far_from_their_marker() -> None:
    sim = session("random", 0.2)
    detections, carpet = sim.dataset.detections, sim.dataset.carpet
    rows = np.flatnonzero(sim.false_mask)
    poses = sim.true_poses
    ground, valid = pixels_to_ground(
        sim.dataset.camera, poses.R_world_camera, poses.t_world_camera,
        detections.pixels[rows], detections.frame_ids[rows],
    )  # fmt: skip
    assert valid.all()
    marker = carpet.positions[carpet.index_of(detections.marker_ids[rows])]
    assert np.all(np.linalg.norm(ground[:, :2] - marker, axis=1) > 0.3)


def test_mix_has_a_third_of_each() -> None:
    sim = session("mix", 0.3)
    counts = Counter(sim.detection_kinds[sim.false_mask].tolist())
    assert set(counts) == {"wrong-id", "random", "duplicate"}
    assert max(counts.values()) - min(counts.values()) <= 1
    assert sum(counts.values()) == sim.n_false


def test_false_detections_are_reproducible_and_seeded() -> None:
    a, b = session("mix", 0.2), session("mix", 0.2, seed=3)
    c = session("mix", 0.2, seed=4)
    again = simulate(
        kidsize(),
        paper_truth(kidsize().offsets),
        SimulationSettings(n_frames=60, seed=3, false_positive_rate=0.2, false_kind="mix"),
    )
    for other in (b, again):
        np.testing.assert_array_equal(a.dataset.detections.pixels, other.dataset.detections.pixels)
        np.testing.assert_array_equal(
            a.dataset.detections.marker_ids, other.dataset.detections.marker_ids
        )
        np.testing.assert_array_equal(a.false_mask, other.false_mask)
    assert not np.array_equal(a.false_mask, c.false_mask)


def test_every_kind_works_on_rendered_detections() -> None:
    robot = kidsize()
    settings = SimulationSettings(n_frames=6, seed=2, render=True)
    clean = simulate(robot, paper_truth(robot.offsets), settings)
    n_true = len(clean.dataset.detections)
    assert n_true > 50
    for kind in ("wrong-id", "duplicate", "mix"):
        sim = simulate(
            robot,
            paper_truth(robot.offsets),
            dataclasses.replace(settings, false_kind=kind, false_positive_rate=0.3),
        )
        n = len(sim.dataset.detections)
        assert sim.n_false == int(sim.false_mask.sum()) > 0
        assert sim.n_false / n == pytest.approx(0.3, abs=2.0 / n)
        # the detector's output stays, in its order; wrong ids only change its id
        own = np.isin(sim.detection_kinds, ("true", "wrong-id"))
        np.testing.assert_array_equal(
            sim.dataset.detections.pixels[own], clean.dataset.detections.pixels
        )
        changed = sim.dataset.detections.marker_ids[own] != clean.dataset.detections.marker_ids
        np.testing.assert_array_equal(changed, sim.detection_kinds[own] == "wrong-id")


def test_false_kind_and_fraction_are_validated() -> None:
    assert SimulationSettings().false_kind == "random"
    assert FALSE_KINDS == ("wrong-id", "random", "duplicate", "mix")
    with pytest.raises(CalibrationError, match="--false-kind"):
        SimulationSettings(false_kind="ghost")
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(CalibrationError, match="--false-frac"):
            SimulationSettings(false_positive_rate=bad)


def test_cli_writes_a_wrong_id_dataset(tmp_path, capsys) -> None:
    out = tmp_path / "data"
    args = ["simulate", "--out", str(out), "--frames", "40"]
    assert main([*args, "--false-kind", "wrong-id", "--false-frac", "0.2"]) == 0
    assert "false, wrong-id" in capsys.readouterr().out
    dataset = load_dataset(out)
    assert len(dataset.detections) > 0
    assert dataset.metadata["simulated"]["false_kind"] == "wrong-id"
    header = (out / "detections.csv").read_text().splitlines()[0]
    assert "false" not in header and "kind" not in header  # no truth on disk
    # --false-positives is the old name of --false-frac
    again = tmp_path / "again"
    assert main(["simulate", "--out", str(again), "--frames", "40", "--false-positives", ".2"]) == 0
    assert load_dataset(again).metadata["simulated"]["false_kind"] == "random"


@pytest.mark.parametrize(
    ("option", "value"),
    [("--false-kind", "ghost"), ("--false-frac", "1.5"), ("--false-frac", "-0.2")],
)
def test_cli_bad_false_options_are_one_line_exit_2(tmp_path, capsys, option, value) -> None:
    code = main(["simulate", "--out", str(tmp_path / "d"), "--frames", "40", option, value])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and option in err[0], err
    assert not (tmp_path / "d").exists()
