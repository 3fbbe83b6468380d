"""Calibration: carpet, datasets, detection, simulation, the problem, solvers and runs."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from calibrate.exceptions import (
        CalibrationError,
        CarpetError,
        DatasetError,
        DetectionError,
        ImplausibleResultError,
        ObservabilityError,
    )
    from calibrate.pipeline import CalibrationRun, calibrate_dataset, summary_table, write_results
    from calibrate.session.binding import BoundDataset, bind, robot_for_dataset
    from calibrate.session.dataset import (
        Dataset,
        Detections,
        FrameTable,
        Placement,
        load_dataset,
        write_dataset,
    )
    from calibrate.simulation.simulate import Simulation, SimulationSettings, paper_truth, simulate
    from calibrate.solve.outliers import OutlierResult, OutlierRule, remove_outliers
    from calibrate.solve.points import CalibrationProblem
    from calibrate.solve.solvers import METHODS, SolverResult, solve
    from calibrate.targets.carpet.layout import (
        Carpet,
        Marker,
        default_carpet,
        load_carpet,
        write_carpet,
    )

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


#: Each re-export's module: imported on first use, so that importing the package (or the
#: ``ipmcal`` command line) does not pull in Pinocchio, OpenCV, SciPy and matplotlib.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "calibrate.session.binding": ("BoundDataset", "bind", "robot_for_dataset"),
    "calibrate.targets.carpet.layout": ("Carpet", "Marker", "default_carpet", "load_carpet", "write_carpet"),
    "calibrate.session.dataset": (
        "Dataset",
        "Detections",
        "FrameTable",
        "Placement",
        "load_dataset",
        "write_dataset",
    ),
    "calibrate.exceptions": (
        "CalibrationError",
        "CarpetError",
        "DatasetError",
        "DetectionError",
        "ImplausibleResultError",
        "ObservabilityError",
    ),
    "calibrate.solve.outliers": ("OutlierResult", "OutlierRule", "remove_outliers"),
    "calibrate.solve.points": ("CalibrationProblem",),
    "calibrate.pipeline": ("CalibrationRun", "calibrate_dataset", "summary_table", "write_results"),
    "calibrate.simulation.simulate": ("Simulation", "SimulationSettings", "paper_truth", "simulate"),
    "calibrate.solve.solvers": ("METHODS", "SolverResult", "solve"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})
