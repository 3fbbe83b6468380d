"""The candidate parameters a robot's model may gain beyond its offset set, and what the
data decided about each (:mod:`calibrate.assess.model_choice` decides)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import gammaincc

from calibrate.solve.intrinsics import INTRINSIC_PARAMETERS as INTRINSIC_KINDS
from calibrate.solve.intrinsics import camera_labels, intrinsic_name
from ipm.camera import CameraModel
from robot_description.offsets import CAMERA_POSITION_OFFSETS

#: ``--model``: ``auto`` adds the candidates the data shows to the offset set; ``paper``
#: keeps the set as it is.
MODELS = ("auto", "paper")
#: A candidate is needed when its Wald p-value is below this (3.9 s.e. for one parameter:
#: a candidate on a session without its error joins in 1 of 10,000 tests when the
#: standard errors are honest; they are somewhat small with many false detections).
LEVEL = 1e-4
#: A candidate whose score test at the current fit has p at or above this is not needed
#: without a refit (the Wald test of the refit is the decision below it).
SCREEN_LEVEL = 1e-2

def chi_square_p(statistic: float, dof: int) -> float:
    """The chi-square survival function of ``statistic`` on ``dof`` degrees of freedom
    (scipy.special: scipy.stats takes 1.5 s to import); 0 for an infinite statistic."""
    if not math.isfinite(statistic):
        return 0.0
    return float(gammaincc(dof / 2.0, max(statistic, 0.0) / 2.0))


def p_text(p: float) -> str:
    """A p-value as the decisions show it."""
    return "< 1e-12" if p < 1e-12 else f"{p:.2g}"


#: How an angle parameter is shown: degrees.
DEGREES = ("deg", 180.0 / math.pi)
#: How a length is shown: millimetres (x in metres).
MILLIMETRES = ("mm", 1000.0)
#: How a focal length is shown: percent (x the relative change).
PERCENT = ("%", 100.0)


@dataclass(frozen=True)
class Candidate:
    """Parameters the model may gain together: ``label`` (how the summary names them),
    ``parameters`` (the problem's names of the new columns) and ``units`` (per
    parameter: the unit shown and the factor from the problem's x to it; default
    degrees for angles)."""

    label: str
    parameters: tuple[str, ...]
    units: tuple[tuple[str, float], ...] = ()
    #: parameters the model must have before this candidate is offered
    requires: tuple[str, ...] = ()

    def offered(self, model: Sequence[str]) -> bool:
        """Whether the candidate may be tried on a model with the parameters ``model``."""
        return all(name in model for name in self.requires)

    def shown(self, values: np.ndarray, se: np.ndarray) -> str:
        """'camera_yaw +0.412 +- 0.011 deg' for the (k,) values and their s.e. in x units."""
        units = self.units or (DEGREES,) * len(self.parameters)
        return ", ".join(
            f"{name} {factor * v:+.3g} +- {factor * s:.2g} {unit}"
            for name, v, s, (unit, factor) in zip(self.parameters, values, se, units, strict=True)
        )


@dataclass(frozen=True)
class Decision:
    """What was decided for one candidate on one model: ``added`` or not, and why;
    ``p_value`` and ``wald`` (None when it was not determinable, or its fit failed)."""

    candidate: Candidate
    added: bool
    reason: str
    p_value: float | None = None
    wald: float | None = None

    def to_mapping(self) -> dict[str, Any]:
        return {
            "parameters": list(self.candidate.parameters),
            "added": self.added,
            "reason": self.reason,
            "p_value": self.p_value,
            "wald": self.wald,
        }


@dataclass(frozen=True)
class ModelChoice:
    """The model the data chose: the ``base`` parameters, the candidates ``added`` (in
    the order they joined) and every ``decision`` (the last one per candidate)."""

    base: tuple[str, ...]
    added: tuple[Candidate, ...]
    decisions: tuple[Decision, ...]
    level: float = LEVEL

    @property
    def rejected(self) -> tuple[Decision, ...]:
        return tuple(d for d in self.decisions if not d.added)

    def lines(self) -> list[str]:
        """The summary's lines: what was added and why, what was considered and not."""
        if not self.decisions:
            return []
        out = []
        for d in self.decisions:
            verb = "added" if d.added else "not added"
            out.append(f"model: {d.candidate.label} {verb}: {d.reason}")
        return out

    def to_mapping(self) -> dict[str, Any]:
        return {
            "base": list(self.base),
            "added": [list(c.parameters) for c in self.added],
            "level": self.level,
            "decisions": {d.candidate.label: d.to_mapping() for d in self.decisions},
        }


def model_choice_from_mapping(mapping: Any, where: str) -> ModelChoice | None:
    """calibration.yaml's ``model:`` (:meth:`ModelChoice.to_mapping`) read back; None when
    the file has none. ``where`` names the key in errors (ValueError, one line)."""
    if mapping is None:
        return None
    try:
        decisions = []
        for label, item in mapping["decisions"].items():
            candidate = Candidate(str(label), tuple(str(p) for p in item["parameters"]))
            p_value, wald = item.get("p_value"), item.get("wald")
            decisions.append(
                Decision(
                    candidate,
                    bool(item["added"]),
                    str(item["reason"]),
                    None if p_value is None else float(p_value),
                    None if wald is None else float(wald),
                )
            )
        by_parameters = {d.candidate.parameters: d.candidate for d in decisions}
        added = tuple(by_parameters[tuple(str(p) for p in a)] for a in mapping["added"])
        return ModelChoice(
            tuple(str(b) for b in mapping["base"]), added, tuple(decisions), float(mapping["level"])
        )
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ValueError(f"{where}: not a model choice ({type(error).__name__}: {error})") from None


def mount_candidates(
    offsets: Sequence[str], cameras: Sequence[str], has_neck: bool
) -> list[Candidate]:
    """The camera-mount rotations a robot's model may still gain: for a robot with a neck,
    the mount yaw of every camera and the first camera's mount pitch (a mount yaw turns
    the camera after the neck's pitch joint, a neck-yaw zero before it: they differ as
    soon as the neck pitches; the mount pitch is the neck's exactly when their axes are
    parallel, and the rule above tells); per camera names when the robot has several;
    none that the model has. A robot without a neck chooses its mount offsets from the
    start (``offsets: auto``)."""
    if not has_neck:
        return []
    return [c for camera in range(len(cameras)) for c in _mounts(offsets, cameras, camera)]


def _mounts(offsets: Sequence[str], cameras: Sequence[str], camera: int) -> list[Candidate]:
    """Camera ``camera``'s mount candidates: its yaw, and the pitch of the first camera."""
    several = len(cameras) > 1
    mounts = ("camera_yaw", "camera_pitch") if camera == 0 else ("camera_yaw",)
    names = [f"{cameras[camera]}/{m}" if several else m for m in mounts]
    return [
        Candidate(f"the mount's {n.rsplit('_', 1)[1]} ({n})", (n,))
        for n in names
        if n not in offsets
    ]


def model_candidates(
    offsets: Sequence[str],
    cameras: Sequence[str],
    models: Sequence[CameraModel | None],
    *,
    mounts: bool,
    has_neck: bool,
    position: bool = True,
) -> list[Candidate]:
    """Every candidate of a robot with the cameras ``cameras`` (their dataset models
    ``models``; None: no frames, no candidates) and the offset set ``offsets``, camera
    by camera: the mount yaw (and the first camera's mount pitch, :func:`mount_candidates`;
    with ``mounts`` and a neck), the focal length (fx, fy together), the principal
    point (cx, cy), the camera position (x, y, z: a length on the camera's mount) and,
    once the focal length is in the model, the radial distortion (k1, k2). ``position``
    False leaves the camera position out."""
    labels = camera_labels(cameras)
    several = len(cameras) > 1
    out: list[Candidate] = []
    for c, model in enumerate(models):
        if model is None:
            continue
        if mounts and has_neck:
            out += _mounts(offsets, cameras, c)
        focal, principal, radial = _intrinsic_candidates(labels[c], model)
        out += [focal, principal]
        names = tuple(f"{cameras[c]}/{n}" if several else n for n in CAMERA_POSITION_OFFSETS)
        if position and not any(n in offsets for n in names):
            label = f"the camera position ({', '.join(names)})"
            out.append(Candidate(label, names, (MILLIMETRES,) * 3))
        out.append(radial)
    return out


def _intrinsic_candidates(label: str, model: CameraModel) -> list[Candidate]:
    """One camera's intrinsic candidates (names of :mod:`calibrate.solve.intrinsics`)."""
    focal = (intrinsic_name(label, "fx"), intrinsic_name(label, "fy"))
    principal = (intrinsic_name(label, "cx"), intrinsic_name(label, "cy"))
    radial = (intrinsic_name(label, "k1"), intrinsic_name(label, "k2"))
    pixels = (("px", float(model.fx)), ("px", float(model.fy)))
    return [
        Candidate(f"the focal length ({', '.join(focal)})", focal, (PERCENT, PERCENT)),
        Candidate(f"the principal point ({', '.join(principal)})", principal, pixels),
        Candidate(
            f"the radial distortion ({', '.join(radial)})", radial, (("", 1.0), ("", 1.0)),
            requires=focal,
        ),  # fmt: skip
    ]


def intrinsic_candidate(candidate: Candidate) -> bool:
    """Whether ``candidate``'s parameters are camera intrinsics (not offsets)."""
    return all(name.rpartition("/")[2] in INTRINSIC_KINDS for name in candidate.parameters)
