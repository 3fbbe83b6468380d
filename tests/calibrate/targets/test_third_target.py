"""A third target plugs in without editing any module: a toy grid of dots at known ground
positions, registered at run time, simulated and calibrated through the command line.

The dot grid is a :class:`~calibrate.targets.points.PointTarget` (it calibrates with the
point pipeline) with its own name, layout file (``dots.yaml``) and simulator (the
simulation room's robot recording, the dots projected with pixel noise); it has no
detector (its sessions are simulated ones).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from calibrate import registry
from calibrate.cli.program import main
from calibrate.exceptions import DatasetError, DetectionError
from calibrate.session.target import DatasetTarget
from calibrate.session.writer import write_detections
from calibrate.simulation.assembly import simulated_dataset
from calibrate.simulation.projection import (
    KnownPoints,
    project_known_points,
    sightings_of,
    with_pixel_noise,
)
from calibrate.simulation.recording import record_session
from calibrate.simulation.session import Simulation
from calibrate.simulation.sightings import TRUE_KIND, detections_of, merge_sightings
from calibrate.simulation.writer import write_simulation
from calibrate.targets.base import Outcome, SimulationRequest
from calibrate.targets.points import PointTarget
from robot_description.plumbing.files import atomic_write_text
from robot_description.plumbing.safe_yaml import read_yaml

DOTS_FILE = "dots.yaml"


@dataclass(frozen=True)
class DotGrid:
    """Dots on a grid in front of the robot (a :class:`~calibrate.session.dataset.PointLayout`)."""

    spacing: float = 0.25
    rows: int = 10
    columns: int = 7

    @property
    def ids(self) -> np.ndarray:
        return np.arange(self.rows * self.columns, dtype=np.int64)

    @property
    def positions(self) -> np.ndarray:
        x = 0.3 + self.spacing * np.arange(self.rows)
        y = self.spacing * (np.arange(self.columns) - (self.columns - 1) / 2)
        return np.array([(a, b) for a in x for b in y])

    def index_of(self, ids: np.ndarray, missing_ok: bool = False) -> np.ndarray:
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        known = (ids >= 0) & (ids < len(self.ids))
        if not missing_ok and not known.all():
            raise DatasetError(f"dot(s) {sorted(set(ids[~known].tolist()))} not on the grid")
        return np.where(known, ids, -1)


class DotGridTarget(PointTarget):
    name = "dots"
    summary = "a toy grid of dots"
    default_frames = 150
    default_lean_deg = None
    simulation_files = ("dataset.yaml", "frames.csv", "detections.csv", DOTS_FILE, "truth.yaml")

    def read_layout(self, root: Path, mapping: Mapping[str, Any]) -> DatasetTarget:
        spacing = read_yaml(root / mapping["dots"], DatasetError)["spacing"]
        return DatasetTarget(self.name, DotGrid(spacing), mapping["dots"], True)

    def layout_keys(self, dataset: Any) -> dict[str, Any]:
        return {"dots": DOTS_FILE}

    def write_layout(self, dataset: Any, folder: Path) -> None:
        atomic_write_text(folder / DOTS_FILE, yaml.safe_dump({"spacing": dataset.carpet.spacing}))
        write_detections(dataset.detections, folder / "detections.csv")

    def add_simulate_arguments(self, group: argparse._ArgumentGroup) -> None:
        pass

    def simulate(self, request: SimulationRequest) -> Outcome:
        grid = DotGrid()
        rng = np.random.default_rng(request.settings.seed)
        recording = record_session(request.robot, request.truth, request.settings, rng)
        points = KnownPoints(grid.ids, grid.positions)
        parts = []
        for model, rows, poses in recording.camera_views():
            pixels, seen = project_known_points(points, model, poses)
            sightings = sightings_of(points.ids, pixels, seen)
            parts.append(with_pixel_noise(sightings, request.settings.noise_px, rng).in_rows(rows))
        seen = merge_sightings(parts)
        dataset = simulated_dataset(
            recording,
            carpet=grid,
            placement=request.settings.placement,
            detections=detections_of(seen, recording.frame_ids),
            metadata={"target": self.name},
            robot_reference=request.robot_reference,
            robot_config_reference=request.config_reference,
        )
        kinds = seen.kinds
        simulation = Simulation(
            dataset, recording.truth, recording.true_poses, None, 0, kinds != TRUE_KIND, kinds
        )
        write_simulation(simulation, request.out)
        return Outcome((f"wrote {request.out}: {len(dataset.detections)} dots seen",), {})

    def detect(self, dataset_dir: Path, options: argparse.Namespace) -> Outcome:
        raise DetectionError("the dot grid's sessions are simulated: nothing to detect")

    def demo(self, options: argparse.Namespace, say: Callable[[str], None]) -> Outcome:
        raise DetectionError("no demo")


@pytest.fixture
def dots() -> DotGridTarget:
    target = DotGridTarget()
    registry.register(target)
    yield target
    registry.unregister(target.name)


def test_a_registered_target_is_simulated_and_calibrated(dots, tmp_path, capsys) -> None:
    data, out = tmp_path / "data", tmp_path / "cal"
    assert main(["simulate", "--target", "dots", "--random-truth", "3", "--seed", "4",
                 "--out", str(data)]) == 0  # fmt: skip
    assert "dots seen" in capsys.readouterr().out
    written = yaml.safe_load((data / "dataset.yaml").read_text())
    assert written["target"] == "dots" and written["dots"] == DOTS_FILE
    assert main(["calibrate", str(data), "--out", str(out), "--no-report"]) == 0
    found = yaml.safe_load((out / "calibration.yaml").read_text())
    truth = yaml.safe_load((data / "truth.yaml").read_text())["offsets_deg"]
    errors = {k: found["offsets_deg"][k] - v for k, v in truth.items()}
    assert max(map(abs, errors.values())) < 0.05, errors
    assert found["self_check"]["passed"] is True
    assert (out / "calibrated.urdf").is_file()
    # the target's own rules hold: no detector, and other targets' options are refused
    assert main(["detect", str(data)]) == 2
    assert "nothing to detect" in capsys.readouterr().err
    assert main(["calibrate", str(data), "--out", str(out), "--estimate-placement", "xy"]) == 2
    assert "apply to field datasets only" in capsys.readouterr().err


def test_an_unregistered_target_is_one_line(dots, tmp_path, capsys) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "--target", "dots", "--frames", "40", "--out", str(data)]) == 0
    registry.unregister("dots")
    assert main(["calibrate", str(data), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "target: expected one of carpet, field, got 'dots'" in err and len(err.splitlines()) == 1
