"""The field target: a RoboCup soccer field's white lines, no carpet (docs/field.md)."""

from calibrate.targets.field.defaults import FIELD_FRAMES, FIELD_LEAN_DEG
from calibrate.targets.field.detect import LineDetectionReport, detect_field_dataset
from calibrate.targets.field.model import BUNDLED_FIELDS, FieldError, FieldModel, load_field
from calibrate.targets.field.problem import PLACE_NAMES, FieldProblem
from calibrate.targets.field.render import render_field_frame
from calibrate.targets.field.report import write_field_report
from calibrate.targets.field.run import FieldRun, calibrate_field, write_field_results
from calibrate.targets.field.selfcheck import FieldSelfCheck
from calibrate.targets.field.session import FieldSession, LinePoints, load_field_session
from calibrate.targets.field.simulate import (
    FieldSimulation,
    FieldSimulationOptions,
    simulate_field,
    write_field_simulation,
)
from calibrate.targets.field.solve import FieldFit, FieldSettings, solve_field
from calibrate.targets.field.target import FIELD, FieldTarget

__all__ = [
    "BUNDLED_FIELDS",
    "FIELD",
    "FIELD_FRAMES",
    "FIELD_LEAN_DEG",
    "PLACE_NAMES",
    "FieldError",
    "FieldFit",
    "FieldModel",
    "FieldProblem",
    "FieldRun",
    "FieldSelfCheck",
    "FieldSession",
    "FieldSettings",
    "FieldSimulation",
    "FieldSimulationOptions",
    "FieldTarget",
    "LineDetectionReport",
    "LinePoints",
    "calibrate_field",
    "detect_field_dataset",
    "load_field",
    "load_field_session",
    "render_field_frame",
    "simulate_field",
    "solve_field",
    "write_field_report",
    "write_field_results",
    "write_field_simulation",
]
