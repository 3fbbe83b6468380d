"""A calibration run: dataset -> problem -> solver -> results on disk.

Used by ``ipmcal calibrate`` and ``ipmcal demo``. Results go into one output
directory: ``calibration.yaml`` (the offsets file format plus the paper's
numbers; ``ipmcal apply`` reads it) and ``calibrated.urdf``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from calibrate.binding import BoundDataset, bind
from calibrate.dataset import Dataset
from calibrate.exceptions import ImplausibleResultError
from calibrate.offset_selection import model_for_dataset
from calibrate.outliers import OutlierRule
from calibrate.problem import CalibrationProblem
from calibrate.solvers import SolverResult, solve
from robot_description.export import export_calibrated_urdf
from robot_description.fileio import atomic_write_text
from robot_description.offsets import offsets_mapping

DEFAULT_PLAUSIBILITY_DEG = 15.0


@dataclass(frozen=True)
class CalibrationRun:
    """A solved calibration with its statistics before and after."""

    bound: BoundDataset
    problem: CalibrationProblem
    result: SolverResult
    before: dict[str, float]
    after: dict[str, float]
    plausibility_limit_deg: float
    loss: str = "linear"

    @property
    def implausible(self) -> dict[str, float]:
        """Offsets beyond the plausibility limit [deg]."""
        return {
            name: math.degrees(v)
            for name, v in self.result.offsets.items()
            if abs(math.degrees(v)) > self.plausibility_limit_deg
        }

    @property
    def reduction_percent(self) -> float:
        return 100.0 * (1.0 - self.after["J"] / self.before["J"]) if self.before["J"] > 0 else 0.0

    def to_mapping(self, dataset_path: str | None = None) -> dict[str, Any]:
        """calibration.yaml: the offsets file keys, then the results."""
        problem, result = self.problem, self.result
        removed = problem.outliers.removed_in_pass > 0
        extra: dict[str, Any] = {
            "J_before": self.before["J"],
            "J_after": self.after["J"],
            "reduction_percent": self.reduction_percent,
            "J_per_detection": self.after["J_per_detection"],
            "rms_m": self.after["rms_m"],
            "rms_before_m": self.before["rms_m"],
            "mean_error_m": self.after["mean_error_m"],
            "mean_error_before_m": self.before["mean_error_m"],
            "detections_total": len(problem.inlier),
            "detections_used": problem.n_detections,
            "detections_removed": problem.n_removed,
            "removed_no_ground": int(problem.no_ground.sum()),
            "removed_outliers": int(removed.sum()),
            "outlier_rule": {
                "sigmas": problem.rule.sigmas,
                "passes": problem.rule.passes
                if problem.rule.passes is not None
                else "until stable",
                "passes_run": problem.outliers.passes,
            },
            "outliers_at_solution": bool(np.any(problem.outlier_x != 0)),
            "residual": problem.residual_kind,
            "loss": self.loss,
            # what `ipmcal report` needs to rebuild the same problem
            "outlier_x_deg": {
                name: float(math.degrees(v))
                for name, v in zip(problem.offsets, problem.outlier_x, strict=True)
            },
            "robot_config": self.bound.robot.config.to_mapping(),
            "method": result.method,
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "seconds": result.seconds,
            "converged": result.success,
            "plausible": not self.implausible,
            "plausibility_limit_deg": self.plausibility_limit_deg,
        }
        if dataset_path is not None:
            extra["dataset"] = dataset_path
        return offsets_mapping(result.offsets, **extra)


def calibrate_dataset(
    dataset: Dataset,
    *,
    method: str = "lm",
    offsets: tuple[str, ...] | None = None,
    rule: OutlierRule | None = None,
    residual: str = "ground",
    loss: str = "linear",
    robot: str | Path | None = None,
    config: str | Path | None = None,
    plausibility_limit_deg: float = DEFAULT_PLAUSIBILITY_DEG,
    x0: np.ndarray | None = None,
    refine: bool = True,
) -> CalibrationRun:
    """Build the problem for ``dataset`` and solve it.

    Outliers are removed with the paper's rule at x = 0 and the problem is
    solved; with ``refine`` (default) the rule is applied once more at that
    solution, where each marker's cluster is tight and unbiased, and the
    problem is solved again from there. At x = 0 a cluster is smeared by the
    very offsets being calibrated, so cutting its tails there removes
    detections selectively and biases the result (measured: 0.04 deg on
    neck_roll, against 0.014 deg with the refinement; docs/calibration.md).
    """
    model, _ = model_for_dataset(dataset, offsets, robot, config)
    bound = bind(dataset, model)
    problem = CalibrationProblem.build(bound, rule=rule, residual=residual)
    problem.check_observable()
    result = solve(problem, method, x0=x0, loss=loss)
    if refine:
        first = result
        problem = problem.with_outliers_at(first.x)
        result = solve(problem, method, x0=first.x, loss=loss)
        result = dataclasses.replace(
            result,
            iterations=first.iterations + result.iterations,
            evaluations=first.evaluations + result.evaluations,
            seconds=first.seconds + result.seconds,
        )
    zero = np.zeros(len(problem.offsets))
    return CalibrationRun(
        bound=bound,
        problem=problem,
        result=result,
        before=problem.statistics(zero),
        after=problem.statistics(result.x),
        plausibility_limit_deg=plausibility_limit_deg,
        loss=loss,
    )


def write_results(
    run: CalibrationRun,
    out_dir: str | Path,
    *,
    accept_implausible: bool = False,
    dataset_path: str | None = None,
) -> dict[str, Path]:
    """Write calibration.yaml and (if plausible or accepted) calibrated.urdf.

    Raises :class:`ImplausibleResultError` after writing calibration.yaml when
    an offset is beyond the limit and ``accept_implausible`` is False.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"calibration": out / "calibration.yaml"}
    atomic_write_text(
        paths["calibration"], yaml.safe_dump(run.to_mapping(dataset_path), sort_keys=False)
    )
    if run.implausible and not accept_implausible:
        bad = ", ".join(f"{k} {v:+.2f} deg" for k, v in run.implausible.items())
        raise ImplausibleResultError(
            f"implausible offsets ({bad}; limit {run.plausibility_limit_deg:g} deg): no calibrated "
            f"URDF written (see {paths['calibration']}); check the data or pass --accept-implausible"
        )
    paths["urdf"] = out / "calibrated.urdf"
    export_calibrated_urdf(run.bound.robot, run.result.offsets, paths["urdf"])
    return paths


def summary_table(run: CalibrationRun, truth: dict[str, float] | None = None) -> str:
    """The paper's numbers and the offsets, as a plain-text table."""
    b, a, r = run.before, run.after, run.result
    p = run.problem
    lines = [
        f"method {r.method}: {r.iterations} iterations, {r.evaluations} evaluations, {r.seconds:.2f} s",
        f"detections: {p.n_detections} used of {len(p.inlier)} "
        f"({int(p.no_ground.sum())} miss the ground, {int((p.outliers.removed_in_pass > 0).sum())} outliers removed)",
        "",
        f"{'':<22}{'before':>12}{'after':>12}",
        f"{'J [m^2]':<22}{b['J']:>12.3f}{a['J']:>12.3f}   ({run.reduction_percent:.2f} % reduction)",
        f"{'J / detection [m^2]':<22}{b['J_per_detection']:>12.6f}{a['J_per_detection']:>12.6f}",
        f"{'RMS error [cm]':<22}{100 * b['rms_m']:>12.2f}{100 * a['rms_m']:>12.2f}",
        f"{'mean error [cm]':<22}{100 * b['mean_error_m']:>12.2f}{100 * a['mean_error_m']:>12.2f}",
        "",
        f"{'offset':<22}{'found [deg]':>12}"
        + (f"{'true [deg]':>12}{'error':>10}" if truth else ""),
    ]
    for name, value in r.offsets.items():
        row = f"{name:<22}{math.degrees(value):>12.4f}"
        if truth and name in truth:
            row += f"{math.degrees(truth[name]):>12.4f}{math.degrees(value - truth[name]):>+10.4f}"
        lines.append(row)
    if run.implausible:
        lines.append(
            f"IMPLAUSIBLE: {', '.join(run.implausible)} beyond {run.plausibility_limit_deg:g} deg"
        )
    return "\n".join(lines)
