"""A field session with a joint stream and camera latency: the time offset is held (the
field does not estimate it), from --time-offset, and the run says so (docs/field.md)."""

from __future__ import annotations

import math
from functools import cache

import yaml

from calibrate.cli.program import main
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.targets.field.defaults import FIELD_LEAN_DEG
from calibrate.targets.field.model import load_field
from calibrate.targets.field.run import calibrate_field, summary_table
from calibrate.targets.field.session import FieldSession
from calibrate.targets.field.simulate import simulate_field
from calibrate.targets.field.solve import FieldSettings
from robot_description.model import RobotModel

LATENCY = 0.025  # [s] image stamps late: the true time offset is -LATENCY


@cache
def _session():  # noqa: ANN202
    robot = RobotModel.load("kidsize")
    field = load_field("kidsize")
    settings = SimulationSettings(
        n_frames=200, seed=3, latency=LATENCY, lean_sweep_deg=FIELD_LEAN_DEG
    )
    sim = simulate_field(robot, paper_truth(robot.offsets), field, settings)
    return sim, FieldSession(sim.dataset, field, sim.points)


def _worst_deg(run, truth) -> float:  # noqa: ANN001
    return max(abs(math.degrees(run.offsets[n] - truth[n])) for n in truth)


def test_the_held_time_offset_removes_the_latency_and_the_note_names_it() -> None:
    sim, session = _session()
    assert sim.dataset.joint_stream is not None
    held = calibrate_field(session, FieldSettings(time_offset=-LATENCY))
    ignored = calibrate_field(session)
    assert _worst_deg(held, sim.truth) < 0.05
    # 25 ms of a 60 deg/s sweep left out goes into the neck offsets
    assert _worst_deg(ignored, sim.truth) > 3 * _worst_deg(held, sim.truth)
    assert held.time_offset_s == -LATENCY and ignored.time_offset_s == 0.0
    note = next(n for n in held.notes if "time offset is not estimated" in n)
    assert "-25.0 ms (--time-offset" in note
    assert note in summary_table(held)
    assert held.to_mapping()["time_offset_s"] == -LATENCY


def test_cli_time_offset_on_a_field_dataset(tmp_path, capsys) -> None:
    data = tmp_path / "data"
    assert main(["simulate", "--target", "field", "--frames", "120", "--seed", "2",
                 "--latency", str(LATENCY), "--out", str(data)]) == 0  # fmt: skip
    out = tmp_path / "cal"
    assert main(["calibrate", str(data), "--out", str(out), "--no-report",
                 "--time-offset", str(-LATENCY)]) == 0  # fmt: skip
    saved = yaml.safe_load((out / "calibration.yaml").read_text())
    assert saved["time_offset_s"] == -LATENCY and saved["time_offset_estimated"] is False
    assert "stamp -25.0 ms" in capsys.readouterr().out
