"""What the solvers, the uncertainty, the validation and the offset selection ask of a problem.

A calibration problem maps parameters x (K,) -- the offsets [rad], and whatever
else its target estimates (a placement, a time offset), in the order of
``offsets`` -- to the 2-D residuals of the detections it uses: r (N, 2),
flattened to (2N,), [m] on the ground or [px] in the image (``residual_kind``).

A problem is built on M *candidate* detections (the bound dataset's, or those
of the frames it keeps) and uses N of them (what its outlier rule, or its
target's own selection, keeps). Arrays named ``*_all`` are over the
candidates; the others are over the used detections, in the order of the
residuals' pairs.

- :class:`Problem`: what every problem offers; the solvers
  (:mod:`calibrate.solve.solvers`), the standard errors
  (:mod:`calibrate.assess.uncertainty`), the offset selection
  (:mod:`calibrate.solve.offset_selection`) and the ``poses`` held-out split
  take it.
- :class:`PointProblem`: a problem of detected points at known ground
  positions (a carpet's markers), for the held-out fit and the misplaced-marker
  test of :mod:`calibrate.assess.validation`.

The problems of the targets implement these; nothing here knows them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, Self

import numpy as np

from calibrate.session.binding import BoundDataset
from calibrate.solve.outliers import OutlierRule

#: A ground residual whose ray misses the ground is this on each axis [m] (no gradient).
MISS_PENALTY_M = 10.0
#: An image residual whose point does not project is this on each axis [px] (no gradient).
IMAGE_MISS_PENALTY_PX = 1e4
#: The residual kinds: on the ground [m] or in the image [px].
RESIDUALS = ("ground", "image")
#: |design correlation| at or above which two offsets "cannot be told apart".
PAIR_CORRELATION_LIMIT = 0.99
#: Smallest singular value of the column-normalised Jacobian below which a
#: combination of offsets is weakly determined (its error inflated > 10x).
WEAK_SINGULAR_VALUE = 0.1


class Problem(Protocol):
    """Residuals, Jacobian and normal equations of a dataset for one parameter set."""

    #: (K,) names of the parameters x, in order.
    offsets: tuple[str, ...]
    #: ``'ground'`` ([m]) or ``'image'`` ([px]): what the residuals measure.
    residual_kind: str
    #: The dataset bound to its robot (frames, stamps, joints, robot config).
    bound: BoundDataset
    #: (N,) int: the frame row (of ``bound.dataset.frames``) of each used detection.
    pose_index: np.ndarray
    #: (M,) int: the frame row of each candidate detection.
    pose_index_all: np.ndarray
    #: (N,) int: the robot state (one stamp) of each used detection when several
    #: cameras share stamps (their images share its encoder and IMU errors); None:
    #: every frame is its own state.
    state: np.ndarray | None

    @property
    def n_detections(self) -> int:
        """N, the detections used in the residuals."""
        ...

    @property
    def n_removed(self) -> int:
        """Candidate detections not used (outliers, no ground point, or left out)."""
        ...

    @property
    def marker_ids(self) -> np.ndarray:
        """(N,) int: the target point each used detection sees. An image shows a point
        once, so among the detections of one frame with one id the robust objective
        counts only the nearest (all ids distinct: no such groups)."""
        ...

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(2N,) residuals at x (K,) ([m] or [px]; a miss is a large constant, not NaN)."""
        ...

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """(2N, K) derivative of :meth:`residuals` at x (per unit of each parameter)."""
        ...

    def normal_equations(
        self,
        x: np.ndarray,
        weights: np.ndarray | None = None,
        curvature: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sum_n J_n^T (w_n I + c_n r_n r_n^T) J_n`` (K, K), ``J^T W r`` (K,) and the
        residuals (N, 2) at x, with J_n (2, K) the Jacobian of detection n, ``weights``
        (N,) w_n (default 1) and ``curvature`` (N,) c_n (default 0)."""
        ...

    def cost(self, x: np.ndarray) -> float:
        """The sum of squared ground distances at x [m^2] (the paper's J)."""
        ...

    def ground_points(
        self, x: np.ndarray, inliers_only: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2 or 3) ground points [m] (x, y first) of the used detections at x (all
        M candidates with ``inliers_only=False``), and their (N,) validity (the ray
        meets the ground)."""
        ...

    def with_residual(self, residual: str) -> Self:
        """The same problem (same detections) with residuals of kind ``residual``."""
        ...

    def with_outliers_at(
        self, outlier_x: np.ndarray | Sequence[float], rule: OutlierRule | None = None
    ) -> Self:
        """The same candidates with the detections selected again at ``outlier_x`` (K,)
        (``rule``: the outlier rule to apply, default this problem's)."""
        ...

    def frame_subset(
        self,
        rows: np.ndarray | Sequence[int],
        *,
        rule: OutlierRule | None = None,
        outlier_x: np.ndarray | Sequence[float] | None = None,
    ) -> Self:
        """The same problem on the candidates of the frames ``rows`` (rows of the
        dataset's frame table) only, selected with ``rule`` at ``outlier_x``
        (defaults: this problem's)."""
        ...

    def excluding(self, rows: np.ndarray | Sequence[int]) -> Self:
        """The same problem without the used detections ``rows`` (positions in the
        residuals' order); the selection is not redone."""
        ...


class PointProblem(Problem, Protocol):
    """A :class:`Problem` of detected points whose ground positions are known (a carpet's
    markers): residual n is about the point ``targets[n]``."""

    #: (N, 2) the ground position [m] of the point each used detection sees.
    targets: np.ndarray
    #: (M, 2) the same for every candidate detection.
    targets_all: np.ndarray
    #: (M,) int: the point (marker id) each candidate detection sees.
    marker_ids_all: np.ndarray
    #: (K,) where the outlier rule was applied.
    outlier_x: np.ndarray
    #: The outlier rule that selected the used detections.
    rule: OutlierRule

    def ground_errors(self, x: np.ndarray) -> np.ndarray:
        """(N, 2) ``p_hat - p`` [m] of the used detections at x (a miss: ``MISS_PENALTY_M``)."""
        ...

    def rebuilt(self, bound: BoundDataset, *, rule: OutlierRule | None = None) -> Self:
        """The same kind of problem (residual kind, ground height) built on another bound
        dataset of the same robot, with ``rule`` (default this problem's) applied at
        x = 0."""
        ...
