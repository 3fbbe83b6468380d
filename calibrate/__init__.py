"""Calibration: carpet, datasets, detection, simulation, the problem, solvers and runs."""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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


#: Each re-export's module: imported on first use, so that importing the package (or the
#: ``ipmcal`` command line) does not pull in Pinocchio, OpenCV, SciPy and matplotlib.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "calibrate.binding": ("BoundDataset", "bind", "robot_for_dataset"),
    "calibrate.carpet": ("Carpet", "Marker", "default_carpet", "load_carpet", "write_carpet"),
    "calibrate.dataset": (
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
    "calibrate.outliers": ("OutlierResult", "OutlierRule", "remove_outliers"),
    "calibrate.problem": ("CalibrationProblem",),
    "calibrate.run": ("CalibrationRun", "calibrate_dataset", "summary_table", "write_results"),
    "calibrate.simulate": ("Simulation", "SimulationSettings", "paper_truth", "simulate"),
    "calibrate.solvers": ("METHODS", "SolverResult", "solve"),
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


class _Package(types.ModuleType):
    """``calibrate.simulate`` stays the function when the submodule of that name is imported.

    Importing ``calibrate.simulate`` (the module) sets the package attribute ``simulate`` to the
    module; the eager ``from calibrate.simulate import simulate`` this package had replaced it
    with the function, and ``from calibrate import simulate`` keeps giving the function.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "simulate" and isinstance(value, types.ModuleType):
            value = value.simulate
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
