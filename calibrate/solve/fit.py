"""A point target's solved calibration, before it is assessed.

The pipeline's solve stages (:mod:`calibrate.pipeline`) hand a :class:`PointFit`
on to the assessments (:mod:`calibrate.assess`): the problem the paper's numbers
are computed on (the outlier rule's inliers), the detections the offsets were
fitted on, the solver's result, and the camera's time offset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from calibrate.session.binding import BoundDataset
from calibrate.solve.candidates import ModelChoice
from calibrate.solve.latency import TimeOffset
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.rolling_shutter import Readout
from calibrate.solve.solvers import SolverResult

#: What ``estimator`` in calibration.yaml says.
ESTIMATORS = ("robust", "paper", "least-squares", "fixed-scale")


@dataclass(frozen=True)
class PointFit:
    """The offsets fitted to a point target's detections.

    ``problem``: the outlier rule's inliers at the solution (the paper's J, RMS
    and figures are computed on them); ``fit_problem``: the detections the fit
    used when they are not ``problem``'s (the robust default: every detection
    with a ground point), else None; ``linear_result``: the least-squares LM
    fit on ``problem``'s inliers from ``result.x`` (None when ``result`` is
    already least squares); ``time_offset``: the camera's time offset
    (estimated with a joint stream, :mod:`calibrate.solve.latency`).
    """

    bound: BoundDataset
    problem: CalibrationProblem
    result: SolverResult
    loss: str = "linear"
    linear_result: SolverResult | None = None
    estimator: str = "least-squares"
    time_offset: TimeOffset | None = None
    fit_problem: CalibrationProblem | None = None
    #: the candidates beyond the robot's offset set tried on this data, and those added
    model_choice: ModelChoice | None = None
    #: the camera's rolling shutter tried on this data (a joint stream), and whether added
    readout: Readout | None = None
    #: the cameras whose intrinsics the model choice refined (calibrate.results.RefinedCamera;
    #: the problem's cameras already have them; empty: none)
    intrinsics: tuple[Any, ...] = ()

    @property
    def fitted(self) -> CalibrationProblem:
        """The problem the offsets were fitted on: ``fit_problem``, else ``problem``."""
        return self.problem if self.fit_problem is None else self.fit_problem

    @property
    def detections_text(self) -> str:
        """Which detections the fit and the statistics used, in words (summary and report)."""
        p, fitted = self.problem, self.fitted
        removed = int((p.outliers.removed_in_pass > 0).sum())
        rule = f"{removed} outliers removed by the {p.rule.sigmas:g}-sigma rule"
        if fitted is p:
            return (
                f"{p.n_detections} used of {len(p.inlier)} ({int(p.no_ground.sum())} miss the "
                f"ground, {rule})"
            )
        return (
            f"{fitted.n_detections} fitted of {len(p.inlier)} (every one with a ground point, "
            f"{int(fitted.no_ground.sum())} miss it; the robust loss weighs the far ones "
            f"down); statistics over the rule's {p.n_detections} inliers ({rule})"
        )

    @property
    def rule_in_fit(self) -> bool:
        """Whether the fit used only the outlier rule's inliers."""
        return self.fit_problem is None and self.problem.rule.passes != 0

    @property
    def offsets(self) -> dict[str, float]:
        """Every offset of the model [rad]: the ones found and the held ones (``fixed``)."""
        return self.bound.full_offsets(self.result.offsets)

    @property
    def fixed(self) -> dict[str, float]:
        """The offsets held at given values, not estimated (camera-only mode) [rad]."""
        return dict(self.bound.held or {})
