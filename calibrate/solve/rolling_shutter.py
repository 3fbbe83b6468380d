"""The rolling shutter: each image row exposed later than the one above it.

A camera with a rolling shutter reads its rows out one after the other over
its readout time ``r`` [s] (tens of ms for a webcam or the NAO's camera), so
the line time is ``r / height``. A detection at raw pixel row ``v`` of a frame
stamped ``stamp`` is exposed at

    stamp + time_offset + (r / height) * (v - (height - 1) / 2)

(:func:`row_delay`). The reference row is the image centre, ``(height - 1) / 2``:
the time offset is then the frame's mean exposure, which is what a time offset
estimated without the rolling shutter measures, so the two estimates agree.

With a joint stream (dataset v2 ``joints.csv``) every detection gets the camera
pose at its own time:

- :class:`RollingShutterPoseFunction`: the poses of a problem's candidate
  detections as a function of ``x' = (x (K,) [rad], time_offset [s], readout
  [s] per camera)`` (each of the two last estimated or held), with the exact
  derivative. Per frame the camera's poses when its first and its last row are
  exposed come from the joint stream (and the EKF track) at those times, through
  the offset pose function, with their exact time derivatives
  (:func:`calibrate.solve.latency.camera_rate`); a detection's pose lies between
  them where its row does (the geodesic in rotation, linear in translation:
  constant velocity over the readout, the usual rolling-shutter model).
- :class:`RollingShutterProblem` / :func:`rolling_shutter_problem`: a
  :class:`~calibrate.solve.points.CalibrationProblem` (same inliers) over ``x'``
  that the solvers and the uncertainty code take as they are, as
  :func:`calibrate.solve.latency.time_offset_problem` does for ``(x, time_offset)``.

The model's error against the exact pose at each row's time is second order in
the readout: on a constant-speed sweep it is nil, and it is largest where a sweep
reverses within the readout (tests/calibrate/solve/test_rolling_shutter.py
measures it on the simulator, which projects every detection from the exact pose
at its row's time: :mod:`calibrate.simulation.rolling_shutter`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from calibrate.exceptions import CalibrationError
from calibrate.session.binding import BoundDataset, HeldPoseFunction, hold
from calibrate.solve.latency import TIME_OFFSET, camera_rate
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from estimation.orientation import frames_orientation_table
from robot_description.kinematics import skew
from robot_description.model import CameraPoses, OffsetPoseFunction, quaternions_to_matrices

#: The name of a camera's readout time [s] in a problem's parameter vector (with several
#: cameras ``<camera>/readout_time``).
READOUT = "readout_time"
#: Below this rotation [rad] the SO(3) Jacobians use their series (exact to 1e-15).
_SMALL_ANGLE = 0.05


def row_delay(v: np.ndarray, height: int | np.ndarray, readout: float | np.ndarray) -> np.ndarray:
    """(N,) [s] how much later than the image centre's row the raw pixel rows ``v`` (N,)
    [px] are exposed by a camera ``height`` rows high reading out in ``readout`` [s]
    (scalars or (N,) each)."""
    height = np.asarray(height, dtype=float)
    return np.asarray(readout, dtype=float) / height * (np.asarray(v, float) - 0.5 * (height - 1.0))


def readout_names(camera_names: Sequence[str]) -> tuple[str, ...]:
    """The readout parameters of the cameras ``camera_names``: ``readout_time`` for one
    camera, ``<camera>/readout_time`` for each of several."""
    if len(camera_names) == 1:
        return (READOUT,)
    return tuple(f"{name}/{READOUT}" for name in camera_names)


@dataclass(frozen=True)
class Readout:
    """What a calibration decided about the camera's rolling shutter.

    ``value`` [s]: the readout time estimated with the offsets (at the run's time
    offset); ``standard_error`` [s] (inf: not determinable) from the (offsets, time
    offset, readout) design; ``added``: whether the model has it (the offsets then
    fitted with each detection at its own row's time, the readout held at ``value``;
    otherwise the global shutter, readout 0); ``reason``: why. ``estimated`` False:
    read back from calibration.yaml, not estimated again.
    """

    value: float
    standard_error: float
    added: bool
    reason: str
    estimated: bool = True

    @property
    def message(self) -> str:
        """The summary's line."""
        if self.added:
            return f"rolling shutter: readout time estimated with the offsets: {self.reason}"
        return f"rolling shutter: readout time not added ({self.reason})"

    def to_mapping(self) -> dict[str, Any]:
        """calibration.yaml's ``rolling_shutter``."""
        se = self.standard_error
        return {
            "readout_s": float(self.value),
            "readout_se_s": float(se) if math.isfinite(se) else None,
            "added": bool(self.added),
            "reason": self.reason,
        }

    @classmethod
    def from_mapping(cls, block: Any, where: str) -> Readout:
        """The record of calibration.yaml's ``rolling_shutter`` ``block`` (``where``
        names it in errors), marked as not estimated again."""
        if not isinstance(block, dict):
            raise CalibrationError(f"{where} must be a mapping")
        value, se = block.get("readout_s"), block.get("readout_se_s")
        numbers = [value] + ([] if se is None else [se])
        if any(isinstance(v, bool) or not isinstance(v, int | float) for v in numbers):
            raise CalibrationError(f"{where}: readout_s and readout_se_s must be numbers [s]")
        added = block.get("added")
        if not isinstance(added, bool):
            raise CalibrationError(f"{where}: added must be true or false")
        return cls(
            float(value), math.inf if se is None else float(se), added,
            str(block.get("reason", "")), estimated=False,
        )  # fmt: skip


# ------------------------------------------------------------------ SO(3)


def _left_jacobian(theta: np.ndarray) -> np.ndarray:
    """(n, 3, 3) left Jacobian of SO(3) at the rotation vectors ``theta`` (n, 3):
    ``exp(theta + d) = exp(J d) exp(theta)`` to first order in d."""
    a2 = np.einsum("ni,ni->n", theta, theta)
    a = np.sqrt(a2)
    small = a < _SMALL_ANGLE
    safe = np.where(small, 1.0, a)
    c1 = np.where(small, 0.5 - a2 / 24.0 + a2**2 / 720.0, (1.0 - np.cos(safe)) / safe**2)
    c2 = np.where(small, 1.0 / 6.0 - a2 / 120.0 + a2**2 / 5040.0, (safe - np.sin(safe)) / safe**3)
    K = skew(theta)
    return np.eye(3) + c1[:, None, None] * K + c2[:, None, None] * (K @ K)


def _left_jacobian_inverse(theta: np.ndarray) -> np.ndarray:
    """(n, 3, 3) inverse of :func:`_left_jacobian` at ``theta`` (n, 3) (|theta| < pi)."""
    a2 = np.einsum("ni,ni->n", theta, theta)
    a = np.sqrt(a2)
    small = a < _SMALL_ANGLE
    safe = np.where(small, 1.0, a)
    c = np.where(
        small,
        1.0 / 12.0 + a2 / 720.0 + a2**2 / 30240.0,
        1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)),
    )
    K = skew(theta)
    return np.eye(3) - 0.5 * K + c[:, None, None] * (K @ K)


# ------------------------------------------------------------------ the pose function


@dataclass(frozen=True)
class _Exposure:
    """The frames' camera poses when one of their rows is exposed, at ``times`` (F,) [s]:
    the offset pose function there, the joints, IMU orientations and the EKF's rate."""

    times: np.ndarray
    poses: OffsetPoseFunction | HeldPoseFunction
    joints: dict[str, np.ndarray]
    R_world_imu: np.ndarray
    imu_rate: np.ndarray | None


@dataclass(frozen=True)
class _Readout:
    """Each frame's first and last row exposed (``first``, ``last``) at a time offset and
    the cameras' readouts (the key)."""

    key: tuple[float, ...]
    first: _Exposure
    last: _Exposure


class RollingShutterPoseFunction:
    """Camera poses of a problem's candidate detections, each at its own row's time.

    ``x' = (x (K,) [rad], time_offset [s], readouts (C,) [s])``, the last two only
    where estimated (``estimate_time_offset``, ``estimate_readout``; else held at
    ``time_offset`` and ``readouts``). ``__call__`` and ``with_jacobian`` as
    :class:`~robot_description.model.OffsetPoseFunction`'s, with one pose per
    candidate detection (M) instead of one per frame: (M,) poses and an (M, K', 6)
    derivative (the time offset's and the readouts' columns per second).

    Args:
        bound: the dataset bound to its robot (a joint stream needed).
        frame_rows: (F',) the dataset frame rows the detections belong to.
        detection_frames: (M,) each candidate detection's frame, an index into
            ``frame_rows``.
        rows: (M,) each candidate's raw pixel row v [px].
        readout_cameras: (C,) the robot cameras (indices into
            ``robot.camera_names``) with a readout parameter, in parameter order.
        time_offset: [s] the start (or held value) of the time offset.
        readouts: (C,) [s] the starts (or held values) of the readouts ((1,) when
            ``shared``).
        shared: one readout for all the ``readout_cameras`` (cameras of one make).
    """

    def __init__(
        self,
        bound: BoundDataset,
        frame_rows: np.ndarray,
        detection_frames: np.ndarray,
        rows: np.ndarray,
        readout_cameras: Sequence[int],
        *,
        time_offset: float,
        readouts: Sequence[float],
        estimate_time_offset: bool = True,
        estimate_readout: bool = True,
        shared: bool = False,
    ) -> None:
        stream = bound.dataset.joint_stream
        if stream is None:
            raise CalibrationError(
                "the rolling shutter needs a joint stream (dataset v2 joints.csv); this "
                "dataset has none"
            )
        self.bound, self.stream = bound, stream
        self.frame_rows = np.asarray(frame_rows, dtype=int)
        self.detection_frames = np.asarray(detection_frames, dtype=int)
        self.readout_cameras = tuple(int(c) for c in readout_cameras)
        self.shared = shared
        n_readouts = min(1, len(self.readout_cameras)) if shared else len(self.readout_cameras)
        self.estimate_time_offset, self.estimate_readout = estimate_time_offset, estimate_readout
        self.time_offset, self.readouts = float(time_offset), np.asarray(readouts, dtype=float)
        if self.readouts.shape != (n_readouts,):
            raise CalibrationError(
                f"expected {n_readouts} readout time(s), got {self.readouts.tolist()}"
            )
        self.n_offsets = (
            len(bound.offsets)
            + int(estimate_time_offset)
            + (n_readouts if estimate_readout else 0)
        )
        self.n_frames = len(rows)
        frame_cameras = bound.camera_index[self.frame_rows]
        #: (F',) index into the readouts of each frame's camera (-1: no readout parameter)
        self._frame_slot = np.full(len(self.frame_rows), -1)
        for slot, camera in enumerate(self.readout_cameras):
            self._frame_slot[frame_cameras == camera] = 0 if shared else slot
        models = bound.camera_models
        heights = np.array([models[c].height if models[c] else 1 for c in frame_cameras], float)
        #: (F',) the frames' first and last row's delay per second of readout
        self._first_per_readout = row_delay(np.zeros(len(heights)), heights, 1.0)
        self._last_per_readout = row_delay(heights - 1.0, heights, 1.0)
        #: (M,) where each detection's row lies between its frame's first (0) and last (1)
        span = np.maximum(heights - 1.0, 1.0)[self.detection_frames]
        self.weights = np.asarray(rows, dtype=float) / span
        self._state: _Readout | None = None

    # -- parameters ------------------------------------------------------------------
    def _split(self, x: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_offsets,) or not np.all(np.isfinite(x)):
            raise CalibrationError(
                f"expected {self.n_offsets} finite values (offsets, then the time offset and "
                f"readout times [s] estimated), got {x.tolist()}"
            )
        k = len(self.bound.offsets)
        time_offset = float(x[k]) if self.estimate_time_offset else self.time_offset
        k += int(self.estimate_time_offset)
        readouts = x[k:] if self.estimate_readout else self.readouts
        return x[: len(self.bound.offsets)], time_offset, np.asarray(readouts, dtype=float)

    def _frame_readouts(self, readouts: np.ndarray) -> np.ndarray:
        """(F',) each frame's readout time [s] (0 for a camera without a parameter)."""
        return np.where(self._frame_slot >= 0, readouts[np.maximum(self._frame_slot, 0)], 0.0)

    # -- the frames' first and last rows ---------------------------------------------
    def _at(self, time_offset: float, readouts: np.ndarray) -> _Readout:
        key = (time_offset, *readouts.tolist())
        if self._state is None or self._state.key != key:
            stamps = self.bound.dataset.frames.stamps[self.frame_rows] + time_offset
            per_frame = self._frame_readouts(readouts)
            first = self._exposure(stamps + per_frame * self._first_per_readout)
            last = self._exposure(stamps + per_frame * self._last_per_readout)
            self._state = _Readout(key, first, last)
        return self._state

    def _exposure(self, times: np.ndarray) -> _Exposure:
        """The frames' poses at ``times`` (F',) [s]: the stream's joints there (joints only
        in frames.csv as recorded), the IMU orientation (the EKF track there, or frames.csv's)."""
        bound, rows = self.bound, self.frame_rows
        dataset, robot = bound.dataset, bound.robot
        joints = {k: v[rows] for k, v in dataset.frames.joints.items()}
        joints.update(self.stream.trajectory.at(times))
        joints = {k: v for k, v in joints.items() if k in robot.joint_names}
        imu_rate = None
        if dataset.orientation == "imu":
            if bound.track is None:
                raise CalibrationError("orientation: imu needs the bound dataset's EKF track")
            quaternions = frames_orientation_table(
                bound.track, dataset.frames.frame_ids[rows], times
            )
            imu_rate = bound.track.angular_velocity(times)
        else:  # one orientation per image, whichever row (docs/dataset-format.md)
            quaternions = dataset.frames.imu_quaternions[rows]
        placement = dataset.placement
        cameras = None if bound.frame_cameras is None else bound.frame_cameras[rows]
        poses = hold(
            robot.pose_function(
                joints, quaternions, (placement.x, placement.y, placement.yaw), cameras
            ),
            robot,
            bound.held,
        )
        R_world_imu = quaternions_to_matrices(quaternions, len(rows))
        return _Exposure(times, poses, joints, R_world_imu, imu_rate)

    def _rate(self, exposure: _Exposure, x: np.ndarray) -> np.ndarray:
        """(F', 6) the poses' rate of change at ``exposure`` per second along the stream."""
        bound, rows = self.bound, self.frame_rows
        poses = exposure.poses
        full = poses.full(x) if isinstance(poses, HeldPoseFunction) else x
        velocity = self.stream.trajectory.velocity(exposure.times)
        rates = {k: v for k, v in velocity.items() if k in bound.robot.joint_names}
        placement = bound.dataset.placement
        cameras = None if bound.frame_cameras is None else bound.frame_cameras[rows]
        rate = camera_rate(
            bound.robot, (placement.x, placement.y, placement.yaw), cameras, exposure.joints,
            exposure.R_world_imu, full, rates, exposure.imu_rate,
        )  # fmt: skip
        return rate[:, 0]

    # -- the detections ---------------------------------------------------------------
    def _between(
        self, first: CameraPoses, last: CameraPoses
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each detection's pose between its frame's ``first`` and ``last`` row's: R (M, 3, 3),
        t (M, 3), the turn ``theta`` (M, 3) [rad] from first to last, and R_last R_first^T."""
        f, w = self.detection_frames, self.weights
        R0, R1 = first.R_world_camera[f], last.R_world_camera[f]
        turn = R1 @ np.swapaxes(R0, -1, -2)
        theta = Rotation.from_matrix(turn).as_rotvec()
        R = Rotation.from_rotvec(w[:, None] * theta).as_matrix() @ R0
        t0, t1 = first.t_world_camera[f], last.t_world_camera[f]
        return R, t0 + w[:, None] * (t1 - t0), theta, turn

    def __call__(self, x: np.ndarray) -> CameraPoses:
        """(M,) poses at ``x'``."""
        offsets, time_offset, readouts = self._split(x)
        state = self._at(time_offset, readouts)
        R, t, _, _ = self._between(state.first.poses(offsets), state.last.poses(offsets))
        return CameraPoses(R, t)

    def with_jacobian(self, x: np.ndarray) -> tuple[CameraPoses, np.ndarray]:
        """(M,) poses at ``x'`` and their (M, K', 6) derivative ``[phi, dt]`` (world)."""
        offsets, time_offset, readouts = self._split(x)
        state = self._at(time_offset, readouts)
        first, jac_first = state.first.poses.with_jacobian(offsets)
        last, jac_last = state.last.poses.with_jacobian(offsets)
        columns_first, columns_last = [jac_first], [jac_last]
        if self.estimate_time_offset or self.estimate_readout:
            rate_first = self._rate(state.first, offsets)
            rate_last = self._rate(state.last, offsets)
            if self.estimate_time_offset:
                columns_first.append(rate_first[:, None])
                columns_last.append(rate_last[:, None])
            if self.estimate_readout:
                # the first row is exposed readout * first_per_readout from the centre's
                for slot in range(len(self.readouts)):
                    mine = (self._frame_slot == slot)[:, None]
                    columns_first.append(
                        (np.where(mine, self._first_per_readout[:, None], 0.0) * rate_first)[
                            :, None
                        ]
                    )
                    columns_last.append(
                        (np.where(mine, self._last_per_readout[:, None], 0.0) * rate_last)[:, None]
                    )
        d_first = np.concatenate(columns_first, axis=1)[self.detection_frames]  # (M, K', 6)
        d_last = np.concatenate(columns_last, axis=1)[self.detection_frames]
        R, t, theta, turn = self._between(first, last)
        w = self.weights
        # R = exp(w theta) R0, theta = log(R1 R0^T): left perturbations phi0, phi1 of R0, R1
        # move theta by Jl(theta)^-1 (phi1 - R1 R0^T phi0), and R by
        # phi = exp(w theta) phi0 + w Jl(w theta) d theta
        A = w[:, None, None] * _left_jacobian(w[:, None] * theta) @ _left_jacobian_inverse(theta)
        B = Rotation.from_rotvec(w[:, None] * theta).as_matrix() - A @ turn
        phi = d_first[..., :3] @ np.swapaxes(B, 1, 2) + d_last[..., :3] @ np.swapaxes(A, 1, 2)
        shift = (1.0 - w)[:, None, None] * d_first[..., 3:] + w[:, None, None] * d_last[..., 3:]
        return CameraPoses(R, t), np.concatenate([phi, shift], axis=-1)


# ------------------------------------------------------------------ the problem


class RollingShutterProblem(CalibrationProblem):
    """A :class:`~calibrate.solve.points.CalibrationProblem` whose detections are each seen
    from the camera pose at its own row's time (:class:`RollingShutterPoseFunction`).

    Its frames are the point problem's (``pose_index`` and ``state`` stay the frames'
    rows, so the robust objective's one-detection-per-marker-per-frame groups and the
    standard errors' clusters are the same); only the poses are per detection. Built
    by :func:`rolling_shutter_problem`.
    """

    #: the extra parameters after the offsets (time offset and/or readouts), in order
    extra: tuple[str, ...] = ()

    @classmethod
    def of(cls, problem: CalibrationProblem) -> RollingShutterProblem:
        made = cls.__new__(cls)
        made.__dict__.update(problem.__dict__)
        return made

    @property
    def shutter(self) -> RollingShutterPoseFunction:
        """The pose function of the candidates."""
        poses = self.bound.poses
        assert isinstance(poses, RollingShutterPoseFunction)
        return poses

    def _detections_as_frames(self) -> CalibrationProblem:
        """This problem seen as a point problem whose every candidate detection is a frame
        of its own (its pose the pose function's row), for the pose-dependent steps."""
        view = CalibrationProblem.__new__(CalibrationProblem)
        view.__dict__.update(self.__dict__)
        view.pose_index_all = np.arange(len(self.rays_all))
        view.pose_index = self.inlier_index
        view._segment_starts = np.arange(len(self.inlier_index))
        view._segment_frames = self.inlier_index
        return view

    def _select(self, outlier_x: np.ndarray | Sequence[float]) -> None:
        view = self._detections_as_frames()
        CalibrationProblem._select(view, outlier_x)
        self.outlier_x, self.points_at_outlier_x = view.outlier_x, view.points_at_outlier_x
        self.no_ground, self.outliers = view.no_ground, view.outliers
        self._use(self.outliers.keep)

    def ground_points(
        self, x: np.ndarray, inliers_only: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        return self._detections_as_frames().ground_points(x, inliers_only)

    def _image_errors(self, x: np.ndarray) -> np.ndarray:
        return self._detections_as_frames()._image_errors(x)

    def _blocks(self, x: np.ndarray):  # noqa: ANN202
        return self._detections_as_frames()._blocks(x)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return self._detections_as_frames().jacobian(x)

    def normal_equations(
        self,
        x: np.ndarray,
        weights: np.ndarray | None = None,
        curvature: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._detections_as_frames().normal_equations(x, weights, curvature)

    def _keep_frames(self, rows: np.ndarray, keep: np.ndarray) -> None:
        shutter = self.shutter
        whole = dataclasses.replace(self.bound, poses=shutter.bound.poses)
        self.bound = whole
        super()._keep_frames(rows, keep)
        self.bound = dataclasses.replace(
            self.bound,
            poses=RollingShutterPoseFunction(
                shutter.bound, rows, self.pose_index_all, self.pixels_all[:, 1],
                shutter.readout_cameras, time_offset=shutter.time_offset,
                readouts=shutter.readouts, estimate_time_offset=shutter.estimate_time_offset,
                estimate_readout=shutter.estimate_readout, shared=shutter.shared,
            ),
        )  # fmt: skip

    def with_time_offset(self) -> RollingShutterProblem:
        """The same problem (same inliers) over ``(x, time_offset)``: the time offset
        estimated as well (the readouts held), as
        :func:`calibrate.solve.latency.time_offset_problem` gives for a point problem."""
        shutter = self.shutter
        if self.extra:
            raise CalibrationError(
                f"with_time_offset: {list(self.extra)} are estimated already; hold them first"
            )
        view = copy.copy(self)
        view.bound = dataclasses.replace(
            self.bound,
            poses=RollingShutterPoseFunction(
                shutter.bound, shutter.frame_rows, shutter.detection_frames,
                self.pixels_all[:, 1], shutter.readout_cameras, time_offset=shutter.time_offset,
                readouts=shutter.readouts, estimate_time_offset=True, estimate_readout=False,
                shared=shutter.shared,
            ),
        )  # fmt: skip
        view.extra = (TIME_OFFSET,)
        view.offsets = (*self.offsets, TIME_OFFSET)
        view.outlier_x = np.r_[self.outlier_x, shutter.time_offset]
        return view

    def rebuilt(
        self, bound: BoundDataset, *, rule: OutlierRule | None = None
    ) -> CalibrationProblem:
        """The same kind of problem on ``bound`` (another bound dataset of the same robot,
        whose poses are this problem's per detection): the point problem built there,
        its detections seen through the same rolling shutter (same parameters)."""
        shutter = self.shutter
        frames = dataclasses.replace(bound, poses=shutter.bound.poses)
        base = CalibrationProblem.build(
            frames, rule=self.rule if rule is None else rule, residual=self.residual_kind,
            height=self.height,
        )  # fmt: skip
        readout: float | dict[str, float] = float(shutter.readouts[0])
        if not shutter.shared:
            names = [self.camera_names[c] for c in shutter.readout_cameras]
            readout = dict(zip(names, shutter.readouts.tolist(), strict=True))
        return rolling_shutter_problem(
            base, readout, time_offset=shutter.time_offset,
            estimate_time_offset=shutter.estimate_time_offset,
            estimate_readout=shutter.estimate_readout, shared=shutter.shared,
        )  # fmt: skip

    def holding(self, held: Mapping[str, float]) -> CalibrationProblem:
        """The same problem (same inliers) with the offsets ``held`` (name -> [rad]) held
        as well; the time offset and readouts stay as they are (estimated or held)."""
        shutter = self.shutter
        unknown = sorted(set(held) - set(self.bound.offsets))
        if unknown:
            raise CalibrationError(
                f"holding: {unknown} are not offsets of this problem (the time offset and "
                "the readout are held with rolling_shutter_problem)"
            )
        inner = shutter.bound
        merged = {**(inner.held or {}), **{k: float(v) for k, v in held.items()}}
        base = inner.poses.poses if isinstance(inner.poses, HeldPoseFunction) else inner.poses
        inner = dataclasses.replace(inner, poses=hold(base, inner.robot, merged), held=merged)
        poses = RollingShutterPoseFunction(
            inner, shutter.frame_rows, shutter.detection_frames, self.pixels_all[:, 1],
            shutter.readout_cameras, time_offset=shutter.time_offset, readouts=shutter.readouts,
            estimate_time_offset=shutter.estimate_time_offset,
            estimate_readout=shutter.estimate_readout, shared=shutter.shared,
        )  # fmt: skip
        view = copy.copy(self)
        view.bound = dataclasses.replace(self.bound, poses=poses, held=merged)  # type: ignore[arg-type]
        keep = [i for i, n in enumerate(self.offsets) if n not in merged]
        view.offsets = (*view.bound.offsets, *self.extra)
        view.outlier_x = self.outlier_x[keep]
        return view


def rolling_shutter_problem(
    problem: CalibrationProblem,
    readout: float | Mapping[str, float] = 0.0,
    *,
    time_offset: float | None = None,
    estimate_time_offset: bool = True,
    estimate_readout: bool = True,
    shared: bool = False,
) -> RollingShutterProblem:
    """``problem`` (its inliers, residual kind, rule) with every detection seen from the
    camera pose at its own row's time, over ``x' = (x, time_offset, readouts)``.

    ``readout`` [s]: the readouts' start (or held value), one for every camera or per
    camera name; ``time_offset`` [s]: the time offset's (default where ``problem`` is
    bound, ``bound.time_offset``). ``estimate_time_offset`` / ``estimate_readout``
    False hold them: with both False the problem is over x alone (the offsets at a
    known time offset and readout). The estimated ones are appended to ``offsets``
    (:data:`~calibrate.solve.latency.TIME_OFFSET`, then :func:`readout_names` of the
    cameras with detections; with ``shared`` one :data:`READOUT` for all of them) and
    to ``outlier_x``. The dataset needs a joint stream.
    ``problem`` must be a whole problem (not a frame subset) whose poses are the
    bound offset pose function.
    """
    bound = problem.bound
    if isinstance(bound.poses, RollingShutterPoseFunction) or len(bound.quaternions) != len(
        bound.dataset.frames
    ):
        raise CalibrationError(
            "rolling_shutter_problem: give the whole point problem (not a frame subset, "
            "nor one with the rolling shutter already)"
        )
    cameras = problem.cameras_present()
    names = [problem.camera_names[c] for c in cameras]
    if isinstance(readout, Mapping):
        if shared:
            raise CalibrationError("rolling_shutter_problem: a shared readout is one number")
        missing = [n for n in names if n not in readout]
        if missing:
            raise CalibrationError(f"rolling_shutter_problem: no readout time for {missing}")
        starts = [float(readout[n]) for n in names]
    else:
        starts = [float(readout)] * (1 if shared else len(cameras))
    start_time = bound.time_offset if time_offset is None else float(time_offset)
    poses = RollingShutterPoseFunction(
        bound, np.arange(len(bound.dataset.frames)), problem.pose_index_all,
        problem.pixels_all[:, 1], cameras, time_offset=start_time, readouts=starts,
        estimate_time_offset=estimate_time_offset, estimate_readout=estimate_readout,
        shared=shared,
    )  # fmt: skip
    extended = RollingShutterProblem.of(copy.copy(problem))
    extended.bound = dataclasses.replace(bound, poses=poses)  # type: ignore[arg-type]
    extra = ((TIME_OFFSET,) if estimate_time_offset else ()) + (
        ((READOUT,) if shared else readout_names(names)) if estimate_readout else ()
    )
    extended.extra = extra
    extended.offsets = (*problem.offsets, *extra)
    extended.outlier_x = np.r_[
        problem.outlier_x,
        [start_time] if estimate_time_offset else [],
        starts if estimate_readout else [],
    ]
    return extended


def held_readout_problem(
    bound: BoundDataset,
    readout: float,
    *,
    residual: str,
    outlier_x: np.ndarray,
    rule: OutlierRule,
) -> RollingShutterProblem:
    """The point problem of ``bound`` (a whole dataset, bound at its time offset) with
    every detection at its own row's time, the readout held at ``readout`` [s] (one for
    every camera) and ``rule`` applied at ``outlier_x`` on those residuals."""
    base = CalibrationProblem.build(
        bound, rule=OutlierRule(passes=0), residual=residual, outlier_x=outlier_x
    )
    held = rolling_shutter_problem(
        base, readout, estimate_time_offset=False, estimate_readout=False, shared=True
    )
    return held.with_outliers_at(outlier_x, rule)
