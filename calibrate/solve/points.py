"""The calibration problem: data + robot + offset set -> residuals, cost J, Jacobian.

Building the problem (:meth:`CalibrationProblem.build`) is separate from
solving it (:mod:`calibrate.solve.solvers`): a problem can be evaluated and tested
without any optimiser.

- Each detection's pixel is undistorted once into a camera ray; only the
  camera poses depend on the offsets x (K,) [rad].
- Outliers: :mod:`calibrate.solve.outliers` at ``outlier_x`` (default x = 0, the
  paper's); detections whose ray misses the ground there are removed too
  (reason ``no_ground``).
- ``residual='ground'`` (default, the paper's): ``p_hat_i(x) - p_i`` on the
  ground [m]; ``residual='image'``: reprojection error of the true marker
  centre [px], where the noise really is. The paper's cost
  ``J(x) = sum_i |p_hat_i(x) - p_i|^2`` over inliers is always available.
- A ray that misses the ground at some x during optimisation contributes
  :data:`~calibrate.solve.problem.MISS_PENALTY_M` per axis (and no gradient)
  instead of NaN.
- Several cameras (dataset version 2): each detection is undistorted and
  projected with its frame's camera, the outlier rule groups detections by
  camera and marker, and :meth:`CalibrationProblem.camera_view` gives the
  problem of one camera's frames (same inliers, same offsets x).
- Camera intrinsics (:meth:`CalibrationProblem.with_intrinsics`): x is then the
  offsets followed by intrinsic parameters (:mod:`calibrate.solve.intrinsics`: names,
  units); each evaluation undistorts the pixels of the cameras they move again (Newton
  to convergence from the nominal rays) and projects through the cameras at x. Their
  Jacobian columns are per detection; the offsets' columns keep the frame-wise
  assembly. Without intrinsic parameters none of this runs.

It is the point targets' :class:`~calibrate.solve.problem.PointProblem`.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from calibrate.exceptions import CalibrationError, ObservabilityError
from calibrate.session.binding import BoundDataset, HeldPoseFunction, hold
from calibrate.solve.intrinsics import CameraAt, IntrinsicParameters
from calibrate.solve.outliers import OutlierResult, OutlierRule, remove_outliers
from calibrate.solve.problem import IMAGE_MISS_PENALTY_PX, MISS_PENALTY_M, RESIDUALS
from calibrate.solve.selection import DetectionSubsets
from ipm.camera import CameraModel
from ipm.ground import rays_to_ground
from robot_description.kinematics import skew
from robot_description.model import CameraPoses

_UPPER = [(i, j) for i in range(6) for j in range(i, 6)]


@dataclass(frozen=True)
class Observability:
    """Singular values of the column-scaled Jacobian at x = 0, and what they say."""

    singular_values: np.ndarray  # (K,) descending, of the column-normalised Jacobian
    column_norms: np.ndarray  # (K,) sensitivity of the residuals to each offset
    null_direction: np.ndarray  # (K,) right singular vector of the smallest value

    @property
    def condition(self) -> float:
        s = self.singular_values
        return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


class CalibrationProblem(DetectionSubsets):
    """Residuals and cost of one dataset for one offset set (x in the order of ``offsets``)."""

    #: the camera intrinsics estimated after the offsets (None: the dataset's, fixed)
    intrinsics: IntrinsicParameters | None = None

    def __init__(
        self,
        bound: BoundDataset,
        *,
        rule: OutlierRule | None = None,
        residual: str = "ground",
        height: float = 0.0,
        outlier_x: np.ndarray | None = None,
    ) -> None:
        if residual not in RESIDUALS:
            raise CalibrationError(f"residual must be one of {RESIDUALS}, got {residual!r}")
        self.bound = bound
        self.residual_kind = residual
        self.height = float(height)
        self.rule = rule or OutlierRule()
        dataset = bound.dataset
        #: the estimated offsets (the model's, but those ``bound`` holds)
        self.offsets: tuple[str, ...] = bound.offsets
        self.camera = dataset.camera
        #: intrinsics per robot camera (index as ``bound.robot.camera_names``)
        self.camera_models = bound.camera_models
        self.pose_index_all = bound.detection_frames
        #: (N,) index of each detection's camera
        self.camera_index_all = bound.camera_index[self.pose_index_all]
        if len(self.camera_models) == 1:
            normalized = self.camera.undistort(dataset.detections.pixels)
        else:
            normalized = np.empty((len(self.pose_index_all), 2))
            for c, mask in self._camera_masks(self.camera_index_all):
                normalized[mask] = self.camera_models[c].undistort(
                    dataset.detections.pixels[mask]
                )
        self.rays_all = np.column_stack([normalized, np.ones(len(normalized))])
        self.targets_all = dataset.marker_positions()
        self.marker_ids_all = dataset.detections.marker_ids
        self.pixels_all = dataset.detections.pixels
        #: (N,) the robot state (one stamp) of each detection, with several cameras:
        #: their images of one state share its encoder and IMU errors (None: one camera,
        #: every frame its own state)
        self.state_all: np.ndarray | None = None
        if len(self.camera_models) > 1:
            _, state_of_row = np.unique(dataset.frames.stamps, return_inverse=True)
            self.state_all = state_of_row[self.pose_index_all]
        self._select(np.zeros(len(self.offsets)) if outlier_x is None else outlier_x)

    def _select(self, outlier_x: np.ndarray | Sequence[float]) -> None:
        """Outlier removal at ``outlier_x`` and the inlier arrays (grouped by frame)."""
        self.outlier_x = np.asarray(outlier_x, dtype=float)
        points0, valid0 = self._ground_at(self.outlier_x, candidates=True)
        self.points_at_outlier_x = points0
        self.no_ground = ~valid0 | ~np.all(np.isfinite(self.rays_all), axis=1)
        self.outliers: OutlierResult = remove_outliers(
            np.nan_to_num(points0[:, :2]), self.outlier_groups(), ~self.no_ground, self.rule
        )
        self._use(self.outliers.keep)

    def _use(self, inlier: np.ndarray) -> None:
        """The inlier arrays of the (N,) mask ``inlier``, grouped by frame."""
        self.inlier = inlier
        if self.inlier.sum() < max(3, len(self.offsets)):
            raise CalibrationError(
                f"only {int(self.inlier.sum())} usable detections of {len(self.inlier)} "
                f"({int(self.no_ground.sum())} miss the ground): too few to calibrate "
                f"{len(self.offsets)} offsets"
            )
        # inliers grouped by frame (for the normal equations)
        self.inlier_index = np.flatnonzero(self.inlier)
        self.inlier_index = self.inlier_index[
            np.argsort(self.pose_index_all[self.inlier_index], kind="stable")
        ]
        self.rays = self.rays_all[self.inlier_index]
        self.pose_index = self.pose_index_all[self.inlier_index]
        self.targets = self.targets_all[self.inlier_index]
        self.pixels = self.pixels_all[self.inlier_index]
        self.camera_index = self.camera_index_all[self.inlier_index]
        self.state = None if self.state_all is None else self.state_all[self.inlier_index]
        self._segment_starts = np.flatnonzero(np.r_[True, np.diff(self.pose_index) != 0])
        self._segment_frames = self.pose_index[self._segment_starts]

    def _camera_masks(self, index: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """(camera, mask) of every camera that has rows in ``index`` (N,)."""
        return [(int(c), index == c) for c in np.unique(index)]

    def outlier_groups(self) -> np.ndarray:
        """(N,) the outlier rule's group of each detection: its marker id, per camera when
        the detections come from several cameras (each camera sees a marker's cluster
        smeared by its own mount offsets)."""
        cameras = np.unique(self.camera_index_all)
        if len(cameras) <= 1:
            return self.marker_ids_all
        span = int(np.max(np.abs(self.marker_ids_all), initial=0)) + 1
        return self.camera_index_all.astype(np.int64) * 2 * span + self.marker_ids_all

    @property
    def camera_names(self) -> tuple[str, ...]:
        """The robot's cameras (index as ``camera_index``)."""
        return self.bound.robot.camera_names

    def cameras_present(self) -> list[int]:
        """Indices of the cameras that have detections in this problem."""
        return sorted(set(np.unique(self.camera_index_all).tolist()))

    def camera_view(self, camera: int | str) -> CalibrationProblem:
        """The problem of one camera's frames: the same offsets x, rule and outlier point
        (so the same inliers: the rule groups by camera), for per-camera statistics."""
        index = camera if isinstance(camera, int) else self.camera_names.index(camera)
        rows = np.flatnonzero(self.bound.camera_index == index)
        return self.frame_subset(rows)

    def holding(self, held: Mapping[str, float]) -> CalibrationProblem:
        """The same problem (same inliers) with the offsets ``held`` (name -> [rad])
        held at those values as well: fewer offsets to estimate. Intrinsic parameters
        are held the same way (name -> x units)."""
        intrinsic = {}
        if self.intrinsics is not None:
            known = {*self.intrinsics.names, *self.intrinsics.held}
            intrinsic = {k: float(v) for k, v in held.items() if k in known}
            held = {k: v for k, v in held.items() if k not in intrinsic}
        bound = self.bound
        merged = {**(bound.held or {}), **{k: float(v) for k, v in held.items()}}
        if isinstance(bound.poses, HeldPoseFunction):
            base = bound.poses.poses
        else:
            base = bound.poses
        view = copy.copy(self)
        view.bound = dataclasses.replace(
            bound, poses=hold(base, bound.robot, merged), held=merged
        )
        keep = [i for i, n in enumerate(self.offsets) if n not in merged and n not in intrinsic]
        view.offsets = view.bound.offsets
        if self.intrinsics is not None:
            view.intrinsics = self.intrinsics.holding(intrinsic)
            view.offsets = (*view.offsets, *view.intrinsics.names)
        view.outlier_x = self.outlier_x[keep]
        return view

    def with_intrinsics(self, names: Sequence[str]) -> CalibrationProblem:
        """The same problem (same inliers) whose x is (the offsets, then the intrinsic
        parameters ``names``): ``<camera>/fx``, ``fy``, ``cx``, ``cy``, ``k1``, ``k2``
        (camera: one of ``camera_names``, ``camera`` for a robot with one camera;
        units in :mod:`calibrate.solve.intrinsics`). On a problem with intrinsic
        parameters already, ``names`` come after them. ``outlier_x`` gets zeros
        appended. With :func:`~calibrate.solve.latency.time_offset_problem` before or
        after it the intrinsic parameters stay last (after the time offset)."""
        if self.intrinsics is None:
            parameters = IntrinsicParameters.of(names, self.camera_names, self.camera_models)
        else:
            parameters = self.intrinsics.extended(names)
        return self._with_parameters(parameters)

    def _with_parameters(self, parameters: IntrinsicParameters) -> CalibrationProblem:
        """The same problem estimating ``parameters``, which extend this problem's own."""
        before = () if self.intrinsics is None else self.intrinsics.names
        added = parameters.names[len(before) :]
        view = copy.copy(self)
        view.intrinsics = parameters
        view.offsets = (*self.offsets, *added)
        view.outlier_x = np.r_[self.outlier_x, np.zeros(len(added))]
        return view

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x (K,) -> the offsets' part (the pose function's x) and the intrinsics' (Ki,)."""
        x = np.asarray(x, dtype=float)
        names = self.intrinsics.names
        k = len(self.offsets) - len(names)
        if tuple(self.offsets[k:]) != names:
            raise CalibrationError(
                f"the intrinsic parameters {list(names)} must come last in the parameters "
                f"{list(self.offsets)} (add the time offset before the intrinsics)"
            )
        if x.shape != (len(self.offsets),):
            raise CalibrationError(
                f"expected {len(self.offsets)} values for {list(self.offsets)}, got {x.tolist()}"
            )
        return x[:k], x[k:]

    def intrinsic_values(self, x: np.ndarray) -> dict[str, float]:
        """The SI value of every intrinsic parameter (free and held) at x (K,): name ->
        px (fx, fy, cx, cy) or unitless (k1, k2); empty without intrinsic parameters."""
        if self.intrinsics is None:
            return {}
        return self.intrinsics.values(self._split(x)[1])

    def refined_cameras(self, x: np.ndarray) -> dict[str, CameraModel]:
        """The camera model at x (K,) of each camera with intrinsic parameters (free or
        held): name (as in the parameter names) -> CameraModel; empty without them."""
        if self.intrinsics is None:
            return {}
        return self.intrinsics.models(self._split(x)[1])

    @classmethod
    def build(cls, bound: BoundDataset, **kwargs: object) -> CalibrationProblem:
        """Build the problem (outlier removal at x = 0 included); see the class docstring."""
        return cls(bound, **kwargs)  # type: ignore[arg-type]

    def with_outliers_at(
        self, outlier_x: np.ndarray | Sequence[float], rule: OutlierRule | None = None
    ) -> CalibrationProblem:
        """The same data with the outlier rule (``rule``, default this problem's) applied
        at ``outlier_x`` instead (the undistorted rays are shared, not recomputed)."""
        problem = copy.copy(self)
        if rule is not None:
            problem.rule = rule
        problem._select(outlier_x)
        return problem

    def rebuilt(
        self, bound: BoundDataset, *, rule: OutlierRule | None = None
    ) -> CalibrationProblem:
        """The same kind of problem (residual kind, ground height) built on ``bound``,
        another bound dataset of the same robot, with ``rule`` (default this
        problem's) applied at x = 0."""
        problem = type(self).build(
            bound,
            rule=self.rule if rule is None else rule,
            residual=self.residual_kind,
            height=self.height,
        )
        if self.intrinsics is None:
            return problem
        problem = problem._with_parameters(self.intrinsics.on(problem.camera_models))
        if self.intrinsics.held:  # the rule at x = 0 sees the held intrinsics
            problem._select(problem.outlier_x)
        return problem

    # -- the selection (excluding and frame_subset: DetectionSubsets) ---------------
    def _selection(self) -> tuple[np.ndarray, np.ndarray]:
        return self.inlier, self.inlier_index

    def _keep_frames(self, rows: np.ndarray, keep: np.ndarray) -> None:
        """The candidates ``keep`` (M,) of the frames ``rows`` alone, with the camera poses
        rebuilt for these frames (one Pinocchio pass over them), so every evaluation
        costs in proportion to the frames kept; ``bound.dataset`` stays the whole
        dataset."""
        bound = self.bound
        frames = bound.dataset.frames
        if len(bound.quaternions) != len(frames.frame_ids):
            # rows index the dataset's frames, which a subset no longer has all of
            raise CalibrationError(
                "frame_subset of a problem that is already a frame subset: take the "
                "subset from the whole problem"
            )
        joints = bound.joints
        if joints is None:
            joints = {k: v for k, v in frames.joints.items() if k in bound.robot.joint_names}
        joints = {k: v[rows] for k, v in joints.items()}
        placement = bound.dataset.placement
        cameras = None if bound.frame_cameras is None else bound.frame_cameras[rows]
        poses = hold(
            bound.robot.pose_function(
                joints, bound.quaternions[rows], (placement.x, placement.y, placement.yaw), cameras
            ),
            bound.robot,
            bound.held,
        )
        new_row = np.full(len(frames.frame_ids), -1)
        new_row[rows] = np.arange(len(rows))
        self.bound = dataclasses.replace(
            bound,
            quaternions=bound.quaternions[rows],
            poses=poses,
            detection_frames=new_row[bound.detection_frames[keep]],
            frame_cameras=cameras,
        )
        self.rays_all = self.rays_all[keep]
        self.pose_index_all = new_row[self.pose_index_all[keep]]
        self.targets_all = self.targets_all[keep]
        self.marker_ids_all = self.marker_ids_all[keep]
        self.pixels_all = self.pixels_all[keep]
        self.camera_index_all = self.camera_index_all[keep]
        self.state_all = None if self.state_all is None else self.state_all[keep]

    def with_residual(self, residual: str) -> CalibrationProblem:
        """The same problem (same inliers) with another residual kind."""
        if residual not in RESIDUALS:
            raise CalibrationError(f"residual must be one of {RESIDUALS}, got {residual!r}")
        view = copy.copy(self)
        view.residual_kind = residual
        return view

    # -- sizes -----------------------------------------------------------------
    @property
    def n_detections(self) -> int:
        """Inlier detections used in the cost."""
        return int(self.inlier.sum())

    @property
    def n_removed(self) -> int:
        """Detections removed: outliers and those without a ground point at ``outlier_x``."""
        return int((~self.inlier).sum())

    @property
    def marker_ids(self) -> np.ndarray:
        """(N,) the marker id of each inlier detection."""
        return self.marker_ids_all[self.inlier_index]

    # -- ground points -----------------------------------------------------------
    def _ground(self, x: np.ndarray, rays: np.ndarray, pose_index: np.ndarray):  # noqa: ANN202
        poses = self.bound.poses(x)
        return rays_to_ground(
            poses.R_world_camera, poses.t_world_camera, rays, pose_index, self.height
        )

    def _ground_at(self, x: np.ndarray, candidates: bool) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_ground` of the used detections (or every candidate) at x (K,)."""
        if candidates:
            rays, pose_index = self.rays_all, self.pose_index_all
        else:
            rays, pose_index = self.rays, self.pose_index
        if self.intrinsics is None:
            return self._ground(x, rays, pose_index)
        x_pose, x_intrinsics = self._split(x)
        if candidates:
            pixels, cameras = self.pixels_all, self.camera_index_all
        else:
            pixels, cameras = self.pixels, self.camera_index
        normalized = self.intrinsics.normalized(
            self.intrinsics.at(x_intrinsics), pixels, cameras, rays[:, :2]
        )
        return self._ground(x_pose, _rays(normalized), pose_index)

    def ground_points(
        self, x: np.ndarray, inliers_only: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) ground points [m] and (N,) validity of the (inlier) detections at x."""
        return self._ground_at(np.asarray(x, float), candidates=not inliers_only)

    def ground_errors(self, x: np.ndarray) -> np.ndarray:
        """(N, 2) ``p_hat - p`` of the inliers [m]; misses count ``MISS_PENALTY_M`` per axis."""
        points, valid = self.ground_points(x)
        errors = points[:, :2] - self.targets
        errors[~valid] = MISS_PENALTY_M
        return errors

    def cost(self, x: np.ndarray) -> float:
        """The paper's J(x) = sum |p_hat - p|^2 over the inliers [m^2]."""
        return float(np.sum(self.ground_errors(x) ** 2))

    # -- residuals -------------------------------------------------------------
    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(2N,) residuals of the chosen kind ([m] on the ground or [px] in the image)."""
        x = np.asarray(x, dtype=float)
        if self.residual_kind == "ground":
            return self.ground_errors(x).ravel()
        return self._image_errors(x).ravel()

    def _image_errors(self, x: np.ndarray) -> np.ndarray:
        cameras = None
        if self.intrinsics is not None:
            x, x_intrinsics = self._split(x)
            cameras = self.intrinsics.at(x_intrinsics)
        poses = self.bound.poses(x)
        R = poses.R_world_camera[self.pose_index]
        targets = np.column_stack([self.targets, np.full(len(self.targets), self.height)])
        points_camera = np.einsum("nji,nj->ni", R, targets - poses.t_world_camera[self.pose_index])
        pixels, valid = self._project(points_camera, cameras)
        errors = pixels - self.pixels
        errors[~valid] = IMAGE_MISS_PENALTY_PX
        return errors

    def _project(
        self, points_camera: np.ndarray, cameras: list[CameraAt | None] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixels of the inliers' camera-frame points (N, 3), each with its camera; valid
        only in front of the camera and inside the distortion's injective region (beyond it
        the polynomial folds back, or runs off to 1e30 px for a wrong-id target far outside
        the view: a miss, not a residual). ``cameras``: the cameras at the intrinsic
        parameters' x (default the dataset's; one that is no camera there: misses)."""
        if cameras is None and len(self.camera_models) == 1:
            return self._project_with(self.camera, points_camera)
        models = self.camera_models if cameras is None else _models(cameras)
        pixels = np.empty((len(points_camera), 2))
        valid = np.zeros(len(points_camera), dtype=bool)
        for c, mask in self._camera_masks(self.camera_index):
            if models[c] is None:
                pixels[mask] = np.nan
                continue
            pixels[mask], valid[mask] = self._project_with(models[c], points_camera[mask])
        return pixels, valid

    @staticmethod
    def _project_with(camera, points_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        pixels, valid = camera.project(points_camera)
        if valid.any():
            front = points_camera[valid]
            valid[valid] = camera.in_valid_domain(front[:, :2] / front[:, 2:3])
        return pixels, valid

    def _project_jacobian(
        self, points_camera: np.ndarray, cameras: list[CameraAt | None] | None = None
    ) -> np.ndarray:
        """(N, 2, 3) pixel derivatives of the inliers' camera-frame points, per camera
        (``cameras`` as in :meth:`_project`; NaN for one that is no camera)."""
        if cameras is None and len(self.camera_models) == 1:
            return self.camera.project_jacobian(points_camera)
        models = self.camera_models if cameras is None else _models(cameras)
        out = np.empty((len(points_camera), 2, 3))
        for c, mask in self._camera_masks(self.camera_index):
            if models[c] is None:
                out[mask] = np.nan
                continue
            out[mask] = models[c].project_jacobian(points_camera[mask])
        return out

    def objective(self, x: np.ndarray) -> float:
        """Sum of squared residuals of the chosen kind (what the solvers minimise)."""
        r = self.residuals(x)
        return float(r @ r)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """(2N, K) analytic Jacobian of :meth:`residuals` (Pinocchio-derived pose derivatives)."""
        if self.intrinsics is not None:
            _, blocks, _, pose_jac, intrinsic = self._intrinsic_blocks(x)
            pose = np.einsum("ijn,nkj->nik", blocks, pose_jac[self.pose_index])
            return np.concatenate([pose, intrinsic], axis=2).reshape(-1, len(self.offsets))
        _, blocks, _, pose_jac = self._blocks(np.asarray(x, dtype=float))
        frame_jac = pose_jac[self.pose_index]  # (N, K, 6)
        return np.einsum("ijn,nkj->nik", blocks, frame_jac).reshape(-1, len(self.offsets))

    def normal_equations(
        self,
        x: np.ndarray,
        weights: np.ndarray | None = None,
        curvature: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``J^T W J`` (K, K), ``J^T W r`` (K,) and the residuals (N, 2) at x.

        Assembled frame by frame: a detection's residual depends on x only
        through its frame's camera pose, ``J_n = C_n J_f`` with ``C_n`` (2, 6)
        and the frame's pose derivative ``J_f`` (6, K), so
        ``J^T J = sum_f J_f^T (sum_n C_n^T C_n) J_f``: the per-detection work
        is independent of K and no (2N, K) matrix is formed.

        ``weights`` (N,) w_n; ``curvature`` (N,) c_n adds a rank-one term per
        detection to the first matrix only: ``sum_n J_n^T (w_n I + c_n r_n
        r_n^T) J_n``, the Gauss-Newton part of a robust loss's Hessian
        (w = rho', c = 2 rho'' / s^2), while the second stays ``J^T W r``.

        With intrinsic parameters, their columns D_n (2, Ki) are per detection:
        ``sum_n J_f^T C_n^T H_n D_n`` per frame and ``sum_n D_n^T H_n D_n``, with
        H_n = w_n I + c_n r_n r_n^T.
        """
        if self.intrinsics is not None:
            return self._intrinsic_normal_equations(x, weights, curvature)
        residuals, blocks, _, pose_jac = self._blocks(np.asarray(x, dtype=float))
        weighted, hessian = _weighted_blocks(residuals, blocks, weights, curvature)
        jtj, jtr = self._frame_sums(residuals, blocks, weighted, hessian, pose_jac)
        return jtj, jtr, residuals

    def _frame_sums(
        self,
        residuals: np.ndarray,
        blocks: np.ndarray,
        weighted: np.ndarray,
        hessian: np.ndarray,
        pose_jac: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The offsets' ``J^T W J`` (K, K) and ``J^T W r`` (K,), frame by frame, from the
        pose blocks (2, 6, N), their weighted forms and the pose Jacobian (F, K, 6)."""
        rows = np.empty((len(_UPPER) + 6, residuals.shape[0]))  # filled in place
        other = np.empty(residuals.shape[0])
        for row, (i, j) in enumerate(_UPPER):
            np.multiply(hessian[0, i], blocks[0, j], out=rows[row])
            rows[row] += np.multiply(hessian[1, i], blocks[1, j], out=other)
        for i in range(6):
            np.multiply(weighted[0, i], residuals[:, 0], out=rows[len(_UPPER) + i])
            rows[len(_UPPER) + i] += np.multiply(weighted[1, i], residuals[:, 1], out=other)
        sums = np.add.reduceat(rows, self._segment_starts, axis=1)  # (27, S)
        gram = np.empty((len(self._segment_starts), 6, 6))
        for row, (i, j) in enumerate(_UPPER):
            gram[:, i, j] = gram[:, j, i] = sums[row]
        jf = pose_jac[self._segment_frames]  # (S, K, 6)
        jtj = np.einsum("ski,sij,slj->kl", jf, gram, jf, optimize=True)
        jtr = np.einsum("ski,is->k", jf, sums[len(_UPPER) :])
        return jtj, jtr

    def _intrinsic_normal_equations(
        self, x: np.ndarray, weights: np.ndarray | None, curvature: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`normal_equations` with intrinsic parameters (their columns last)."""
        residuals, blocks, _, pose_jac, intrinsic = self._intrinsic_blocks(x)
        weighted, hessian = _weighted_blocks(residuals, blocks, weights, curvature)
        jtj_pose, jtr_pose = self._frame_sums(residuals, blocks, weighted, hessian, pose_jac)
        # offsets x intrinsics: C_n^T H_n D_n (N, 6, Ki) summed over each frame, then J_f^T
        per_detection = hessian[0].T[:, :, None] * intrinsic[:, 0, None, :]
        per_detection += hessian[1].T[:, :, None] * intrinsic[:, 1, None, :]
        sums = np.add.reduceat(per_detection, self._segment_starts, axis=0)  # (S, 6, Ki)
        cross = np.einsum("ski,sij->kj", pose_jac[self._segment_frames], sums)
        # intrinsics x intrinsics: sum_n D_n^T (w_n I + c_n r_n r_n^T) D_n
        flat = intrinsic.reshape(2 * len(residuals), intrinsic.shape[2])  # (2N, Ki)
        w = np.ones(len(residuals)) if weights is None else weights
        weighted_flat = flat * np.repeat(w, 2)[:, None]
        inner = flat.T @ weighted_flat
        if curvature is not None:
            along = intrinsic[:, 0] * residuals[:, :1] + intrinsic[:, 1] * residuals[:, 1:]
            inner += (along * curvature[:, None]).T @ along  # along: D_n^T r_n (N, Ki)
        jtj = np.block([[jtj_pose, cross], [cross.T, inner]])
        jtr = np.concatenate([jtr_pose, weighted_flat.T @ residuals.ravel()])
        return jtj, jtr, residuals

    def _blocks(self, x: np.ndarray):  # noqa: ANN202
        """Residuals (N, 2), their derivative w.r.t. each detection's camera pose
        as [phi, dt] (world left perturbation) stored (2, 6, N), validity (N,),
        and the pose Jacobian (F, K, 6) (K: the offsets, without intrinsics)."""
        if self.intrinsics is not None:
            return self._intrinsic_blocks(x)[:4]
        poses, pose_jac = self.bound.poses.with_jacobian(x)
        return self._pose_blocks(poses, pose_jac, self.rays, None)

    def _intrinsic_blocks(
        self, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_blocks` at x (K,) with intrinsic parameters, and the residuals'
        derivative w.r.t. them (N, 2, Ki) (0 where a residual is a miss)."""
        x_pose, x_intrinsics = self._split(x)
        cameras = self.intrinsics.at(x_intrinsics)
        poses, pose_jac = self.bound.poses.with_jacobian(x_pose)
        R = poses.R_world_camera[self.pose_index]
        t = poses.t_world_camera[self.pose_index]
        if self.residual_kind == "ground":
            normalized = self.intrinsics.normalized(
                cameras, self.pixels, self.camera_index, self.rays[:, :2]
            )
            rays = _rays(normalized)
            residuals, blocks, valid, _ = self._pose_blocks(poses, pose_jac, rays, None)
            # p = t + tau R ray on z = h: dp / d ray = tau P R (P: along the plane)
            d = np.einsum("nij,nj->ni", R, rays)
            tau = (self.height - t[:, 2]) / d[:, 2]
            slope = -d[:, :2] / d[:, 2:3]
            d_point_ray = tau[:, None, None] * (
                R[:, :2, :2] + slope[:, :, None] * R[:, 2, None, :2]
            )
            d_ray = self.intrinsics.ray_jacobian(cameras, normalized, self.camera_index)
            intrinsic = d_point_ray @ d_ray
        else:
            residuals, blocks, valid, _ = self._pose_blocks(poses, pose_jac, self.rays, cameras)
            targets = np.column_stack([self.targets, np.full(len(self.targets), self.height)])
            points_camera = np.einsum("nji,nj->ni", R, targets - t)
            with np.errstate(invalid="ignore", divide="ignore"):
                normalized = points_camera[:, :2] / points_camera[:, 2:3]
            intrinsic = self.intrinsics.pixel_jacobian(cameras, normalized, self.camera_index)
        intrinsic[~valid] = 0.0
        return residuals, blocks, valid, pose_jac, intrinsic

    def _pose_blocks(
        self,
        poses: CameraPoses,
        pose_jac: np.ndarray,
        rays: np.ndarray,
        cameras: list[CameraAt | None] | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_blocks` from the camera poses at x and their Jacobian, the inliers'
        rays (N, 3) and the cameras (:meth:`_project`)."""
        R = poses.R_world_camera[self.pose_index]
        t = poses.t_world_camera[self.pose_index]
        n = len(self.pose_index)
        if self.residual_kind == "ground":
            blocks = np.zeros((2, 6, n))
            d = np.einsum("nij,nj->ni", R, rays)  # ray directions, world
            tau = (self.height - t[:, 2]) / d[:, 2]
            valid = np.isfinite(tau) & (tau > 0)
            residuals = t[:, :2] + tau[:, None] * d[:, :2] - self.targets
            # p = t + tau d on z = h; R <- exp([w]) R, t <- t + dt:
            # dp = P (dt + tau w x d), P = I - d e_z^T / d_z (stays on the plane)
            dx, dy, dz = d.T
            px, py = -dx / dz, -dy / dz
            blocks[0, 3], blocks[0, 5] = 1.0, px
            blocks[1, 4], blocks[1, 5] = 1.0, py
            # -tau P [d]x, with [d]x rows (0, -dz, dy), (dz, 0, -dx), (-dy, dx, 0)
            blocks[0, 0] = tau * px * dy
            blocks[0, 1] = -tau * (px * dx - dz)
            blocks[0, 2] = -tau * dy
            blocks[1, 0] = -tau * (dz - py * dy)
            blocks[1, 1] = -tau * py * dx
            blocks[1, 2] = tau * dx
            residuals[~valid] = MISS_PENALTY_M
        else:
            targets = np.column_stack([self.targets, np.full(n, self.height)])
            offset = targets - t
            points_camera = np.einsum("nji,nj->ni", R, offset)
            pixels, valid = self._project(points_camera, cameras)
            residuals = pixels - self.pixels
            residuals[~valid] = IMAGE_MISS_PENALTY_PX
            d_pixel = self._project_jacobian(points_camera, cameras)  # (N, 2, 3)
            # P_C = R^T (P - t): dP_C = R^T [P - t]x w - R^T dt
            RT = np.swapaxes(R, 1, 2)
            d_point_pose = np.concatenate([RT @ skew(offset), -RT], axis=2)  # (N, 3, 6)
            blocks = np.ascontiguousarray(np.moveaxis(d_pixel @ d_point_pose, 0, -1))
        blocks[..., ~valid] = 0.0
        return residuals, blocks, valid, pose_jac

    # -- statistics --------------------------------------------------------------
    def statistics(self, x: np.ndarray) -> dict[str, float]:
        """J, J/N, RMS and mean distance on the ground at x (the paper's numbers)."""
        errors = self.ground_errors(x)
        distances = np.linalg.norm(errors, axis=1)
        cost = float(np.sum(distances**2))
        n = len(distances)
        return {
            "J": cost,
            "J_per_detection": cost / n,
            "rms_m": float(np.sqrt(cost / n)),
            "mean_error_m": float(distances.mean()),
            "max_error_m": float(distances.max()),
        }

    def observability(self, x: np.ndarray | None = None) -> Observability:
        """Singular values of the column-normalised Jacobian (at x, default 0)."""
        x = np.zeros(len(self.offsets)) if x is None else np.asarray(x, float)
        jac = self.jacobian(x)
        norms = np.linalg.norm(jac, axis=0)
        scaled = jac / np.where(norms > 0, norms, 1.0)
        _, s, vt = np.linalg.svd(scaled, full_matrices=False)
        return Observability(s, norms, vt[-1])

    def check_observable(self, tolerance: float = 1e-6) -> Observability:
        """Raise :class:`ObservabilityError` when the data cannot constrain the offset set."""
        obs = self.observability()
        scale = obs.column_norms.max() if obs.column_norms.size else 0.0
        dead = [
            n
            for n, v in zip(self.offsets, obs.column_norms, strict=True)
            if v <= 1e-9 * max(scale, 1e-300)
        ]
        if dead:
            raise ObservabilityError(
                f"offset(s) {dead} do not change any residual of this data: no data constrains "
                "them; remove them from --offsets"
            )
        if obs.singular_values[-1] < tolerance * obs.singular_values[0]:
            involved = [
                n for n, v in zip(self.offsets, obs.null_direction, strict=True) if abs(v) > 0.2
            ]
            raise ObservabilityError(
                f"offsets {involved} cannot be told apart by this data (condition number "
                f"{obs.condition:.3g}); record more varied neck poses or drop one of them"
            )
        return obs


def _rays(normalized: np.ndarray) -> np.ndarray:
    """(N, 3) camera rays (x, y, 1) of (N, 2) normalized coordinates."""
    return np.column_stack([normalized, np.ones(len(normalized))])


def _models(cameras: list[CameraAt | None]) -> list[CameraModel | None]:
    """The model of each camera at x (None: none, or no camera there)."""
    return [None if c is None else c.model for c in cameras]


def _weighted_blocks(
    residuals: np.ndarray,
    blocks: np.ndarray,
    weights: np.ndarray | None,
    curvature: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The pose blocks C_n (2, 6, N) times w_n, and times H_n = w_n I + c_n r_n r_n^T."""
    weighted = blocks if weights is None else blocks * weights
    hessian = weighted
    if curvature is not None:
        projected = blocks[0] * residuals[:, 0] + blocks[1] * residuals[:, 1]  # (6, N)
        hessian = weighted.copy()
        for a in range(2):
            hessian[a] += (curvature * residuals[:, a]) * projected
    return weighted, hessian
