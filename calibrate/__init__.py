"""Calibration: carpet, datasets, detection, simulation, the problem, solvers and runs."""

from __future__ import annotations

from calibrate.binding import BoundDataset, bind, robot_for_dataset
from calibrate.carpet import Carpet, Marker, default_carpet, load_carpet, write_carpet
from calibrate.dataset import (
    Dataset,
    Detections,
    FrameTable,
    Placement,
    load_dataset,
    write_dataset,
)
from calibrate.exceptions import (
    CalibrationError,
    CarpetError,
    DatasetError,
    DetectionError,
    ImplausibleResultError,
    ObservabilityError,
)
from calibrate.outliers import OutlierResult, OutlierRule, remove_outliers
from calibrate.problem import CalibrationProblem
from calibrate.run import CalibrationRun, calibrate_dataset, summary_table, write_results
from calibrate.simulate import Simulation, SimulationSettings, paper_truth, simulate
from calibrate.solvers import METHODS, SolverResult, solve

__all__ = [
    "METHODS",
    "BoundDataset",
    "CalibrationError",
    "CalibrationProblem",
    "CalibrationRun",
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
    "Simulation",
    "SimulationSettings",
    "SolverResult",
    "bind",
    "calibrate_dataset",
    "default_carpet",
    "load_carpet",
    "load_dataset",
    "paper_truth",
    "remove_outliers",
    "robot_for_dataset",
    "simulate",
    "solve",
    "summary_table",
    "write_carpet",
    "write_dataset",
    "write_results",
]
