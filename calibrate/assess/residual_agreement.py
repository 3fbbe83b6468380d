"""An image-residual fit checked against the ground-residual fit of the same detections.

A fit of the reprojection error (``--residual image``) and one of the ground error
should agree within their noise on the same inliers: an image fit is never
silently worse than the ground one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.assess.uncertainty import offset_uncertainty
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.solvers import STEP_TOLERANCE, SolverResult, solve

#: An image-residual fit and the ground-residual fit of the same inliers disagree
#: when an offset differs by more than this many standard errors (of the ground fit).
RESIDUAL_CHECK_SE = 3.0


@dataclass(frozen=True)
class ResidualCheck:
    """An image-residual fit against the ground-residual fit of the same inliers.

    ``ground``: the ground-residual fit (same loss, scale from its own
    residuals), started from the image fit; ``z`` (K,): image minus ground
    offsets in standard errors of the ground fit (frame-clustered).
    """

    offsets: tuple[str, ...]
    ground: SolverResult
    difference: np.ndarray  # (K,) image - ground [rad]
    z: np.ndarray
    limit: float = RESIDUAL_CHECK_SE

    @property
    def agree(self) -> bool:
        return bool(np.all(np.abs(self.z) <= self.limit))

    @property
    def message(self) -> str:
        worst = int(np.argmax(np.abs(self.z)))
        if self.agree:
            return (
                f"image and ground residual fits agree (largest difference "
                f"{math.degrees(self.difference[worst]):+.4f} deg, {abs(self.z[worst]):.1f} s.e.)"
            )
        bad = [
            f"{name} {math.degrees(d):+.3f} deg ({abs(z):.0f} s.e.)"
            for name, d, z in zip(self.offsets, self.difference, self.z, strict=True)
            if abs(z) > self.limit
        ]
        return (
            f"WARNING: the image residual fit disagrees with the ground residual fit of the same "
            f"detections: {', '.join(bad)}; check the data or calibrate with --residual ground"
        )

    def to_mapping(self) -> dict[str, Any]:
        return {
            "agree": self.agree,
            "ground_offsets_deg": {
                k: float(math.degrees(v)) for k, v in self.ground.offsets.items()
            },
            "difference_se": {n: float(z) for n, z in zip(self.offsets, self.z, strict=True)},
            "limit_se": self.limit,
        }


def residual_check(
    problem: CalibrationProblem, result: SolverResult, limit: float = RESIDUAL_CHECK_SE
) -> ResidualCheck:
    """Fit ``problem``'s inliers with ground residuals from ``result`` (an image fit) and
    compare: an image fit is never silently worse than the ground one."""
    ground_problem = problem.with_residual("ground")
    ground = solve(
        ground_problem,
        "lm",
        x0=result.x,
        loss=result.loss,
        xtol=STEP_TOLERANCE,
        warm_start=True,
    )
    se = offset_uncertainty(
        ground_problem, ground.x, loss=ground.loss, scale=ground.f_scale
    ).standard_errors
    difference = result.x - ground.x
    z = difference / np.where(se > 0, se, np.inf)
    return ResidualCheck(problem.offsets, ground, difference, z, limit)
