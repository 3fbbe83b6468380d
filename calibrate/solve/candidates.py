"""The candidate parameters a robot's model may gain beyond its offset set, and what the
data decided about each (:mod:`calibrate.assess.model_choice` decides)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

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

#: How an angle parameter is shown: degrees.
DEGREES = ("deg", 180.0 / math.pi)


@dataclass(frozen=True)
class Candidate:
    """Parameters the model may gain together: ``label`` (how the summary names them),
    ``parameters`` (the problem's names of the new columns) and ``units`` (per
    parameter: the unit shown and the factor from the problem's x to it; default
    degrees for angles)."""

    label: str
    parameters: tuple[str, ...]
    units: tuple[tuple[str, float], ...] = ()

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
    the first camera's mount yaw and pitch (a mount yaw turns the camera after the neck's
    pitch joint, a neck-yaw zero before it: they differ as soon as the neck pitches; the
    mount pitch is the neck's exactly when their axes are parallel, and the rule above
    tells); every camera's, per camera, when the robot has several; none that the model
    has. A robot without a neck chooses its mount offsets from the start (``offsets: auto``)."""
    if not has_neck:
        return []
    first = cameras[0] if len(cameras) > 1 else None
    names = []
    for mount in ("camera_yaw", "camera_pitch"):
        name = mount if first is None else f"{first}/{mount}"
        if name not in offsets:
            names.append(name)
    return [Candidate(f"the mount's {n.rsplit('_', 1)[1]} ({n})", (n,)) for n in names]
