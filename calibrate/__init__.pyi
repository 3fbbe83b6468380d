"""Calibration: carpet, datasets, detection, simulation, the problem, solvers and runs."""

from calibrate.exceptions import (
    CalibrationError,
    CarpetError,
    DatasetError,
    DetectionError,
    ImplausibleResultError,
    ObservabilityError,
)
from calibrate.output.summary import summary_table
from calibrate.pipeline import CalibrationSettings, calibrate_dataset, fit_dataset
from calibrate.results import CalibrationRun, RefinedCamera, write_results
from calibrate.session.binding import BoundDataset, bind, robot_for_dataset
from calibrate.session.dataset import Dataset, Detections, FrameTable, Placement
from calibrate.session.reader import load_dataset
from calibrate.session.writer import write_dataset
from calibrate.simulation.session import Simulation
from calibrate.simulation.settings import SimulationSettings
from calibrate.simulation.truth import paper_truth
from calibrate.solve.outliers import OutlierResult, OutlierRule, remove_outliers
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import METHODS, SolverResult
from calibrate.targets.carpet.layout import (
    Carpet,
    Marker,
    default_carpet,
    load_carpet,
    write_carpet,
)
from calibrate.targets.carpet.simulator import simulate

__all__ = [
    "METHODS",
    "BoundDataset",
    "CalibrationError",
    "CalibrationProblem",
    "CalibrationRun",
    "CalibrationSettings",
    "Carpet",
    "CarpetError",
    "Dataset",
    "DatasetError",
    "DetectionError",
    "Detections",
    "FrameTable",
    "ImplausibleResultError",
    "Marker",
    "ObservabilityError",
    "OutlierResult",
    "OutlierRule",
    "Placement",
    "RefinedCamera",
    "Simulation",
    "SimulationSettings",
    "SolverResult",
    "bind",
    "calibrate_dataset",
    "default_carpet",
    "fit_dataset",
    "load_carpet",
    "load_dataset",
    "paper_truth",
    "remove_outliers",
    "robot_for_dataset",
    "simulate",
    "summary_table",
    "write_carpet",
    "write_dataset",
    "write_results",
]
