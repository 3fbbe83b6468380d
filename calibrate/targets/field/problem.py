"""The field calibration problem: line points -> distance to the nearest field line.

Each detected line point's pixel is undistorted once into a camera ray; at
parameters x its ground point is the ray's intersection with the ground
(exactly as for the carpet), moved by the placement correction:

    p(x) = R(place_yaw) (p_0(x_r) - c) + c + (place_x, place_y)

with ``p_0`` the ground point in the field frame at the dataset's nominal
placement (feet centre ``c``), ``x_r`` the robot's offsets [rad] and
``place_*`` the small placement errors [m, m, rad] (``x = (x_r, place)``).

Residuals (the solvers' (N, 2) layout):

- a ``line`` point: ``(r, 0)``, r [m] its signed distance to the nearest field
  line (point-to-segment, point-to-circle). The association is redone at
  every evaluation (ICP-like: the nearest line at the current x), the
  robust loss of the solver takes care of points on no line (a ball, a post);
- a crossing or mark (``L``, ``T``, ``X``, ``mark``): ``p - f``, f the nearest
  field feature of that kind (2-D).

The ray-to-ground map and its Jacobian come from a
:class:`~calibrate.solve.points.CalibrationProblem` over the same rays (one
reference target: its residual is the ground point minus that target), so the
field uses the carpet's geometry and analytic derivatives unchanged.
:class:`FieldProblem` is a :class:`~calibrate.solve.problem.Problem` (residual
kind ``ground``) for the solvers, the standard errors and the offset selection.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.binding import BoundDataset
from calibrate.session.dataset import Detections
from calibrate.solve.outliers import OutlierResult, OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.problem import MISS_PENALTY_M
from calibrate.solve.selection import DetectionSubsets
from calibrate.targets.field.model import FieldModel, circle_distances, segment_distances
from calibrate.targets.field.session import FieldSession

PLACE_NAMES = ("place_x", "place_y", "place_yaw")
#: Units of the placement parameters in x: place_x, place_y in decimetres, place_yaw
#: in rad like the offsets. Why: the solvers limit a step to 30 "degrees" (0.52
#: units: 5 cm) -- a field is periodic in its lines and a metre-long first step
#: lands on another line -- and report every parameter within +-pi units as an
#: angle (31 cm: far beyond a placement error; calibrate/targets/field/run.py refuses more).
PLACE_UNITS = {"place_x": 0.1, "place_y": 0.1, "place_yaw": 1.0}
#: A point farther than this from every field line at the selection's x is not used [m].
DEFAULT_GATE_M = 0.5
@dataclass(frozen=True)
class _ReferencePoint:
    """One point at a known ground position, id 0: the point problem's target of every
    line point (a :class:`~calibrate.session.dataset.PointLayout`)."""

    x: float = 0.5
    y: float = 0.0

    @property
    def ids(self) -> np.ndarray:
        return np.zeros(1, np.int64)

    @property
    def positions(self) -> np.ndarray:
        return np.array([[self.x, self.y]])

    def index_of(self, ids: np.ndarray, missing_ok: bool = False) -> np.ndarray:
        return np.zeros(len(np.asarray(ids).reshape(-1)), np.int64)


#: The point problem's one reference target.
_REFERENCE = _ReferencePoint()


def ground_problem(bound: BoundDataset, session: FieldSession) -> CalibrationProblem:
    """The carpet problem whose residuals are the line points' ground points minus
    ``_REFERENCE``'s position, at the nominal placement (no outlier rule)."""
    points = session.points
    detections = Detections(
        frame_ids=points.frame_ids,
        marker_ids=np.zeros(len(points), np.int64),
        pixels=points.pixels,
    )
    dataset = dataclasses.replace(bound.dataset, detections=detections, carpet=_REFERENCE)
    rebound = dataclasses.replace(
        bound, dataset=dataset, detection_frames=dataset.detection_frame_index()
    )
    return CalibrationProblem(rebound, rule=OutlierRule(passes=0))


def _rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


class FieldProblem(DetectionSubsets):
    """Residuals, Jacobian and normal equations of a field session (x: offsets, placement).

    ``placement``: which of :data:`PLACE_NAMES` are estimated (default all);
    ``fixed``: robot offsets held at the given values [rad] instead of estimated
    (e.g. neck_yaw from a carpet calibration: on the field it cannot be told
    apart from place_yaw);
    ``gate`` [m]: points farther than this from every line at ``select_x`` are
    left out (default x = 0: the gate must exceed what the offsets move a point).
    """

    residual_kind = "ground"

    def __init__(
        self,
        bound: BoundDataset,
        session: FieldSession,
        *,
        placement: Sequence[str] = PLACE_NAMES,
        fixed: dict[str, float] | None = None,
        gate: float = 2.0,
        select_x: np.ndarray | None = None,
    ) -> None:
        unknown = [p for p in placement if p not in PLACE_NAMES]
        if unknown:
            raise CalibrationError(f"placement parameter(s) {unknown}; valid: {PLACE_NAMES}")
        if len(session.points) == 0:
            raise CalibrationError("line_points.csv has no line points: nothing to calibrate on")
        self.session = session
        self.field: FieldModel = session.field
        fixed = dict(fixed or {})
        unknown = sorted(set(fixed) - set(bound.robot.offsets))
        if unknown:
            raise CalibrationError(
                f"fixed offset(s) {unknown} not in the robot's offsets {list(bound.robot.offsets)}"
            )
        self.fixed = fixed
        #: the robot's whole offset set (the pose function's x) and the estimated ones
        self.all_robot_offsets: tuple[str, ...] = bound.robot.offsets
        self.robot_offsets = tuple(n for n in bound.robot.offsets if n not in fixed)
        self._estimated = np.array(
            [bound.robot.offsets.index(n) for n in self.robot_offsets], dtype=int
        )
        self._fixed_x = np.array([fixed.get(n, 0.0) for n in bound.robot.offsets])
        self.placement_names = tuple(p for p in PLACE_NAMES if p in placement)
        self.offsets = self.robot_offsets + self.placement_names
        self.gate = float(gate)
        self.base = ground_problem(bound, session)
        self.reference = np.array([_REFERENCE.x, _REFERENCE.y])
        nominal = bound.dataset.placement
        self.centre = np.array([nominal.x, nominal.y])
        self.kinds_all = session.points.kinds
        self._select(np.zeros(len(self.offsets)) if select_x is None else select_x)

    # -- parameters ----------------------------------------------------------------
    @property
    def bound(self) -> BoundDataset:
        return self.base.bound

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(all robot offsets x_r (fixed ones at their values), placement (dx, dy [m],
        dyaw [rad]), unestimated ones 0) of the parameters x."""
        x = np.asarray(x, dtype=float)
        k = len(self.robot_offsets)
        place = np.zeros(3)
        for name, value in zip(self.placement_names, x[k:], strict=True):
            place[PLACE_NAMES.index(name)] = value * PLACE_UNITS[name]
        x_r = self._fixed_x.copy()
        x_r[self._estimated] = x[:k]
        return x_r, place

    def parameters(self, offsets: dict[str, float], placement: Sequence[float]) -> np.ndarray:
        """x of the estimated robot offsets [rad] and placement (dx, dy [m], dyaw [rad])."""
        place = dict(zip(PLACE_NAMES, placement, strict=True))
        return np.array(
            [offsets.get(n, 0.0) for n in self.robot_offsets]
            + [place[n] / PLACE_UNITS[n] for n in self.placement_names]
        )

    def values(self, x: np.ndarray) -> dict[str, float]:
        """{name: value} of x in SI units: offsets [rad], place_x / place_y [m], place_yaw [rad]."""
        units = [1.0] * len(self.robot_offsets) + [PLACE_UNITS[n] for n in self.placement_names]
        return {n: float(v) * u for n, v, u in zip(self.offsets, x, units, strict=True)}

    # -- selection -------------------------------------------------------------------
    def _select(self, x: np.ndarray) -> None:
        """The points used: a ground point at x and within ``gate`` of a line there."""
        self.select_x = np.asarray(x, dtype=float)
        x_r, _ = self.split(self.select_x)
        self.base = self.base.with_outliers_at(x_r)
        base = self.base
        self.base_kinds = self.kinds_all[base.inlier_index]
        points, valid = self._points(self.select_x)
        distance = self._distances(points)
        keep = valid & (distance <= self.gate)
        if keep.sum() < max(3, len(self.offsets)):
            raise CalibrationError(
                f"only {int(keep.sum())} of {len(self.kinds_all)} line points lie within "
                f"{self.gate:g} m of a field line with a ground point: too few to calibrate "
                f"{len(self.offsets)} parameters (check the field, the placement and the data)"
            )
        self.no_ground = np.zeros(len(self.kinds_all), bool)
        self.no_ground[np.setdiff1d(np.arange(len(self.kinds_all)), base.inlier_index)] = True
        self.far = np.zeros(len(self.kinds_all), bool)
        self.far[base.inlier_index[valid & ~keep]] = True
        self._use(keep)

    def _use(self, keep: np.ndarray) -> None:
        """Use the base's inliers ``keep`` (M,) bool: the per-point arrays follow."""
        base = self.base
        self.keep = keep
        self.kinds = self.base_kinds[keep]
        self.is_line = self.kinds == "line"
        self.pose_index = base.pose_index[keep]
        self.pose_index_all = base.pose_index_all
        # several cameras: the standard errors cluster by robot state (the images of
        # one stamp share its encoder and IMU errors), as the carpet's
        self.state = None if base.state is None else base.state[keep]
        self.pixels = base.pixels[keep]
        n = int(keep.sum())
        self.inlier_index = np.arange(n)
        self.marker_ids_all = np.arange(n)  # one group per point: no shared marker ids
        self.inlier = np.ones(n, bool)
        self.outliers = OutlierResult(np.ones(n, bool), np.zeros(n, int), 0, {}, {})
        self.rule = OutlierRule(passes=0)
        self.outlier_x = self.select_x

    @classmethod
    def build(cls, bound: BoundDataset, session: FieldSession, **kwargs: object) -> FieldProblem:
        return cls(bound, session, **kwargs)  # type: ignore[arg-type]

    def with_outliers_at(
        self,
        outlier_x: np.ndarray | Sequence[float],
        rule: OutlierRule | None = None,
        gate: float | None = None,
    ) -> FieldProblem:
        """The same data with the points re-selected at ``outlier_x`` (and ``gate``,
        default this one's); the field has no outlier rule (``rule`` is not used)."""
        problem = copy.copy(self)
        if gate is not None:
            problem.gate = float(gate)
        problem._select(np.asarray(outlier_x, dtype=float))
        return problem

    # -- the selection (excluding and frame_subset: DetectionSubsets) -----------------
    def _selection(self) -> tuple[np.ndarray, np.ndarray]:
        return self.keep, np.flatnonzero(self.keep)

    def _keep_frames(self, rows: np.ndarray, keep: np.ndarray) -> None:
        """The line points ``keep`` of the frames ``rows`` alone (the global stage)."""
        self.base = self.base.frame_subset(rows, outlier_x=self.base.outlier_x)
        self.kinds_all = self.kinds_all[keep]

    def with_residual(self, residual: str) -> FieldProblem:
        """This problem: the field has ground residuals only."""
        if residual != "ground":
            raise CalibrationError(
                f"the field problem has ground residuals only (distance to a line), got {residual!r}"
            )
        return self

    @property
    def n_detections(self) -> int:
        """The line points used."""
        return int(self.keep.sum())

    @property
    def n_removed(self) -> int:
        """Line points not used: no ground point, or farther than ``gate`` from a line."""
        return int(len(self.kinds_all) - self.n_detections)

    @property
    def marker_ids(self) -> np.ndarray:
        """(N,) one id per used point: a line point is no identified target."""
        return self.marker_ids_all[self.inlier_index]

    # -- geometry --------------------------------------------------------------------
    def _points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 2) field-frame ground points of the base's inliers at x, (M,) validity."""
        x_r, place = self.split(x)
        p0, valid = self.base.ground_points(x_r)
        return self._place(p0[:, :2], place), valid

    def _place(self, p0: np.ndarray, place: np.ndarray) -> np.ndarray:
        return (p0 - self.centre) @ _rotation(place[2]).T + self.centre + place[:2]

    def ground_points(
        self, x: np.ndarray, inliers_only: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) ground points [m] of the used points at x (field frame), (N,) validity."""
        points, valid = self._points(np.asarray(x, float))
        if inliers_only:
            return points[self.keep], valid[self.keep]
        return points, valid

    def _distances(self, points: np.ndarray) -> np.ndarray:
        """(M,) distance of each base point to the nearest line (lines) / feature (others)."""
        distance = np.full(len(points), np.inf)
        lines = self.base_kinds == "line"
        if lines.any():
            distance[lines] = np.abs(self._line_residuals(points[lines])[0])
        for kind in np.unique(self.base_kinds[~lines]):
            rows = self.base_kinds == kind
            distance[rows] = np.linalg.norm(self._feature_residuals(points[rows], kind), axis=1)
        return distance

    def _line_residuals(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) signed distances to the nearest line and (n, 2) their gradients w.r.t. p."""
        field = self.field
        seg_d, seg_n = segment_distances(points, field.segments)
        best = np.argmin(seg_d, axis=1)
        rows = np.arange(len(points))
        distance = seg_d[rows, best]
        a, b = field.segments[best, 0], field.segments[best, 1]
        direction = b - a
        t = np.einsum("nk,nk->n", points - a, direction) / np.sum(direction**2, axis=1)
        closest = a + np.clip(t, 0.0, 1.0)[:, None] * direction
        offset = points - closest
        # signed by a fixed normal of the line; the gradient is the unit offset
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        sign = np.where(np.einsum("nk,nk->n", offset, normal) < 0, -1.0, 1.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            gradient = np.where(
                distance[:, None] > 1e-12, offset / distance[:, None], seg_n[rows, best]
            )
        residual, grad = sign * distance, sign[:, None] * gradient
        if len(field.circles):
            circle_d = circle_distances(points, field.circles)
            c_best = np.argmin(circle_d, axis=1)
            closer = circle_d[rows, c_best] < distance
            if closer.any():
                circles = field.circles[c_best[closer]]
                radial = points[closer] - circles[:, :2]
                norm = np.linalg.norm(radial, axis=1)
                residual[closer] = norm - circles[:, 2]
                grad[closer] = radial / np.maximum(norm, 1e-12)[:, None]
        return residual, grad

    def _feature_residuals(self, points: np.ndarray, kind: str) -> np.ndarray:
        """(n, 2) ``p - f`` to the nearest field feature of ``kind``."""
        features = self.field.features[self.field.feature_kinds == kind]
        if not len(features):
            return np.full((len(points), 2), MISS_PENALTY_M)
        d = np.linalg.norm(points[:, None, :] - features[None], axis=2)
        return points - features[np.argmin(d, axis=1)]

    # -- residuals -------------------------------------------------------------------
    def _evaluate(self, x: np.ndarray, jacobian: bool):  # noqa: ANN202
        """Residuals (N, 2), validity (N,) and optionally the Jacobian (N, 2, K)."""
        x = np.asarray(x, dtype=float)
        x_r, place = self.split(x)
        p0, valid = self.base.ground_points(x_r)
        p0, valid = p0[self.keep, :2], valid[self.keep]
        rotation = _rotation(place[2])
        p = (p0 - self.centre) @ rotation.T + self.centre + place[:2]
        n = len(p)
        residuals = np.zeros((n, 2))
        grad = np.zeros((n, 2, 2))  # d residual / d p
        lines = self.is_line
        if lines.any():
            r, g = self._line_residuals(p[lines])
            residuals[lines, 0] = r
            grad[lines, 0, :] = g
        for kind in np.unique(self.kinds[~lines]):
            rows = self.kinds == kind
            residuals[rows] = self._feature_residuals(p[rows], kind)
            grad[rows] = np.eye(2)
        residuals[~valid] = (MISS_PENALTY_M, 0.0)  # a miss: large, never both axes equal
        if not jacobian:
            return residuals, valid, None
        k_r = len(self.robot_offsets)
        jac = np.zeros((n, 2, len(self.offsets)))
        if k_r:
            dp0 = self.base.jacobian(x_r).reshape(-1, 2, len(self.all_robot_offsets))
            dp0 = dp0[self.keep][:, :, self._estimated]  # (N, 2, K_r)
            dp = np.einsum("ij,njk->nik", rotation, dp0)
            jac[:, :, :k_r] = np.einsum("nij,njk->nik", grad, dp)
        c, s = np.cos(place[2]), np.sin(place[2])
        d_rotation = np.array([[-s, -c], [c, -s]])
        d_place = {
            "place_x": np.array([1.0, 0.0])[None].repeat(n, 0),
            "place_y": np.array([0.0, 1.0])[None].repeat(n, 0),
            "place_yaw": (p0 - self.centre) @ d_rotation.T,
        }
        for column, name in enumerate(self.placement_names, start=k_r):
            jac[:, :, column] = PLACE_UNITS[name] * np.einsum("nij,nj->ni", grad, d_place[name])
        jac[~valid] = 0.0
        return residuals, valid, jac

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(2N,) residuals [m] (see the module docstring)."""
        return self._evaluate(x, False)[0].ravel()

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """(2N, K) analytic Jacobian of :meth:`residuals`."""
        return self._evaluate(x, True)[2].reshape(-1, len(self.offsets))

    def cost(self, x: np.ndarray) -> float:
        """The sum of squared residuals at x [m^2] (distances to the lines and features)."""
        r = self.residuals(x)
        return float(r @ r)

    def objective(self, x: np.ndarray) -> float:
        return self.cost(x)

    def normal_equations(
        self,
        x: np.ndarray,
        weights: np.ndarray | None = None,
        curvature: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sum_n J_n^T (w_n I + c_n r_n r_n^T) J_n`` (K, K), ``J^T W r`` (K,), residuals (N, 2)
        (the contract of :meth:`calibrate.solve.problem.Problem.normal_equations`)."""
        residuals, _, jac = self._evaluate(x, True)
        w = np.ones(len(residuals)) if weights is None else weights
        jtj = np.einsum("n,nik,nil->kl", w, jac, jac)
        jr = np.einsum("nik,ni->nk", jac, residuals)
        if curvature is not None:
            jtj = jtj + np.einsum("n,nk,nl->kl", curvature, jr, jr)
        jtr = np.einsum("n,nk->k", w, jr)
        return jtj, jtr, residuals

    # -- statistics ------------------------------------------------------------------
    def distances(self, x: np.ndarray) -> np.ndarray:
        """(N,) distance of each used point to its line / feature at x [m]."""
        return np.linalg.norm(self.residuals(x).reshape(-1, 2), axis=1)

    def statistics(self, x: np.ndarray) -> dict[str, float]:
        """J, J / point, RMS, mean and max distance to the lines at x."""
        d = self.distances(x)
        cost = float(np.sum(d**2))
        return {
            "J": cost,
            "J_per_detection": cost / len(d),
            "rms_m": float(np.sqrt(cost / len(d))),
            "mean_error_m": float(d.mean()),
            "median_error_m": float(np.median(d)),
            "max_error_m": float(d.max()),
        }
