"""A calibration's result record, and calibration.yaml: written and read in one place.

- :class:`CalibrationRun`: the immutable record of a point target's calibration
  (:class:`~calibrate.solve.fit.PointFit` plus its assessments, computed by
  :mod:`calibrate.pipeline` before anything is written); it owns no work.
- :func:`write_results`: calibration.yaml, calibrated.urdf and the camera_info file
  of each refined camera (:class:`RefinedCamera`) of any target's record
  (:class:`CalibrationRecord`).
- :func:`read_calibration`: what every calibration.yaml says (robot, time, offsets,
  standard errors and their covariance) for ``ipmcal compare``;
  :func:`rebuild_run`: a point target's run rebuilt from its calibration.yaml and
  dataset for ``ipmcal report``, with the refined intrinsics the calibration wrote
  (:func:`dataset_with_intrinsics`, also for ``ipmcal ipm``).
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import yaml

from calibrate.assess.cameras import CameraResult
from calibrate.assess.residual_agreement import ResidualCheck
from calibrate.assess.selfcheck import SelfCheck
from calibrate.assess.uncertainty import covariance_deg2, untrimmed
from calibrate.exceptions import CalibrationError, ImplausibleResultError
from calibrate.session.binding import BoundDataset, bind
from calibrate.session.reader import load_dataset
from calibrate.solve.candidates import ModelChoice, model_choice_from_mapping
from calibrate.solve.fit import ESTIMATORS, PointFit
from calibrate.solve.latency import TimeOffset, shown_sweeps
from calibrate.solve.outliers import OutlierRule
from calibrate.solve.points import CalibrationProblem
from calibrate.solve.rolling_shutter import Readout, rolling_shutter_problem
from calibrate.solve.solvers import LOSSES, SolverResult, robust_sum
from ipm.camera import CameraModel
from ipm.camera_files import write_camera_info
from ipm.refined_intrinsics import (
    CAMERA_INFO_FILE,
    CAMERA_INFO_PATTERN,
    INTRINSICS_KEY,
    camera_info_files,
    intrinsics_from_mapping,
    intrinsics_mapping,
    refined_camera,
)
from robot_description.config import config_from_mapping
from robot_description.export import export_calibrated_urdf
from robot_description.model import RobotModel
from robot_description.offsets import (
    file_unit,
    from_file_unit,
    is_length,
    offsets_from_mapping,
    offsets_mapping,
    split_by_unit,
)
from robot_description.plumbing.files import atomic_write_text, output_error
from robot_description.plumbing.safe_yaml import read_yaml
from robot_description.plumbing.values import yaml_number

if TYPE_CHECKING:
    from calibrate.session.dataset import Dataset

log = logging.getLogger(__name__)

#: Offsets beyond this [deg] are implausible: no calibrated URDF unless accepted.
DEFAULT_PLAUSIBILITY_DEG = 15.0
#: Camera position offsets beyond this [m] are implausible likewise (a mount is not
#: misplaced by more than a few centimetres).
PLAUSIBILITY_M = 0.05


def utc_now() -> str:
    """The current time, UTC, ISO 8601 with microseconds (``2026-12-15T12:00:00.123456Z``)."""
    now = datetime.datetime.now(datetime.UTC)
    return now.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def implausible_offsets(
    offsets_rad: dict[str, float], limit_deg: float, limit_m: float = PLAUSIBILITY_M
) -> dict[str, float]:
    """The offsets (code units: [rad], lengths [m]) beyond ``limit_deg`` (lengths beyond
    ``limit_m``), as {name: degrees, or metres for a length} (calibrate and apply)."""
    return {
        name: v if is_length(name) else math.degrees(v)
        for name, v in offsets_rad.items()
        if (abs(v) > limit_m if is_length(name) else abs(math.degrees(v)) > limit_deg)
    }


def implausible_text(implausible: dict[str, float], limit_deg: float) -> str:
    """``"torso_roll +20.00 deg; limit 15 deg"``: what :func:`implausible_offsets` found
    [deg or m] and the limits, for messages."""
    bad = ", ".join(f"{k} {v:+.2f} {file_unit(k)}" for k, v in implausible.items())
    lengths = any(is_length(k) for k in implausible)
    return f"{bad}; limit {limit_deg:g} deg" + (f", {PLAUSIBILITY_M:g} m" if lengths else "")


def uncertainty_keys(
    names: tuple[str, ...],
    standard_errors: np.ndarray,
    covariance: np.ndarray,
    offsets: tuple[str, ...] | None = None,
) -> dict[str, Any]:
    """calibration.yaml's standard errors and covariance of the estimated ``names``
    (``standard_errors`` (K,), ``covariance`` (K, K) in code units: [rad], lengths [m]):

    - ``standard_errors_deg`` {angle: [deg]} over ``offsets`` (default ``names``; a held
      offset, not in ``names``, has 0), ``standard_errors_m`` {length: [m]} likewise;
    - ``covariance_deg2`` {angle: {angle: [deg^2]}}, ``covariance_m2`` {length: {length:
      [m^2]}} and ``covariance_deg_m`` {angle: {length: [deg m]}}: the blocks of one
      covariance, each entry in the units of its two offsets (so ``ipmcal compare`` gets
      every parameter in one unit, degrees or metres, with its correlations).

    The keys of lengths are there only when ``names`` has a length: a calibration of
    angles only writes exactly ``standard_errors_deg`` and ``covariance_deg2``.
    """
    offsets = names if offsets is None else offsets
    if not any(is_length(n) for n in offsets):
        se = dict(zip(names, np.degrees(standard_errors), strict=False))
        return {
            "standard_errors_deg": {name: yaml_number(se.get(name, 0.0)) for name in offsets},
            "covariance_deg2": covariance_deg2(names, covariance),
        }
    se = dict(zip(names, np.asarray(standard_errors, dtype=float).tolist(), strict=True))
    angles = [n for n in names if not is_length(n)]
    lengths = [n for n in names if is_length(n)]
    index = {n: i for i, n in enumerate(names)}
    scale = 180.0 / math.pi

    def block(rows: list[str], columns: list[str], factor: float) -> dict[str, dict[str, Any]]:
        return {
            a: {b: yaml_number(float(covariance[index[a], index[b]]) * factor) for b in columns}
            for a in rows
        }

    return {
        "standard_errors_deg": {
            n: yaml_number(math.degrees(se.get(n, 0.0))) for n in offsets if not is_length(n)
        },
        "standard_errors_m": {n: yaml_number(se.get(n, 0.0)) for n in offsets if is_length(n)},
        "covariance_deg2": covariance_deg2(names, covariance, set(angles)),
        "covariance_m2": block(lengths, lengths, 1.0),
        "covariance_deg_m": block(angles, lengths, scale),
    }


def _in_file_units(values: dict[str, float], key: str) -> dict[str, Any]:
    """``{key}_deg`` {angle: [deg]} and, with lengths, ``{key}_m`` {length: [m]} of
    ``values`` (code units)."""
    angles, lengths = split_by_unit(values)
    return {f"{key}_deg": angles, **({f"{key}_m": lengths} if lengths else {})}


# ----------------------------------------------------------------------------- the record


@dataclass(frozen=True)
class RefinedCamera:
    """A camera whose intrinsics the calibration refined.

    ``name``: the camera (``camera`` for a one-camera dataset); ``model``: the
    refined intrinsics; ``standard_errors``: the standard error of each refined
    parameter only (``{"fx": px, "fy": px, "cx": px, "cy": px, "k1": ..., "k2": ...}``,
    pixels for the camera matrix, the coefficient's own unit for the distortion).
    """

    name: str
    model: CameraModel
    standard_errors: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class CalibrationRun(PointFit):
    """A point target's calibration: the fit, its statistics before and after, and its
    assessments (self-check, per-camera results, the image-residual check).

    ``before`` / ``after``: the paper's numbers (J, J per detection, RMS, mean error
    [m]) of ``problem`` at x = 0 and at the solution; ``cameras``: per camera its
    numbers and its fit alone (empty for one camera); ``residual_check``: an
    image-residual run's check against the ground-residual fit (else None);
    ``intrinsics``: the cameras whose intrinsics were refined (the problem's
    cameras already have them; empty: none refined).
    """

    before: dict[str, float]
    after: dict[str, float]
    plausibility_limit_deg: float
    selfcheck: SelfCheck
    cameras: list[CameraResult] = field(default_factory=list)
    residual_check: ResidualCheck | None = None
    #: when the calibration ran: UTC, ISO 8601 (``ipmcal compare`` orders a robot's history by it)
    calibrated_at: str = field(default_factory=utc_now)
    intrinsics: tuple[RefinedCamera, ...] = ()

    @property
    def implausible(self) -> dict[str, float]:
        """Offsets beyond the plausibility limit [deg]."""
        return implausible_offsets(self.result.offsets, self.plausibility_limit_deg)

    @property
    def reduction_percent(self) -> float:
        return 100.0 * (1.0 - self.after["J"] / self.before["J"]) if self.before["J"] > 0 else 0.0

    def to_mapping(self, dataset_path: str | None = None) -> dict[str, Any]:
        """calibration.yaml: the offsets file keys, then the results."""
        problem, result = self.problem, self.result
        removed = problem.outliers.removed_in_pass > 0
        uncertainty = self.selfcheck.uncertainty
        extra: dict[str, Any] = {
            # what `ipmcal compare` needs: the s.e. of each offset, the robot, the time
            # (a held offset was not estimated: no uncertainty from this data), with
            # their correlations, for compare's joint test (held offsets: not there)
            **uncertainty_keys(
                problem.offsets,
                uncertainty.standard_errors,
                uncertainty.covariance,
                tuple(self.offsets),
            ),
            # their sandwich's clusters: time blocks [s] (orientation: imu), 0: robot states
            "standard_errors_cluster_block_s": self.selfcheck.uncertainty.block_seconds,
            "robot": self.bound.robot.tree.name,
            "calibrated_at": self.calibrated_at,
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
                # False: the fit used every detection with a ground point (robust default)
                "in_fit": self.rule_in_fit,
            },
            "detections_fitted": self.fitted.n_detections,
            "outliers_at_solution": bool(np.any(problem.outlier_x != 0)),
            "residual": problem.residual_kind,
            "estimator": self.estimator,
            "loss": self.loss,
            "loss_scale": result.f_scale,
            "loss_scale_unit": "m" if problem.residual_kind == "ground" else "px",
            "loss_scale_from_data": result.scale_from_data,
            "global_stage": None
            if result.global_stage is None
            else {
                "frames": result.global_stage.frames,
                "detections": result.global_stage.detections,
                "starts_deg": np.degrees(result.global_stage.starts).round(6).tolist(),
                "median_residuals": [float(v) for v in result.global_stage.scores],
                "chosen": result.global_stage.best,
            },
            **(
                {"linear_offsets_deg": None}
                if self.linear_result is None
                else _in_file_units(self.linear_result.offsets, "linear_offsets")
            ),
            "residual_check": None
            if self.residual_check is None
            else self.residual_check.to_mapping(),
            # what `ipmcal report` needs to rebuild the same problem
            **_in_file_units(
                dict(zip(problem.offsets, problem.outlier_x.tolist(), strict=True)), "outlier_x"
            ),
            "robot_config": self.bound.robot.config.to_mapping(),
            "method": result.method,
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "seconds": result.seconds,
            "converged": result.success,
            "plausible": not self.implausible,
            "plausibility_limit_deg": self.plausibility_limit_deg,
            "self_check": self.selfcheck.to_mapping(),
            "model": None if self.model_choice is None else self.model_choice.to_mapping(),
        }
        latency = self.time_offset
        extra["time_offset_s"] = self.bound.time_offset
        extra["time_offset_se_s"] = None if latency is None else latency.standard_error
        extra["latency"] = None if latency is None else latency.to_mapping()
        if self.readout is not None:  # a joint stream: the rolling shutter tried
            extra["rolling_shutter"] = self.readout.to_mapping()
        if self.fixed:  # camera-only mode: these were held, the rest estimated
            extra.update(_in_file_units(self.fixed, "fixed_offsets"))
        if self.cameras:  # several cameras: each camera's numbers and its fit alone
            extra["cameras"] = {r.name: r.to_mapping() for r in self.cameras}
        extra.update(intrinsics_keys(self.intrinsics))  # absent when none was refined
        if dataset_path is not None:
            extra["dataset"] = dataset_path
        return offsets_mapping(self.offsets, **extra)


# ----------------------------------------------------------------------------- intrinsics

#: calibration.yaml's key of the refined intrinsics' standard errors, beside ``intrinsics``.
INTRINSICS_SE_KEY = "intrinsics_standard_errors"


def intrinsics_keys(cameras: tuple[RefinedCamera, ...]) -> dict[str, Any]:
    """calibration.yaml's ``intrinsics`` and ``intrinsics_standard_errors`` of the refined
    cameras (docs/ipm-model.md, "Intrinsics refinement"); empty when none was refined."""
    if not cameras:
        return {}
    return {
        INTRINSICS_KEY: intrinsics_mapping({c.name: c.model for c in cameras}),
        INTRINSICS_SE_KEY: {
            c.name: {k: yaml_number(v) for k, v in c.standard_errors.items()} for c in cameras
        },
    }


def refined_from_mapping(mapping: Any, source: str) -> tuple[RefinedCamera, ...]:
    """The refined cameras of a parsed calibration.yaml (``source`` names it in errors);
    empty when it has no ``intrinsics``. A camera without standard errors gets none."""
    models = intrinsics_from_mapping(mapping, source, CalibrationFileError)
    if not models:
        return ()
    errors = mapping.get(INTRINSICS_SE_KEY) or {}
    key = f"{source}: key '{INTRINSICS_SE_KEY}"
    if not isinstance(errors, dict) or not set(errors) <= set(models):
        raise CalibrationFileError(
            f"{key}' must map cameras of '{INTRINSICS_KEY}' ({', '.join(models)}) to "
            "{parameter: standard error}"
        )
    cameras = []
    for name, model in models.items():
        values = errors.get(name) or {}
        if not isinstance(values, dict):
            raise CalibrationFileError(f"{key}.{name}' must map parameters to standard errors")
        se = {str(k): _number(v, f"{key}.{name}.{k}'", allow_inf=True) for k, v in values.items()}
        negative = [k for k, v in se.items() if v < 0]
        if negative:
            raise CalibrationFileError(f"{key}.{name}': negative for {negative}")
        cameras.append(RefinedCamera(name, model, se))
    return tuple(cameras)


def write_camera_files(cameras: tuple[RefinedCamera, ...], out: Path) -> dict[str, Path]:
    """The ROS camera_info YAML of each refined camera in ``out`` (written atomically;
    names: :func:`ipm.refined_intrinsics.camera_info_files`): ``{"camera_info.<name>": path}``."""
    names = camera_info_files(c.name for c in cameras)
    return {
        f"camera_info.{c.name}": write_camera_info(out / names[c.name], c.model, c.name)
        for c in cameras
    }


def remove_camera_files(out: Path) -> None:
    """Remove the camera_info files of an earlier calibration from ``out`` (they would
    mix with a newer calibration.yaml)."""
    for path in (out / CAMERA_INFO_FILE, *out.glob(CAMERA_INFO_PATTERN.format(name="*"))):
        path.unlink(missing_ok=True)


def dataset_with_intrinsics(
    dataset: Dataset, refined: Mapping[str, CameraModel], source: str, *, every: bool = False
) -> tuple[Dataset, tuple[str, ...]]:
    """``dataset`` with the refined intrinsics of its cameras (name by name; a one-camera
    dataset takes a one-camera calibration's, :func:`ipm.refined_intrinsics.refined_camera`),
    and the names of the cameras that got them.

    A refined camera of another image size than the dataset's is an error (one line
    naming ``source``, the key and both sizes); so is, with ``every`` (the dataset the
    calibration ran on), a refined camera the dataset does not have.
    """
    names = dataset.camera_names
    models = dataset.camera_models
    given: dict[str, CameraModel] = {}
    paired: set[str] = set()
    for name in names:
        model = refined_camera(refined, name, len(names))
        if model is None:
            continue
        key = next(k for k, m in refined.items() if m is model)
        old = models[name]
        if (model.width, model.height) != (old.width, old.height):
            raise CalibrationError(
                f"{source}: key '{INTRINSICS_KEY}.{key}': {model.width}x{model.height} px, but "
                f"the dataset's camera {name!r} is {old.width}x{old.height} px"
            )
        given[name] = model
        paired.add(key)
    missing = [k for k in refined if k not in paired]
    if every and missing:
        raise CalibrationError(
            f"{source}: key '{INTRINSICS_KEY}': the dataset has no camera {missing[0]!r} "
            f"(cameras: {', '.join(names)}): the dataset changed since; rerun ipmcal calibrate"
        )
    if not given:
        return dataset, ()
    if dataset.cameras is None:
        return dataclasses.replace(dataset, camera=given[names[0]]), tuple(given)
    cameras = {name: given.get(name, model) for name, model in dataset.cameras.items()}
    return (
        dataclasses.replace(dataset, camera=cameras[names[0]], cameras=cameras),
        tuple(given),
    )


class CalibrationRecord(Protocol):
    """What :func:`write_results` needs of any target's calibration record."""

    @property
    def bound(self) -> BoundDataset: ...

    @property
    def offsets(self) -> dict[str, float]: ...

    @property
    def implausible(self) -> dict[str, float]: ...

    @property
    def plausibility_limit_deg(self) -> float: ...

    def to_mapping(self, dataset_path: str | None = None) -> dict[str, Any]: ...


def write_results(
    run: CalibrationRecord,
    out_dir: str | Path,
    *,
    accept_implausible: bool = False,
    dataset_path: str | None = None,
    shown_dir: str | Path | None = None,
) -> dict[str, Path]:
    """Write calibration.yaml and (if plausible or accepted) calibrated.urdf with the
    camera_info file of each refined camera (``run.intrinsics``; the URDF carries the
    extrinsics, the camera files the intrinsics: written together or not at all).

    Raises :class:`ImplausibleResultError` after writing calibration.yaml when
    an offset is beyond the limit and ``accept_implausible`` is False; an
    earlier calibrated.urdf and earlier camera files in ``out_dir`` are removed
    first (never left beside a newer calibration.yaml). ``shown_dir``: the
    directory named in that message (when ``out_dir`` is a temporary folder
    that becomes ``shown_dir``).
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(out, exc) from None
    paths = {"calibration": out / "calibration.yaml"}
    implausible = bool(run.implausible) and not accept_implausible
    if implausible:
        (out / "calibrated.urdf").unlink(missing_ok=True)
    remove_camera_files(out)
    atomic_write_text(
        paths["calibration"], yaml.safe_dump(run.to_mapping(dataset_path), sort_keys=False)
    )
    if implausible:
        bad = implausible_text(run.implausible, run.plausibility_limit_deg)
        shown = Path(shown_dir) / "calibration.yaml" if shown_dir else paths["calibration"]
        raise ImplausibleResultError(
            f"implausible offsets ({bad}): no calibrated "
            f"URDF written (see {shown}); check the data or pass --accept-implausible"
        )
    paths["urdf"] = out / "calibrated.urdf"
    export_calibrated_urdf(run.bound.robot, run.offsets, paths["urdf"])
    # a target's record without intrinsics refines none
    paths.update(write_camera_files(getattr(run, "intrinsics", ()), out))
    return paths


# ----------------------------------------------------------------------------- reading


#: The file ``ipmcal calibrate`` writes into its output directory.
CALIBRATION_FILE = "calibration.yaml"


class CalibrationFileError(CalibrationError):
    """A calibration.yaml that cannot be read (missing, malformed, not a calibration)."""


@dataclass(frozen=True)
class SavedCalibration:
    """One calibration.yaml: where, which robot, when, offsets and s.e. in file units:
    angles [deg] (``offsets_deg``, ``standard_errors_deg``), camera position offsets [m]
    (``offsets_m``, ``standard_errors_m``).

    ``standard_errors_*`` values are ``math.inf`` for offsets the data did
    not determine; ``calibrated_at`` is None when the file has no time. :attr:`values`,
    :attr:`standard_errors` and :attr:`covariance` give every offset at once, each in
    its own unit.
    """

    source: str
    robot: str
    calibrated_at: datetime.datetime | None
    offsets_deg: dict[str, float]
    standard_errors_deg: dict[str, float]
    #: {offset: {offset: [deg^2]}} of the estimated angles (None: the file has none)
    covariance_deg2: dict[str, dict[str, float]] | None = None
    offsets_m: dict[str, float] = field(default_factory=dict)
    standard_errors_m: dict[str, float] = field(default_factory=dict)
    #: {length: {length: [m^2]}} and {angle: {length: [deg m]}} of the estimated offsets
    covariance_m2: dict[str, dict[str, float]] | None = None
    covariance_deg_m: dict[str, dict[str, float]] | None = None
    #: the cameras whose intrinsics the calibration refined (empty: none)
    intrinsics: tuple[RefinedCamera, ...] = ()

    @property
    def values(self) -> dict[str, float]:
        """Every offset in its file unit ([deg], lengths [m]): the angles, then the lengths."""
        return {**self.offsets_deg, **self.offsets_m}

    @property
    def standard_errors(self) -> dict[str, float]:
        """Every offset's s.e. in its file unit ([deg], lengths [m])."""
        return {**self.standard_errors_deg, **self.standard_errors_m}

    @property
    def covariance(self) -> dict[str, dict[str, float]] | None:
        """{offset: {offset: covariance}} of the estimated offsets, each entry in the units
        of its two offsets ([deg^2], [deg m], [m^2]); None when the file has no covariance."""
        if self.covariance_deg2 is None:
            return None
        rows = {a: dict(row) for a, row in self.covariance_deg2.items()}
        for a, row in (self.covariance_deg_m or {}).items():
            for b, value in row.items():
                rows.setdefault(a, {})[b] = value
                rows.setdefault(b, {})[a] = value
        for a, row in (self.covariance_m2 or {}).items():
            rows.setdefault(a, {}).update(row)
        return rows

    @property
    def time_text(self) -> str:
        if self.calibrated_at is None:
            return "(no time)"
        return self.calibrated_at.strftime("%Y-%m-%d %H:%M:%S UTC")

    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "source": self.source,
            "robot": self.robot,
            "calibrated_at": None
            if self.calibrated_at is None
            else self.calibrated_at.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
            "offsets_deg": dict(self.offsets_deg),
            "standard_errors_deg": {k: yaml_number(v) for k, v in self.standard_errors_deg.items()},
            **intrinsics_keys(self.intrinsics),
        }
        if self.offsets_m:
            out["offsets_m"] = dict(self.offsets_m)
            out["standard_errors_m"] = {k: yaml_number(v) for k, v in self.standard_errors_m.items()}
        return out


def calibration_file(path: str | Path) -> Path:
    """``path`` itself (a file) or ``path/calibration.yaml`` (a directory); must exist."""
    path = Path(path)
    if path.is_dir():
        inner = path / CALIBRATION_FILE
        if not inner.is_file():
            raise CalibrationFileError(
                f"{path}: no {CALIBRATION_FILE} in this directory (give a directory written "
                "by ipmcal calibrate, or a calibration.yaml)"
            )
        return inner
    if not path.exists():
        raise CalibrationFileError(f"{path}: no such file or directory")
    return path


def read_calibration(path: str | Path) -> SavedCalibration:
    """Read a calibration directory or calibration.yaml (see :func:`calibration_from_mapping`)."""
    from robot_description.plumbing.safe_yaml import read_yaml

    file = calibration_file(path)
    return calibration_from_mapping(read_yaml(file, CalibrationFileError), str(file))


def _number(value: Any, where: str, allow_inf: bool = False) -> float:
    if allow_inf and value in ("inf", math.inf):
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CalibrationFileError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _time(value: Any, where: str) -> datetime.datetime | None:
    if value is None:
        return None
    if isinstance(value, datetime.datetime):  # YAML may parse an unquoted timestamp
        moment = value
    else:
        try:
            moment = datetime.datetime.fromisoformat(str(value).replace("Z", "+00:00"))
        except ValueError:
            raise CalibrationFileError(
                f"{where} must be an ISO 8601 time (2026-12-15T12:00:00Z), got {value!r}"
            ) from None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=datetime.UTC)
    return moment.astimezone(datetime.UTC)


def calibration_from_mapping(mapping: Any, source: str) -> SavedCalibration:
    """A parsed calibration.yaml -> :class:`SavedCalibration`; ``source`` names it in errors.

    Needs the offsets (``offsets_deg``, and ``offsets_m`` for camera position offsets)
    and their standard errors (``standard_errors_deg``, ``standard_errors_m``; ipmcal
    calibrate writes them); the robot is ``robot`` (or the stem of
    ``robot_config.urdf`` in files without it), the time ``calibrated_at`` (optional),
    the refined intrinsics ``intrinsics`` with ``intrinsics_standard_errors`` (optional).
    """
    if not isinstance(mapping, dict) or mapping.get("format") != "ipm-calibration-offsets":
        raise CalibrationFileError(
            f"{source}: not a calibration.yaml (key 'format' must be 'ipm-calibration-offsets')"
        )
    offsets = mapping.get("offsets_deg", {} if "offsets_m" in mapping else None)
    lengths = mapping.get("offsets_m", {})
    if not isinstance(offsets, dict) or not isinstance(lengths, dict) or not (offsets or lengths):
        raise CalibrationFileError(f"{source}: key 'offsets_deg' must map offset names to degrees")
    values, se = _saved_values(mapping, source, offsets, "deg")
    values_m, se_m = _saved_values(mapping, source, lengths, "m") if lengths else ({}, {})
    robot = mapping.get("robot")
    if robot is None:
        config = mapping.get("robot_config")
        urdf = config.get("urdf") if isinstance(config, dict) else None
        robot = Path(str(urdf)).stem if urdf else None
    if not isinstance(robot, str) or not robot:
        raise CalibrationFileError(f"{source}: key 'robot' must name the robot")
    moment = _time(mapping.get("calibrated_at"), f"{source}: key 'calibrated_at'")
    covariance = _covariance(mapping.get("covariance_deg2"), se, se, source, "covariance_deg2")
    covariance_m2 = covariance_deg_m = None
    if se_m:
        present = [mapping.get(k) is not None for k in ("covariance_m2", "covariance_deg_m")]
        if covariance is not None and not all(present):
            raise CalibrationFileError(
                f"{source}: key 'covariance_deg2' without 'covariance_m2' and "
                "'covariance_deg_m': give the whole covariance of the offsets, or none"
            )
        if covariance is not None:
            covariance_m2 = _covariance(mapping["covariance_m2"], se_m, se_m, source, "covariance_m2")
            covariance_deg_m = _covariance(
                mapping["covariance_deg_m"], se, se_m, source, "covariance_deg_m"
            )
    return SavedCalibration(
        source, robot, moment, values, se, covariance, values_m, se_m, covariance_m2,
        covariance_deg_m, intrinsics=refined_from_mapping(mapping, source),
    )  # fmt: skip


def _saved_values(
    mapping: dict[str, Any], source: str, offsets: dict[Any, Any], unit: str
) -> tuple[dict[str, float], dict[str, float]]:
    """``offsets_{unit}`` and ``standard_errors_{unit}`` of a calibration.yaml, checked."""
    errors = mapping.get(f"standard_errors_{unit}")
    if not isinstance(errors, dict):
        raise CalibrationFileError(
            f"{source}: no key 'standard_errors_{unit}' (an offsets file, or a calibration.yaml "
            "of an older ipmcal): calibrate again with ipmcal calibrate to compare it"
        )
    missing = sorted(set(offsets) - set(errors))
    if missing:
        raise CalibrationFileError(
            f"{source}: key 'standard_errors_{unit}' has no value for {missing}"
        )
    values = {
        str(k): _number(v, f"{source}: key 'offsets_{unit}.{k}'") for k, v in offsets.items()
    }
    se = {
        str(k): _number(errors[k], f"{source}: key 'standard_errors_{unit}.{k}'", allow_inf=True)
        for k in offsets
    }
    negative = [k for k, v in se.items() if v < 0]
    if negative:
        raise CalibrationFileError(
            f"{source}: key 'standard_errors_{unit}': negative for {negative}"
        )
    return values, se


def _covariance(
    value: Any, rows_se: dict[str, float], columns_se: dict[str, float], source: str, name: str
) -> dict[str, dict[str, float]] | None:
    """A covariance block (``covariance_deg2``, ``covariance_m2``, ``covariance_deg_m``)
    checked: for every pair of offsets with a finite, non-zero s.e. a finite number (held
    offsets, s.e. 0, and undetermined ones may be absent)."""
    if value is None:
        return None
    key = f"{source}: key '{name}"
    if not isinstance(value, dict):
        unit = {"covariance_deg2": "deg^2", "covariance_m2": "m^2"}.get(name, "deg m")
        raise CalibrationFileError(f"{key}' must map offset names to {{offset: {unit}}}")
    rows = [k for k, v in rows_se.items() if 0 < v < math.inf]
    columns = [k for k, v in columns_se.items() if 0 < v < math.inf]
    out: dict[str, dict[str, float]] = {}
    for a in rows:
        row = value.get(a)
        if not isinstance(row, dict):
            raise CalibrationFileError(f"{key}' has no row for '{a}'")
        out[a] = {}
        for b in columns:
            if b not in row:
                raise CalibrationFileError(f"{key}.{a}' has no value for '{b}'")
            out[a][b] = _number(row[b], f"{key}.{a}.{b}'")
    return out


# ----------------------------------------------------------------------------- rebuilding


@dataclass(frozen=True)
class SavedRun:
    """A point target's calibration.yaml read back: its fit rebuilt on its dataset
    (nothing re-solved; its cameras with the refined intrinsics), the plausibility limit
    it was judged by, the dataset's path, the refined cameras."""

    fit: PointFit
    plausibility_limit_deg: float
    dataset_path: Path
    intrinsics: tuple[RefinedCamera, ...] = ()


def _key(mapping: dict[str, Any], key: str, path: Path, kind: type | tuple[type, ...]) -> Any:
    if key not in mapping:
        raise CalibrationError(
            f"{path}: missing key '{key}' (written by an older ipmcal? rerun ipmcal calibrate)"
        )
    value = mapping[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise CalibrationError(f"{path}: key '{key}' has the wrong type: {value!r}")
    return value


def _saved_point(
    mapping: dict[str, Any], stem: str, path: Path, names: tuple[str, ...]
) -> np.ndarray:
    """(K,) values of ``names`` in code units from ``{stem}_deg`` (the angles, in order)
    and ``{stem}_m`` (the lengths, in order; only when ``names`` has lengths)."""
    out = {}
    for unit in ("deg", "m"):
        key = f"{stem}_{unit}"
        wanted = [n for n in names if file_unit(n) == unit]
        if unit == "m" and not wanted and key not in mapping:
            continue
        values = _key(mapping, key, path, dict)
        if list(values) != wanted:
            raise CalibrationError(f"{path}: key '{key}' must name the offsets {wanted}")
        for name in wanted:
            v = values[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise CalibrationError(
                    f"{path}: key '{key}.{name}' must be a finite number [{unit}]"
                )
            out[name] = from_file_unit(name, float(v))
    return np.array([out[n] for n in names])


def _scale(value: Any) -> float | None:
    """calibration.yaml's ``loss_scale``: a positive number, else None (from the residuals)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) and value > 0 else None


def read_mapping(calibration_dir: str | Path) -> tuple[dict[str, Any], Path]:
    """The parsed calibration.yaml of ``calibration_dir`` (written by ``ipmcal calibrate``)
    and its path."""
    path = Path(calibration_dir) / CALIBRATION_FILE
    if not path.is_file():
        raise CalibrationError(f"{path}: not found; pass the --out directory of ipmcal calibrate")
    return read_yaml(path, CalibrationError), path


def saved_target(mapping: Any) -> str:
    """The target a calibration.yaml was calibrated against (``carpet`` when it does not say)."""
    target = mapping.get("target", "carpet") if isinstance(mapping, dict) else "carpet"
    return str(target)


def read_run(mapping: dict[str, Any], path: Path) -> SavedRun:
    """A point target's calibration (``mapping``, read from ``path``) rebuilt exactly: the
    same robot config, outlier rule and outlier point, on its dataset with the refined
    intrinsics, at the saved offsets (``ipmcal report``;
    :func:`calibrate.pipeline.rebuild_run` assesses it)."""
    offsets = offsets_from_mapping(mapping, path)  # validates format, version, offsets_deg
    dataset_path = Path(_key(mapping, "dataset", path, str))
    dataset = load_dataset(dataset_path)
    log.info(
        "dataset %s: %d frames, %d detections",
        dataset_path, len(dataset.frames), len(dataset.detections),
    )  # fmt: skip
    intrinsics = refined_from_mapping(mapping, str(path))
    dataset, refined = dataset_with_intrinsics(
        dataset, {c.name: c.model for c in intrinsics}, str(path), every=True
    )
    if refined:
        log.info("the refined intrinsics of %s: %s", path, ", ".join(refined))
    robot, held = _saved_robot(mapping, path, offsets)
    names = tuple(n for n in offsets if n not in held)
    rule = _saved_rule(mapping, path)
    residual = _key(mapping, "residual", path, str)
    loss = mapping.get("loss", "linear")
    if loss not in LOSSES:
        raise CalibrationError(f"{path}: key 'loss' must be one of {LOSSES}, got {loss!r}")
    outlier_x = _saved_point(mapping, "outlier_x", path, names)
    x = np.array([offsets[n] for n in names])
    total = _key(mapping, "detections_total", path, int)
    if total != len(dataset.detections):
        raise CalibrationError(
            f"{path}: the calibration used {total} detections but {dataset_path} has "
            f"{len(dataset.detections)}: the dataset changed since; rerun ipmcal calibrate"
        )
    time_offset = _saved_time_offset_s(mapping, path, dataset, dataset_path)
    bound = bind(dataset, robot, time_offset, held=held)
    problem = CalibrationProblem.build(bound, rule=rule, residual=residual, outlier_x=outlier_x)
    readout = _saved_readout(mapping, path)
    if readout is not None and readout.added:  # held at the saved readout, not re-estimated
        problem = rolling_shutter_problem(
            problem, readout.value, estimate_time_offset=False, estimate_readout=False,
            shared=True,
        ).with_outliers_at(outlier_x)
    used = mapping.get("detections_used")
    if used != problem.n_detections:
        log.warning(
            "%s: %s detections used in the calibration, %d in the rebuilt problem",
            path, used, problem.n_detections,
        )  # fmt: skip
    result = _saved_result(mapping, path, problem, {n: offsets[n] for n in names}, x, loss)
    estimator = mapping.get("estimator", "least-squares")
    if estimator not in ESTIMATORS:
        raise CalibrationError(f"{path}: key 'estimator' must be one of {ESTIMATORS}")
    fit = PointFit(
        bound=bound,
        problem=problem,
        result=result,
        loss=loss,
        estimator=estimator,
        time_offset=_saved_latency(mapping, path, problem, x),
        # a robust fit over every detection (older files: on the rule's inliers)
        fit_problem=None if mapping["outlier_rule"].get("in_fit", True) else untrimmed(problem, x),
        model_choice=_saved_model_choice(mapping, path),
        readout=readout,
    )
    limit = float(mapping.get("plausibility_limit_deg", DEFAULT_PLAUSIBILITY_DEG))
    return SavedRun(fit, limit, dataset_path, intrinsics)


def _saved_readout(mapping: dict[str, Any], path: Path) -> Readout | None:
    block = mapping.get("rolling_shutter")
    if block is None:
        return None
    return Readout.from_mapping(block, f"{path}: key 'rolling_shutter'")


def _saved_model_choice(mapping: dict[str, Any], path: Path) -> ModelChoice | None:
    try:
        return model_choice_from_mapping(mapping.get("model"), f"{path}: key 'model'")
    except ValueError as error:
        raise CalibrationError(str(error)) from None


def _saved_robot(
    mapping: dict[str, Any], path: Path, offsets: dict[str, float]
) -> tuple[RobotModel, dict[str, float]]:
    """The robot model of the saved config with the saved offset set, and the offsets
    held (camera-only mode: in offsets_deg too, but not estimated) [rad]."""
    config = config_from_mapping(
        _key(mapping, "robot_config", path, dict), f"{path}: key 'robot_config'", path.parent
    )
    robot = RobotModel(config, offsets=tuple(offsets))
    held: list[str] = []
    for unit, kind in (("deg", "degrees"), ("m", "metres")):
        values = mapping.get(f"fixed_offsets_{unit}") or {}
        if not isinstance(values, dict) or not set(values) <= set(offsets):
            raise CalibrationError(
                f"{path}: key 'fixed_offsets_{unit}' must map offsets of 'offsets_{unit}' to "
                f"{kind}"
            )
        held += values
    return robot, {k: offsets[k] for k in held}


def _saved_rule(mapping: dict[str, Any], path: Path) -> OutlierRule:
    rule_map = _key(mapping, "outlier_rule", path, dict)
    passes = rule_map.get("passes")
    if passes == "until stable":
        passes = None
    elif isinstance(passes, bool) or not isinstance(passes, int):
        raise CalibrationError(
            f"{path}: key 'outlier_rule.passes' must be an integer or 'until stable', got {passes!r}"
        )
    sigmas = rule_map.get("sigmas")
    if isinstance(sigmas, bool) or not isinstance(sigmas, int | float):
        raise CalibrationError(
            f"{path}: key 'outlier_rule.sigmas' must be a number, got {sigmas!r}"
        )
    return OutlierRule(sigmas=float(sigmas), passes=passes)


def _saved_time_offset_s(
    mapping: dict[str, Any], path: Path, dataset: Any, dataset_path: Path
) -> float:
    time_offset = mapping.get("time_offset_s", 0.0)  # older files: no time offset
    if isinstance(time_offset, bool) or not isinstance(time_offset, int | float):
        raise CalibrationError(f"{path}: key 'time_offset_s' must be a number [s]")
    if time_offset and dataset.joint_stream is None:
        raise CalibrationError(
            f"{path}: time_offset_s {time_offset} needs the dataset's joints.csv, which "
            f"{dataset_path} does not have: the dataset changed since; rerun ipmcal calibrate"
        )
    return float(time_offset)


def _saved_result(
    mapping: dict[str, Any],
    path: Path,
    problem: CalibrationProblem,
    offsets: dict[str, float],
    x: np.ndarray,
    loss: str,
) -> SolverResult:
    """The solver's result as calibration.yaml has it (the objective at the legacy scale)."""
    zero = np.zeros(len(x))
    f_scale = 0.05 if problem.residual_kind == "ground" else 2.0
    return SolverResult(
        method=str(mapping.get("method", "?")),
        x=x,
        offsets=offsets,
        J_before=problem.cost(zero),
        J_after=problem.cost(x),
        objective_before=robust_sum(problem.residuals(zero), loss, f_scale),
        objective_after=robust_sum(problem.residuals(x), loss, f_scale),
        iterations=int(mapping.get("iterations", 0)),
        evaluations=int(mapping.get("evaluations", 0)),
        seconds=float(mapping.get("seconds", 0.0)),
        success=bool(mapping.get("converged", True)),
        message=f"loaded from {path}",
        # the fit's robust scale as it ended (the uncertainty's weights use it)
        f_scale=_scale(mapping.get("loss_scale")) if loss != "linear" else None,
    )


def _saved_latency(
    mapping: dict[str, Any], path: Path, problem: CalibrationProblem, x: np.ndarray
) -> TimeOffset | None:
    """The run's :class:`~calibrate.solve.latency.TimeOffset` from calibration.yaml's
    ``latency``, with the residuals against the sweep velocity before and after rebuilt."""
    block = mapping.get("latency")
    if block is None:
        return None
    if not isinstance(block, dict):
        raise CalibrationError(f"{path}: key 'latency' must be a mapping")
    start = block.get("start_s", 0.0)
    at_start = block.get("offsets_at_start_deg")
    estimated = bool(block.get("estimated", False))
    offsets_at_start = None
    if estimated and isinstance(at_start, dict) and list(at_start) == list(problem.offsets):
        offsets_at_start = {k: math.radians(float(v)) for k, v in at_start.items()}
    se = mapping.get("time_offset_se_s")
    latency = TimeOffset(
        problem.bound.time_offset,
        estimated,
        str(block.get("message", "")),
        standard_error=None if se is None else float(se),
        start=float(start),
        offsets_at_start=offsets_at_start,
        iterations=int(block.get("iterations", 0)),
    )
    before, after = shown_sweeps(problem, x, latency)
    return dataclasses.replace(latency, before=before, after=after)
