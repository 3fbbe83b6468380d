"""A session's true intrinsics against the nominal ones its dataset is written with.

A checkerboard calibration leaves a robot's camera a little off: the focal
length by a percent or two, the principal point by a few pixels, the radial
distortion by a little. The simulator makes that error with a
:class:`CameraError`: the markers are projected (or the images rendered)
through the *true* camera, :func:`true_camera`, while dataset.yaml gets the
nominal one. ``truth.yaml`` records the true intrinsics under ``intrinsics:``
(camera name -> the keys of a dataset's camera entry).

On the command line (``ipmcal simulate --camera-error``, :func:`parse_camera_error`)::

    fx=1.5%,fy=1.5%,cx=6,cy=-4,k1=0.01,k2=-0.005    every recording camera
    top:fx=1%,cx=6                                   one camera (the option repeated
                                                     for each camera it names)

Every key is optional: ``fx``, ``fy`` in percent of the nominal focal length
(``1.5%``) or in pixels (``7px``); ``cx``, ``cy`` in pixels (``6`` or ``6px``);
``k1``, ``k2`` absolute, added to the first two distortion coefficients.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from calibrate.exceptions import CalibrationError
from ipm.camera import CameraModel
from robot_description.plumbing.errors import IpmcalError

#: The option's name in messages.
OPTION = "--camera-error"
#: Largest relative focal length error accepted (a fraction: 0.5 = 50 %).
MAX_FOCAL_FRACTION = 0.5
#: Largest |k1|, |k2| error accepted.
MAX_DISTORTION_ERROR = 1.0

_KEYS = ("fx", "fy", "cx", "cy", "k1", "k2")


@dataclass(frozen=True)
class CameraError:
    """How one camera's true intrinsics differ from its nominal ones.

    ``fx_rel``, ``fy_rel``: relative focal length errors (0.015 = +1.5 %);
    ``fx_px``, ``fy_px``: absolute ones [px], added after the relative;
    ``cx``, ``cy``: principal point shifts [px]; ``k1``, ``k2``: added to the first
    two distortion coefficients (plumb_bob k1, k2; equidistant k1, k2).
    """

    fx_rel: float = 0.0
    fy_rel: float = 0.0
    fx_px: float = 0.0
    fy_px: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise CalibrationError(f"simulate: camera error {item.name} must be a number")
            if not math.isfinite(value):
                raise CalibrationError(f"simulate: camera error {item.name} must be finite")
        for name in ("fx_rel", "fy_rel"):
            if abs(getattr(self, name)) >= MAX_FOCAL_FRACTION:
                raise CalibrationError(
                    f"simulate: camera error {name[:2]} must be within "
                    f"+-{100 * MAX_FOCAL_FRACTION:g} %, got {100 * getattr(self, name):g} %"
                )
        for name in ("k1", "k2"):
            if abs(getattr(self, name)) > MAX_DISTORTION_ERROR:
                raise CalibrationError(
                    f"simulate: camera error {name} must be within +-{MAX_DISTORTION_ERROR:g}, "
                    f"got {getattr(self, name):g}"
                )

    @property
    def is_zero(self) -> bool:
        """Whether the true camera is the nominal one."""
        return all(getattr(self, item.name) == 0.0 for item in fields(self))

    def text(self) -> str:
        """The command line's form of this error (``fx=1.5%,cx=6``; ``none`` when zero)."""
        parts = []
        for axis in ("fx", "fy"):
            rel, px = getattr(self, f"{axis}_rel"), getattr(self, f"{axis}_px")
            if rel:
                parts.append(f"{axis}={100 * rel:g}%")
            if px:
                parts.append(f"{axis}={px:g}px")
        parts += [f"{k}={getattr(self, k):g}" for k in ("cx", "cy", "k1", "k2") if getattr(self, k)]
        return ",".join(parts) or "none"


#: One error for every recording camera, or one per camera name (cameras not named: exact).
CameraErrors = CameraError | Mapping[str, CameraError]


def true_camera(
    camera: CameraModel, error: CameraError | None, name: str = "camera"
) -> CameraModel:
    """The true intrinsics of the camera whose nominal ones are ``camera``: the same object
    when ``error`` is None or zero. ``name`` names the camera in errors."""
    if error is None or error.is_zero:
        return camera
    K = camera.camera_matrix.copy()
    K[0, 0] = K[0, 0] * (1.0 + error.fx_rel) + error.fx_px
    K[1, 1] = K[1, 1] * (1.0 + error.fy_rel) + error.fy_px
    K[0, 2] += error.cx
    K[1, 2] += error.cy
    where = f"simulate: {OPTION} of camera {name!r}"
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise CalibrationError(
            f"{where}: the true focal length would be {K[0, 0]:g}, {K[1, 1]:g} px"
        )
    if not (0 <= K[0, 2] <= camera.width - 1 and 0 <= K[1, 2] <= camera.height - 1):
        raise CalibrationError(
            f"{where}: the true principal point ({K[0, 2]:g}, {K[1, 2]:g}) px would be outside "
            f"the {camera.width}x{camera.height} image"
        )
    distortion = np.zeros(
        max(len(camera.distortion), 5 if camera.distortion_model == "plumb_bob" else 4)
    )
    distortion[: len(camera.distortion)] = camera.distortion
    distortion[0] += error.k1
    distortion[1] += error.k2
    try:
        return CameraModel(camera.width, camera.height, K, camera.distortion_model, distortion)
    except IpmcalError as problem:
        raise CalibrationError(f"{where}: {problem}") from problem


def true_cameras(
    nominal: Mapping[str, CameraModel], error: CameraErrors | None
) -> dict[str, CameraModel]:
    """The true intrinsics of every camera of ``nominal`` (name -> the dataset's camera) with
    ``error`` (one for every camera, or per camera name: a name that is not one of
    ``nominal``'s is refused in one line)."""
    if error is None or isinstance(error, CameraError):
        return {name: true_camera(camera, error, name) for name, camera in nominal.items()}
    unknown = [name for name in error if name not in nominal]
    if unknown:
        raise CalibrationError(
            f"simulate: {OPTION} {unknown[0]}: not a camera of this session ({', '.join(nominal)})"
        )
    return {name: true_camera(camera, error.get(name), name) for name, camera in nominal.items()}


def check_camera_errors(error: object) -> None:
    """Refuse a ``SimulationSettings.camera_error`` that is neither None, a CameraError nor
    a mapping of camera names to CameraErrors."""
    if error is None or isinstance(error, CameraError):
        return
    if isinstance(error, Mapping) and all(
        isinstance(k, str) and k and isinstance(v, CameraError) for k, v in error.items()
    ):
        return
    raise CalibrationError(
        "simulate: camera_error must be a CameraError or a mapping of camera names to "
        f"CameraErrors, got {type(error).__name__}"
    )


def parse_camera_error(specs: str | Sequence[str] | None) -> CameraErrors | None:
    """``--camera-error`` (given once or more) -> one CameraError for every camera, or
    {camera: CameraError} when each spec names its camera (``top:fx=1%``); None: none.

    A spec without a camera name applies to every camera and must then be the only one;
    a camera named twice is refused. Errors are one line naming the spec and the key.
    """
    if specs is None:
        return None
    specs = [specs] if isinstance(specs, str) else list(specs)
    parsed = [_one_spec(spec) for spec in specs]
    unnamed = [spec for (camera, _), spec in zip(parsed, specs, strict=True) if camera is None]
    if unnamed and len(parsed) > 1:
        raise CalibrationError(
            f"{OPTION} {unnamed[0]}: a spec without a camera name applies to every camera and "
            f"must be the only one; name each camera instead (top:fx=1%,...)"
        )
    if unnamed:
        return parsed[0][1]
    errors: dict[str, CameraError] = {}
    for (camera, error), spec in zip(parsed, specs, strict=True):
        if camera in errors:
            raise CalibrationError(f"{OPTION} {spec}: camera {camera!r} given more than once")
        errors[str(camera)] = error
    return errors


def _one_spec(spec: str) -> tuple[str | None, CameraError]:
    """``[CAMERA:]key=value,...`` -> (the camera or None, its error)."""
    text = spec.strip()
    camera, body = None, text
    head, colon, rest = text.partition(":")
    if colon and "=" not in head:
        camera, body = head.strip(), rest
        if not camera:
            raise CalibrationError(f"{OPTION} {spec}: empty camera name before ':'")
    values: dict[str, float] = {}
    seen: set[str] = set()
    items = [item.strip() for item in body.split(",")]
    if not any(items):
        raise CalibrationError(
            f"{OPTION} {spec!r}: expected key=value,... with keys {', '.join(_KEYS)} "
            "(e.g. fx=1.5%,cx=6)"
        )
    for item in items:
        key, equals, value = (part.strip() for part in item.partition("="))
        if not equals or key not in _KEYS:
            raise CalibrationError(
                f"{OPTION} {spec}: {item!r} is not key=value with a key of {', '.join(_KEYS)}"
            )
        if key in seen:
            raise CalibrationError(f"{OPTION} {spec}: {key} given more than once")
        seen.add(key)
        values.update(_value(spec, key, value))
    try:
        return camera, CameraError(**values)
    except CalibrationError as error:
        raise CalibrationError(
            f"{OPTION} {spec}: {str(error).removeprefix('simulate: ')}"
        ) from error


def _value(spec: str, key: str, text: str) -> dict[str, float]:
    """The CameraError field(s) of one ``key=value``."""
    unit = ""
    number_text = text
    for suffix in ("%", "px"):
        if text.endswith(suffix):
            unit, number_text = suffix, text[: -len(suffix)].strip()
            break
    try:
        number = float(number_text)
    except ValueError:
        number = math.nan
    if not math.isfinite(number):
        raise CalibrationError(f"{OPTION} {spec}: {key}={text!r} is not a finite number")
    if key in ("fx", "fy"):
        if unit == "%":
            return {f"{key}_rel": number / 100.0}
        if unit == "px":
            return {f"{key}_px": number}
        raise CalibrationError(
            f"{OPTION} {spec}: {key}={text} needs a unit: {text}% (of the nominal focal "
            f"length) or {text}px"
        )
    if key in ("cx", "cy"):
        if unit == "%":
            raise CalibrationError(
                f"{OPTION} {spec}: {key} is in pixels ({number_text} or {number_text}px)"
            )
        return {key: number}
    if unit:
        raise CalibrationError(f"{OPTION} {spec}: {key} is a plain number (no unit), got {text}")
    return {key: number}
