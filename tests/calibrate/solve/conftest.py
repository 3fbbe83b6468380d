"""One small problem of each kind: the point targets' (a carpet) and the field's."""

from __future__ import annotations

import pytest

from calibrate.session.binding import bind
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.targets.carpet.simulator import simulate
from calibrate.targets.field.model import load_field
from calibrate.targets.field.problem import FieldProblem
from calibrate.targets.field.session import FieldSession
from calibrate.targets.field.simulate import simulate_field
from robot_description.model import RobotModel


@pytest.fixture(scope="session")
def kidsize() -> RobotModel:
    return RobotModel.load("kidsize")


@pytest.fixture(scope="session")
def carpet_problem(kidsize: RobotModel) -> CalibrationProblem:
    """A 30-frame carpet session; every detection with a ground point (no outlier rule)."""
    sim = simulate(kidsize, paper_truth(kidsize.offsets), SimulationSettings(n_frames=30, seed=1))
    return CalibrationProblem.build(bind(sim.dataset, kidsize), rule=OutlierRule(passes=0))


@pytest.fixture(scope="session")
def field_problem(kidsize: RobotModel) -> FieldProblem:
    """A 30-frame field session; every line point within 5 m of a line."""
    field = load_field("kidsize")
    truth = paper_truth(kidsize.offsets)
    sim = simulate_field(kidsize, truth, field, SimulationSettings(n_frames=30, seed=5))
    session = FieldSession(sim.dataset, field, sim.points)
    return FieldProblem(bind(sim.dataset, kidsize), session, gate=5.0)


@pytest.fixture(params=["carpet", "field"])
def problem(request: pytest.FixtureRequest):  # noqa: ANN201
    """Each kind of problem in turn."""
    return request.getfixturevalue(f"{request.param}_problem")
