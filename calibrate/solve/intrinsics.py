"""Camera intrinsics as parameters of a calibration: names, units, the cameras at x.

A parameter is named ``<camera>/<kind>``, kind one of :data:`INTRINSIC_PARAMETERS`
(fx, fy, cx, cy, k1, k2); the camera is one of the robot's (``robot.camera_names``),
``camera`` for a robot with one camera (the key of a one-camera dataset's intrinsics).

Units of x, chosen so that every parameter is near the offsets' radian scale (the
solvers' step limit of 30 deg and their wrap at +-180 deg stay harmless; a
parameter's x is an angle-like small number):

- fx, fy: the relative change, ``fx = fx0 (1 + x)`` (x = 0.015: +1.5 %);
- cx, cy: the shift over the focal length, ``cx = cx0 + fx0 x``, ``cy = cy0 + fy0 x``
  (about the angle the principal point moves by [rad]);
- k1, k2: the absolute change, ``k1 = k1_0 + x``.

``fx0`` etc. are the dataset's (nominal) intrinsics. Every SI value is linear in x,
so a standard error converts with :attr:`IntrinsicParameters.scales`. Held parameters
(:meth:`IntrinsicParameters.holding`) keep their value in x units and leave the free
parameter vector.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from calibrate.exceptions import CalibrationError
from ipm.camera import CameraModel
from ipm.distortion import (
    INTRINSICS,
    DistortionKernel,
    distortion_kernel,
    pixel_jacobian,
)
from ipm.undistortion import Undistorter, undistortion_jacobian

#: The kinds of intrinsic parameter, in the order of every per-camera array.
INTRINSIC_PARAMETERS = INTRINSICS
#: The camera of a robot with one camera, in parameter names.
SINGLE_CAMERA_LABEL = "camera"


def intrinsic_name(camera: str, kind: str) -> str:
    """The parameter name ``<camera>/<kind>``."""
    return f"{camera}/{kind}"


def camera_labels(robot_cameras: Sequence[str]) -> tuple[str, ...]:
    """The cameras' names in intrinsic parameter names (index as ``robot_cameras``):
    ``camera`` for a robot with one camera, else the robot's camera names."""
    if len(robot_cameras) == 1:
        return (SINGLE_CAMERA_LABEL,)
    return tuple(robot_cameras)


@dataclass(frozen=True, eq=False)
class CameraAt:
    """One camera at some x: its model, kernel and SI intrinsics, or ``model`` None
    where x gives no camera (a focal length <= 0: its detections miss)."""

    model: CameraModel | None
    kernel: DistortionKernel | None
    #: (6,) fx, fy, cx, cy [px], k1, k2 (the order of INTRINSIC_PARAMETERS)
    values: np.ndarray
    #: whether x moves this camera from the dataset's intrinsics
    changed: bool


@dataclass(frozen=True, eq=False)
class IntrinsicParameters:
    """Which intrinsics of which cameras a problem estimates (``names``, in x order) or
    holds (``held``, name -> value in x units), and the dataset's intrinsics they
    start from (``nominal``, index as the robot's cameras; None: a camera the dataset
    does not have)."""

    names: tuple[str, ...]
    labels: tuple[str, ...]
    nominal: tuple[CameraModel | None, ...]
    held: Mapping[str, float] = field(default_factory=dict)
    #: (C, 6) column in x of each camera's parameter, -1 where not free
    columns: np.ndarray = field(init=False, repr=False)
    #: (C, 6) value in x units of each held parameter (0 elsewhere)
    fixed: np.ndarray = field(init=False, repr=False)
    #: (C, 6) True where a parameter is free or held
    named: np.ndarray = field(init=False, repr=False)
    #: the distortion kernel of each nominal camera (None: no camera)
    kernels: tuple[DistortionKernel | None, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        columns = np.full((len(self.labels), len(INTRINSIC_PARAMETERS)), -1)
        fixed = np.zeros(columns.shape)
        for j, name in enumerate(self.names):
            columns[self._where(name)] = j
        for name, value in self.held.items():
            fixed[self._where(name)] = float(value)
        object.__setattr__(self, "columns", columns)
        object.__setattr__(self, "fixed", fixed)
        object.__setattr__(self, "named", (columns >= 0) | self._held_mask())
        kernels = tuple(
            None if m is None else distortion_kernel(m.distortion_model, m.distortion)
            for m in self.nominal
        )
        object.__setattr__(self, "kernels", kernels)

    # -- building ------------------------------------------------------------------
    @classmethod
    def of(
        cls,
        names: Sequence[str],
        robot_cameras: Sequence[str],
        models: Sequence[CameraModel | None],
    ) -> IntrinsicParameters:
        """The parameters ``names`` of the cameras ``robot_cameras`` whose dataset
        intrinsics are ``models``; raises CalibrationError on a bad name."""
        labels = camera_labels(robot_cameras)
        parameters = cls((), labels, tuple(models))
        return parameters.extended(names)

    def extended(self, names: Sequence[str]) -> IntrinsicParameters:
        """These parameters and ``names`` after them (none may be here already)."""
        names = tuple(names)
        for name in names:
            self._where(name)
            if name in self.names or name in self.held or names.count(name) > 1:
                raise CalibrationError(f"intrinsic parameter '{name}' is named twice")
        return IntrinsicParameters((*self.names, *names), self.labels, self.nominal, self.held)

    def holding(self, values: Mapping[str, float]) -> IntrinsicParameters:
        """These parameters with ``values`` (name -> x units) held, no longer free."""
        held = {**self.held, **{k: float(v) for k, v in values.items()}}
        free = tuple(n for n in self.names if n not in held)
        return IntrinsicParameters(free, self.labels, self.nominal, held)

    def on(self, models: Sequence[CameraModel | None]) -> IntrinsicParameters:
        """The same parameters starting from other dataset intrinsics ``models``."""
        return IntrinsicParameters(self.names, self.labels, tuple(models), self.held)

    def _where(self, name: str) -> tuple[int, int]:
        """(camera index, kind index) of a parameter name; raises on a bad one."""
        camera, _, kind = name.rpartition("/")
        valid = ", ".join(f"{c}/<{'|'.join(INTRINSIC_PARAMETERS)}>" for c in self.labels)
        if camera not in self.labels or kind not in INTRINSIC_PARAMETERS:
            raise CalibrationError(
                f"intrinsic parameter '{name}': expected <camera>/<kind> ({valid})"
            )
        c = self.labels.index(camera)
        if self.nominal[c] is None:
            raise CalibrationError(
                f"intrinsic parameter '{name}': the dataset has no camera '{camera}'"
            )
        return c, INTRINSIC_PARAMETERS.index(kind)

    # -- units -----------------------------------------------------------------------
    @property
    def cameras(self) -> list[int]:
        """Indices of the cameras with a free or held parameter."""
        return [int(c) for c in np.flatnonzero(self.named.any(axis=1))]

    def _held_mask(self) -> np.ndarray:
        mask = np.zeros(self.columns.shape, dtype=bool)
        for name in self.held:
            mask[self._where(name)] = True
        return mask

    def _base(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        """Camera c's nominal (6,) SI intrinsics and SI units per unit of x (6,)."""
        model = self.nominal[c]
        k = model.distortion
        k1, k2 = (float(k[0]), float(k[1])) if k.size >= 2 else (0.0, 0.0)
        base = np.array([model.fx, model.fy, model.cx, model.cy, k1, k2])
        return base, np.array([model.fx, model.fy, model.fx, model.fy, 1.0, 1.0])

    @property
    def scales(self) -> np.ndarray:
        """(Ki,) the SI units (px, or 1 for k1, k2) of one unit of each free parameter's x:
        a standard error in SI is this times the one in x."""
        out = np.empty(len(self.names))
        for j, name in enumerate(self.names):
            c, kind = self._where(name)
            out[j] = self._base(c)[1][kind]
        return out

    def _camera_x(self, x: np.ndarray, c: int) -> np.ndarray:
        """(6,) camera c's parameters in x units: held, free from ``x`` (Ki,), else 0."""
        values = self.fixed[c].copy()
        free = self.columns[c] >= 0
        values[free] = x[self.columns[c][free]]
        return values

    def values(self, x: np.ndarray) -> dict[str, float]:
        """Every free and held parameter's SI value at ``x`` (Ki,): name -> px (fx, fy,
        cx, cy) or unitless (k1, k2)."""
        x = self._checked(x)
        out = {}
        for name in (*self.names, *self.held):
            c, kind = self._where(name)
            base, unit = self._base(c)
            out[name] = float(base[kind] + unit[kind] * self._camera_x(x, c)[kind])
        return out

    def _checked(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (len(self.names),):
            raise CalibrationError(
                f"expected {len(self.names)} intrinsic parameter values for "
                f"{list(self.names)}, got {x.tolist()}"
            )
        return x

    # -- the cameras at x ------------------------------------------------------------
    def at(self, x: np.ndarray) -> list[CameraAt | None]:
        """Every camera at ``x`` (Ki,) (None: a camera the dataset does not have). A
        camera whose parameters are all 0 is the dataset's own model, unchanged."""
        x = self._checked(x)
        return [self._camera_at(x, c) for c in range(len(self.labels))]

    def _camera_at(self, x: np.ndarray, c: int) -> CameraAt | None:
        model = self.nominal[c]
        if model is None:
            return None
        base, unit = self._base(c)
        shift = self._camera_x(x, c)
        values = base + unit * shift
        if not np.any(shift):
            return CameraAt(model, self.kernels[c], base, False)
        fx, fy, cx, cy, k1, k2 = values
        if not (fx > 0.0 and fy > 0.0 and np.all(np.isfinite(values))):
            return CameraAt(None, None, values, True)
        distortion = np.array(model.distortion, dtype=float)
        if distortion.size == 0:  # plumb_bob without coefficients: k1, k2 of five
            distortion = np.zeros(5)
        distortion[0], distortion[1] = k1, k2
        refined = CameraModel(
            model.width,
            model.height,
            np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]),
            model.distortion_model,
            distortion,
        )
        kernel = self.kernels[c]
        if np.any(shift[4:]):  # the distortion's valid domain moves with k1, k2
            kernel = distortion_kernel(refined.distortion_model, refined.distortion)
        return CameraAt(refined, kernel, values, True)

    def models(self, x: np.ndarray) -> dict[str, CameraModel]:
        """The refined model of each camera with a free or held parameter at ``x``
        (Ki,): label -> CameraModel; raises where x gives no camera."""
        out = {}
        for c, camera in enumerate(self.at(x)):
            if camera is None or c not in self.cameras:
                continue
            if camera.model is None:
                raise CalibrationError(
                    f"camera '{self.labels[c]}': the intrinsics at x are no camera "
                    f"(fx, fy = {camera.values[0]:.6g}, {camera.values[1]:.6g} px)"
                )
            out[self.labels[c]] = camera.model
        return out

    # -- rays and derivatives ----------------------------------------------------------
    def normalized(
        self,
        cameras: Sequence[CameraAt | None],
        pixels: np.ndarray,
        camera_index: np.ndarray,
        start: np.ndarray,
    ) -> np.ndarray:
        """(N, 2) normalized coordinates of the rays of (N, 2) ``pixels`` through the
        ``cameras`` (:meth:`at`), each pixel with its camera ``camera_index`` (N,):
        Newton to convergence from ``start`` (N, 2) (the rays at the nominal
        intrinsics), which unchanged cameras keep. NaN where no ray (or no camera)."""
        out = start.copy()
        for c in np.unique(camera_index):
            camera = cameras[int(c)]
            if camera is None or not camera.changed:
                continue
            rows = camera_index == c
            if camera.model is None:
                out[rows] = np.nan
                continue
            fx, fy, cx, cy = camera.values[:4]
            model = camera.model
            undistorter = Undistorter(camera.kernel, model.width, model.height, fx, fy, cx, cy)
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                x, y = undistorter.solve_full(
                    (pixels[rows, 0] - cx) / fx,
                    (pixels[rows, 1] - cy) / fy,
                    start[rows, 0],
                    start[rows, 1],
                    polish=True,
                )
            out[rows, 0], out[rows, 1] = x, y
        return out

    def ray_jacobian(
        self,
        cameras: Sequence[CameraAt | None],
        normalized: np.ndarray,
        camera_index: np.ndarray,
    ) -> np.ndarray:
        """(N, 2, Ki) d(x, y) / d x_intrinsics of the rays' normalized coordinates
        (N, 2) (:meth:`normalized`) of fixed pixels, per unit of each free parameter."""
        return self._per_camera(cameras, normalized, camera_index, undistortion_jacobian)

    def pixel_jacobian(
        self,
        cameras: Sequence[CameraAt | None],
        normalized: np.ndarray,
        camera_index: np.ndarray,
    ) -> np.ndarray:
        """(N, 2, Ki) d pixel / d x_intrinsics [px] of the projections of points with
        normalized coordinates (N, 2), per unit of each free parameter."""
        return self._per_camera(cameras, normalized, camera_index, pixel_jacobian)

    def _per_camera(
        self,
        cameras: Sequence[CameraAt | None],
        normalized: np.ndarray,
        camera_index: np.ndarray,
        jacobian: Callable[..., np.ndarray],
    ) -> np.ndarray:
        """(N, 2, Ki) ``jacobian(kernel, fx, fy, x, y)`` (n, 2, 6) of each camera's rows,
        in the free parameters' columns and x units (0 elsewhere)."""
        out = np.zeros((len(normalized), 2, len(self.names)))
        for c in np.unique(camera_index):
            camera, columns = cameras[int(c)], self.columns[int(c)]
            free = np.flatnonzero(columns >= 0)
            if camera is None or camera.model is None or not free.size:
                continue
            rows = camera_index == c
            _, unit = self._base(int(c))
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                per_si = jacobian(
                    camera.kernel,
                    camera.values[0],
                    camera.values[1],
                    normalized[rows, 0],
                    normalized[rows, 1],
                )
            block = np.zeros((int(rows.sum()), 2, len(self.names)))
            block[:, :, columns[free]] = per_si[:, :, free] * unit[free]
            out[rows] = block
        return out
