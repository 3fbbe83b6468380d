"""Does the model fit the data? Structure left in the residuals, and what it points to.

A model that lacks one of the robot's errors leaves a pattern in the residuals
at its best fit, where a complete model leaves noise. On the outlier rule's
inliers at the solution within :data:`GROSS_SIGMAS` robust sigmas (a false
detection the rule keeps is no pattern of the model), the reprojection residuals [px] (the true marker
centre projected minus the detected pixel) and the ground residuals [m] are
tested for four patterns, each with its likely missing parameter:

- **radial**: the residual along the image radius grows from the image centre
  to the corners -> the distortion or the focal length (the intrinsics);
- **shift**: the residuals have a mean in the image -> the principal point or a
  mount rotation of the camera;
- **neck pitch**: the residuals change with the neck's pitch -> the camera's
  mount yaw or pitch (a rotation after the pitch joint) or its position on the head;
- **distance**: the ground residual along the line of sight grows with the
  distance -> the camera's height (its position) or the focal length.

Each pattern is a mean difference (or a slope) with a standard error clustered
by robot state (the detections of one image share its encoder and IMU errors),
flagged beyond :data:`LIMIT_SE` standard errors and :data:`MIN_EFFECT_PX` pixels
(a pattern the noise cannot make, and big enough to matter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.solve.fit import PointFit

#: A pattern is structure beyond this many (cluster-robust) standard errors.
LIMIT_SE = 5.0
#: ... and at least this large [px] (radial, shift, neck pitch) or [cm] (distance).
MIN_EFFECT_PX = 0.3
MIN_EFFECT_CM = 0.3
#: Detections beyond this many robust sigmas of the fit are left out of the patterns.
GROSS_SIGMAS = 5.0
#: The outer and inner radius bins: beyond and within these fractions of the largest radius.
OUTER, INNER = 0.6, 0.3


@dataclass(frozen=True)
class Pattern:
    """One tested pattern: ``name``, its ``effect`` (``unit``) with its standard error, and
    the parameter it points to (``likely``)."""

    name: str
    effect: float
    standard_error: float
    unit: str
    likely: str

    @property
    def z(self) -> float:
        return abs(self.effect) / self.standard_error if self.standard_error > 0 else math.inf

    @property
    def minimum(self) -> float:
        return MIN_EFFECT_CM if self.unit == "cm" else MIN_EFFECT_PX

    @property
    def found(self) -> bool:
        return self.z > LIMIT_SE and abs(self.effect) >= self.minimum

    def text(self) -> str:
        return f"{self.name} {self.effect:+.2f} {self.unit} ({self.z:.0f} s.e.): {self.likely}?"


@dataclass(frozen=True)
class Adequacy:
    """The patterns tested on a fit and those found (the model misses something)."""

    patterns: tuple[Pattern, ...]

    @property
    def found(self) -> tuple[Pattern, ...]:
        return tuple(p for p in self.patterns if p.found)

    @property
    def adequate(self) -> bool:
        return not self.found

    @property
    def message(self) -> str:
        """One line: the model fits the data, or the structure left and its likely cause."""
        if self.adequate:
            return "model adequacy: no structure left in the residuals (radius, shift, neck pitch, distance)"
        return "WARNING: structure left in the residuals: " + "; ".join(
            p.text() for p in self.found
        )

    @property
    def causes(self) -> tuple[str, ...]:
        """The self-check's likely causes, one per pattern found."""
        return tuple(
            f"a parameter the model lacks ({p.name} {p.effect:+.2f} {p.unit}: {p.likely})"
            for p in self.found
        )

    def to_mapping(self) -> dict[str, Any]:
        return {
            "adequate": self.adequate,
            "message": self.message,
            "patterns": {
                p.name: {"effect": p.effect, "standard_error": p.standard_error, "unit": p.unit,
                         "found": p.found}
                for p in self.patterns
            },
        }  # fmt: skip


def model_adequacy(fit: PointFit) -> Adequacy:
    """The four patterns of the module doc on ``fit``'s statistics problem at its solution."""
    problem, x = fit.problem, fit.result.x
    pixels = problem.pixels
    image = problem.with_residual("image").residuals(x).reshape(-1, 2)  # [px]
    ground = (
        problem.residuals(x).reshape(-1, 2)
        if problem.residual_kind == "ground"
        else (problem.with_residual("ground").residuals(x).reshape(-1, 2))
    )
    valid = np.all(np.abs(image) < 1e3, axis=1) & np.all(np.abs(ground) < 5.0, axis=1)
    valid &= _not_gross(image, valid)
    clusters = problem.pose_index if problem.state is None else problem.state
    patterns = [
        *_radial(problem, pixels, image, valid, clusters),
        *_shift(image, valid, clusters),
        *_neck_pitch(fit, image, valid, clusters),
        *_distance(problem, ground, valid, clusters),
    ]
    return Adequacy(tuple(patterns))


def _not_gross(image: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(N,) the detections within :data:`GROSS_SIGMAS` robust sigmas (1.4826 MAD per image
    axis) of the fit: false detections the rule keeps (a wrong id near its true marker) are
    no pattern of the model, and the robust fit gives them no weight either."""
    keep = np.zeros(len(image), bool)
    if valid.sum() < 10:
        return keep
    centre = np.median(image[valid], axis=0)
    sigma = 1.4826 * np.median(np.abs(image[valid] - centre), axis=0)
    keep[valid] = np.all(
        np.abs(image[valid] - centre) <= GROSS_SIGMAS * np.maximum(sigma, 1e-9), axis=1
    )
    return keep


def _clustered_mean(values: np.ndarray, clusters: np.ndarray) -> tuple[float, float]:
    """The mean of ``values`` (n,) and its standard error clustered by ``clusters`` (n,)."""
    n = len(values)
    if n < 2:
        return 0.0, math.inf
    mean = float(values.mean())
    _, index = np.unique(clusters, return_inverse=True)
    sums = np.bincount(index, weights=values - mean)
    g = len(sums)
    if g < 2:
        return mean, math.inf
    se = math.sqrt(float(np.sum(sums**2)) * g / (g - 1)) / n
    return mean, se


def _difference(
    values: np.ndarray, a: np.ndarray, b: np.ndarray, clusters: np.ndarray
) -> tuple[float, float]:
    """mean(values[a]) - mean(values[b]) and its clustered standard error (the two means'
    errors of one cluster correlate: their difference is taken per detection)."""
    na, nb = int(a.sum()), int(b.sum())
    if na < 10 or nb < 10:
        return 0.0, math.inf
    contribution = np.where(a, values / na, 0.0) - np.where(b, values / nb, 0.0)
    keep = a | b
    effect = float(contribution[keep].sum())
    mean_a, mean_b = values[a].mean(), values[b].mean()
    centred = np.where(a, (values - mean_a) / na, 0.0) - np.where(b, (values - mean_b) / nb, 0.0)
    _, index = np.unique(clusters[keep], return_inverse=True)
    sums = np.bincount(index, weights=centred[keep])
    g = len(sums)
    se = math.sqrt(float(np.sum(sums**2)) * g / max(g - 1, 1))
    return effect, se


def _slope(values: np.ndarray, regressor: np.ndarray, clusters: np.ndarray) -> tuple[float, float]:
    """The least-squares slope of ``values`` on ``regressor`` and its clustered s.e."""
    r = regressor - regressor.mean()
    denominator = float(r @ r)
    if len(values) < 10 or denominator <= 0:
        return 0.0, math.inf
    slope = float(r @ (values - values.mean())) / denominator
    residual = values - values.mean() - slope * r
    _, index = np.unique(clusters, return_inverse=True)
    scores = np.bincount(index, weights=r * residual)
    g = len(scores)
    se = math.sqrt(float(np.sum(scores**2)) * g / max(g - 1, 1)) / denominator
    return slope, se


def _radial(problem, pixels, image, valid, clusters) -> list[Pattern]:  # noqa: ANN001
    """Per camera: the radial residual at the image's outer radii minus at its inner ones."""
    patterns = []
    for c, model in enumerate(problem.camera_models):
        rows = valid & (problem.camera_index == c)
        if rows.sum() < 50:
            continue
        centre = model.camera_matrix[:2, 2]
        offset = pixels[rows] - centre
        radius = np.linalg.norm(offset, axis=1)
        largest = math.hypot(model.width / 2, model.height / 2)
        unit = offset / np.maximum(radius, 1e-9)[:, None]
        radial = np.einsum("ni,ni->n", image[rows], unit)
        outer, inner = radius > OUTER * largest, radius < INNER * largest
        effect, se = _difference(radial, outer, inner, clusters[rows])
        name = (
            "radial" if len(problem.camera_models) == 1 else f"radial ({problem.camera_names[c]})"
        )
        patterns.append(Pattern(name, effect, se, "px", "distortion or focal length"))
    return patterns


def _shift(image, valid, clusters) -> list[Pattern]:  # noqa: ANN001
    """The mean residual in the image's columns and rows."""
    out = []
    for axis, name in ((0, "shift u"), (1, "shift v")):
        effect, se = _clustered_mean(image[valid, axis], clusters[valid])
        out.append(
            Pattern(name, effect, se, "px", "principal point or the camera's mount rotation")
        )
    return out


def _neck_pitch(fit, image, valid, clusters) -> list[Pattern]:  # noqa: ANN001
    """The image columns' and rows' residuals against the neck's pitch (a robot with a neck
    pitch joint): a mount rotation after the pitch joint turns with it."""
    problem = fit.problem
    joint = problem.bound.robot.config.neck_pitch_joint
    bound = problem.bound
    joints = bound.joints if bound.joints is not None else bound.dataset.frames.joints
    if joint is None or joint not in joints:
        return []
    pitch = np.asarray(joints[joint])[problem.pose_index]
    if float(np.ptp(pitch[valid])) < math.radians(10.0):
        return []
    span = math.radians(30.0)  # the effect over a 30 deg range of neck pitch
    out = []
    for axis, name in ((0, "neck pitch u"), (1, "neck pitch v")):
        slope, se = _slope(image[valid, axis], pitch[valid], clusters[valid])
        out.append(
            Pattern(
                name,
                slope * span,
                se * span,
                "px",
                "the camera's mount yaw or pitch, or its position on the head",
            )  # fmt: skip
        )
    return out


def _distance(problem, ground, valid, clusters) -> list[Pattern]:  # noqa: ANN001
    """The ground residual along the line of sight from the feet, far minus near [cm]."""
    placement = problem.bound.dataset.placement
    delta = problem.targets - (placement.x, placement.y)
    distance = np.linalg.norm(delta, axis=1)
    along = np.einsum("ni,ni->n", ground, delta / np.maximum(distance, 1e-9)[:, None])
    near = valid & (distance < np.quantile(distance[valid], 0.3))
    far = valid & (distance > np.quantile(distance[valid], 0.7))
    effect, se = _difference(100.0 * along, far, near, clusters)
    return [Pattern("distance", effect, se, "cm", "the camera's height or the focal length")]
