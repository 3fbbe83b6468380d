"""Calibrations of one robot compared: did an offset change by more than noise?

Two calibrations of the same robot differ by their statistical errors even
when nothing moved. For offset k with values ``a_k``, ``b_k`` and standard
errors ``s_a``, ``s_b`` (each calibration's reported s.e., calibration.yaml
``standard_errors_deg``, and ``standard_errors_m`` of the camera position
offsets; the sessions are independent) the change in
*combined standard errors* is

    z_k = (b_k - a_k) / sqrt(s_a^2 + s_b^2)

Whether the calibration changed is one joint test over the K offsets, with
their correlations (calibration.yaml ``covariance_deg2``; with camera position
offsets also ``covariance_m2`` and ``covariance_deg_m``): the change d (K,)
against the combined covariance C = C_a + C_b,

    D^2 = d^T C^-1 d   (chi-square with K degrees of freedom if nothing moved)

is flagged ("camera knocked?") above the chi-square quantile at the two-sided
normal tail of ``LIMIT_SE`` (3: p = 0.27 %, D^2 > 18.2 for five offsets), and
the flag names the offsets with ``|z_k| > LIMIT_SE`` (or the largest |z_k| when
the change is spread over correlated offsets). So two calibrations of an
unchanged robot are flagged in 0.27 % of comparisons, whatever K. Testing
each offset at 3 s.e. would flag 1.3 % of them with five offsets and 2.1 % with
eight (the two-camera robots). A single offset beyond 3 s.e. whose joint D^2 stays below the
quantile is shown with its z, "within noise jointly". Files without
``covariance_deg2`` (an older ipmcal) are tested without correlations, and
the output says so. The reported s.e. make these rates hold
(calibrate/assess/uncertainty.py); flags that come often on an unchanged robot mean
the standard errors are too small. Each parameter is in its own unit, degrees
or metres, in d and in C alike, so D^2 does not depend on the units (the
tables show lengths in millimetres).

A history of many calibrations is put in time order (``calibrated_at``, UTC,
written by ``ipmcal calibrate``); each calibration is compared with the one
before it (or, ``baseline=True``, with the first). :func:`drift_figure` draws
every offset over that history.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.output.summary import offset_labels
from calibrate.results import SavedCalibration
from robot_description.offsets import file_unit, is_length
from robot_description.plumbing.values import yaml_number

#: A change above this many combined standard errors is flagged.
LIMIT_SE = 3.0


class CompareError(CalibrationError):
    """Calibrations that cannot be compared (fewer than two, other robot or offsets)."""


@dataclass(frozen=True)
class OffsetChange:
    """One offset between two calibrations: old, new, change and combined s.e. in the
    offset's ``unit`` (``deg``, or ``m`` for a camera position offset), change [s.e.]."""

    offset: str
    old: float
    new: float
    change: float
    combined_se: float
    change_se: float
    flagged: bool
    #: |change_se| above the limit on its own (flagged only when the joint test is too)
    exceeds: bool = False

    @property
    def unit(self) -> str:
        return file_unit(self.offset)

    def shown(self, value: float) -> float:
        """``value`` [unit] as the tables show it: degrees, or millimetres for a length."""
        return 1000.0 * value if is_length(self.offset) else value

    @property
    def change_text(self) -> str:
        """``"+0.300 deg"`` / ``"+1.20 mm"``."""
        if is_length(self.offset):
            return f"{self.shown(self.change):+.2f} mm"
        return f"{self.change:+.3f} deg"

    def to_mapping(self) -> dict[str, Any]:
        unit = self.unit
        return {
            f"old_{unit}": self.old,
            f"new_{unit}": self.new,
            f"change_{unit}": self.change,
            f"combined_se_{unit}": yaml_number(self.combined_se),
            "change_se": yaml_number(self.change_se),
            "exceeds_limit": self.exceeds,
            "flagged": self.flagged,
        }


@dataclass(frozen=True)
class JointChange:
    """The joint test of one step: D^2 = d^T C^-1 d over the ``dof`` offsets with a finite,
    non-zero combined s.e., against ``threshold`` (the chi-square quantile at ``p_limit``).

    ``correlations``: whether both files had their covariance (else C is diagonal);
    ``exact_change``: an offset changed with a combined s.e. of 0 (noise-free data).
    """

    distance2: float
    dof: int
    p_value: float
    p_limit: float
    threshold: float
    correlations: bool
    exact_change: bool = False

    @property
    def changed(self) -> bool:
        return self.exact_change or self.distance2 > self.threshold

    def to_mapping(self) -> dict[str, Any]:
        return {
            "distance2": yaml_number(self.distance2),
            "dof": self.dof,
            "p_value": self.p_value,
            "p_limit": self.p_limit,
            "threshold": yaml_number(self.threshold),
            "correlations": self.correlations,
            "changed": self.changed,
        }

    @property
    def text(self) -> str:
        if self.dof == 0:
            return "no offset determined by both calibrations"
        return (
            f"joint test over {self.dof} offsets: D^2 {self.distance2:.1f}, p = {self.p_value:.2g} "
            f"({'below' if self.changed else 'not below'} {self.p_limit:.2g})"
            + ("" if self.correlations else "; without correlations (no covariance_deg2 in a file)")
        )


@dataclass(frozen=True)
class Step:
    """Calibration ``old`` against ``new`` (indices into the time-ordered history)."""

    old: int
    new: int
    changes: tuple[OffsetChange, ...]
    joint: JointChange | None = None

    @property
    def flagged(self) -> tuple[OffsetChange, ...]:
        return tuple(c for c in self.changes if c.flagged)

    def to_mapping(self) -> dict[str, Any]:
        return {
            "old": self.old,
            "new": self.new,
            "changes": {c.offset: c.to_mapping() for c in self.changes},
            "joint": None if self.joint is None else self.joint.to_mapping(),
            "flagged": [c.offset for c in self.flagged],
        }


def _normal_tail(z: float) -> float:
    """P(Z > z) for a standard normal Z."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def joint_change(
    old: SavedCalibration, new: SavedCalibration, limit: float = LIMIT_SE
) -> JointChange:
    """The joint test of the change from ``old`` to ``new`` (see the module doc)."""
    from scipy import stats

    # every offset in its own unit (deg, m), in the change and the covariance alike
    old_values, new_values = old.values, new.values
    old_se, new_se = old.standard_errors, new.standard_errors
    names = [n for n in old_values if 0 < math.hypot(old_se[n], new_se[n]) < math.inf]
    exact = any(
        math.hypot(old_se[n], new_se[n]) == 0 and new_values[n] != old_values[n]
        for n in old_values
    )
    p_limit = 2.0 * _normal_tail(limit)
    old_rows, new_rows = old.covariance, new.covariance
    correlations = old_rows is not None and new_rows is not None
    if not names:
        return JointChange(0.0, 0, 1.0, p_limit, math.inf, correlations, exact)
    d = np.array([new_values[n] - old_values[n] for n in names])

    def covariance(se_of: dict[str, float], rows: dict[str, dict[str, float]] | None) -> np.ndarray:
        se = np.array([se_of[n] for n in names])
        if not correlations or rows is None:
            return np.diag(se**2)
        # a held offset (s.e. 0) in one file has no row there: it adds nothing
        return np.array([[rows.get(a, {}).get(b, 0.0) for b in names] for a in names], dtype=float)

    combined = covariance(old_se, old_rows) + covariance(new_se, new_rows)
    try:
        distance2 = float(d @ np.linalg.solve(combined, d))
    except np.linalg.LinAlgError:  # singular: fall back to the diagonal
        distance2 = float(np.sum(d**2 / np.diag(combined)))
    distance2 = max(distance2, 0.0)
    k = len(names)
    return JointChange(
        distance2,
        k,
        float(stats.chi2.sf(distance2, k)),
        p_limit,
        float(stats.chi2.isf(p_limit, k)),
        correlations,
        exact,
    )


def offset_changes(
    old: SavedCalibration,
    new: SavedCalibration,
    limit: float = LIMIT_SE,
    joint: JointChange | None = None,
) -> tuple[OffsetChange, ...]:
    """Every offset's change from ``old`` to ``new`` (same offsets, in ``old``'s order).

    ``flagged``: the joint test (:func:`joint_change`) says changed and the offset
    is beyond ``limit`` s.e. on its own (or, when none is, has the largest |z|);
    ``joint``: that test when already made. An
    offset undetermined in either (infinite s.e.) has an infinite combined s.e.
    and is never flagged.
    """
    rows = []
    new_values, old_se, new_se = new.values, old.standard_errors, new.standard_errors
    for name, before in old.values.items():
        after = new_values[name]
        combined = math.hypot(old_se[name], new_se[name])
        change = after - before
        if combined > 0:
            z = change / combined
        else:  # both exact (noise-free data): any change is real
            z = 0.0 if change == 0 else math.copysign(math.inf, change)
        rows.append((name, before, after, change, combined, z))
    changed = (joint or joint_change(old, new, limit)).changed
    exceeds = [abs(r[5]) > limit for r in rows]
    largest = max(range(len(rows)), key=lambda i: abs(rows[i][5]))
    return tuple(
        OffsetChange(
            *r,
            flagged=bool(changed and (exceeds[i] or (not any(exceeds) and i == largest))),
            exceeds=bool(exceeds[i]),
        )
        for i, r in enumerate(rows)
    )


@dataclass(frozen=True)
class History:
    """Calibrations of one robot in time order and the steps between them."""

    robot: str
    calibrations: tuple[SavedCalibration, ...]
    steps: tuple[Step, ...]
    limit: float
    baseline: bool

    @property
    def flagged(self) -> tuple[tuple[Step, OffsetChange], ...]:
        return tuple((s, c) for s in self.steps for c in s.flagged)

    @property
    def changed(self) -> bool:
        return bool(self.flagged)

    @property
    def verdict(self) -> str:
        """One line: nothing changed beyond noise, or which offsets did (camera knocked?)."""
        level = f"{2.0 * _normal_tail(self.limit):.2g}"
        if not self.changed:
            alone = [
                f"{c.offset} {abs(c.change_se):.1f} s.e. from [{s.old + 1}] to [{s.new + 1}]"
                for s in self.steps
                for c in s.changes
                if c.exceeds
            ]
            return (
                f"no change beyond noise: every step's joint test is above p = {level} (the "
                f"level of {self.limit:g} combined standard errors; {len(self.calibrations)} "
                f"calibrations of {self.robot})"
                + (f"; alone beyond {self.limit:g} s.e., within noise jointly: {'; '.join(alone)}"
                   if alone else "")
            )  # fmt: skip
        parts = [
            f"{c.offset} {c.change_text} ({abs(c.change_se):.1f} s.e.) from "
            f"[{s.old + 1}] to [{s.new + 1}]"
            + (f" (joint p = {s.joint.p_value:.2g})" if s.joint is not None else "")
            for s, c in self.flagged
        ]
        return (
            f"CHANGED beyond noise (joint test below p = {level}, the level of {self.limit:g} "
            f"combined standard errors): {'; '.join(parts)}: camera knocked? (or the robot or "
            "its IMU was remounted)"
        )

    def to_mapping(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "limit_se": self.limit,
            "against": "first" if self.baseline else "previous",
            "calibrations": [c.to_mapping() for c in self.calibrations],
            "steps": [s.to_mapping() for s in self.steps],
            "changed": self.changed,
            "verdict": self.verdict,
        }


def compare_calibrations(
    calibrations: Sequence[SavedCalibration], *, limit: float = LIMIT_SE, baseline: bool = False
) -> History:
    """Order ``calibrations`` in time and compare each with the one before (or the first).

    Calibrations without ``calibrated_at`` keep the order given (all of them:
    a partial order would be a guess). Raises :class:`CompareError` for fewer
    than two, different robots or different offset sets.
    """
    if len(calibrations) < 2:
        raise CompareError(f"compare: needs two calibrations or more, got {len(calibrations)}")
    if not limit > 0:
        raise CompareError(f"compare: --limit must be > 0 standard errors, got {limit}")
    first = calibrations[0]
    for other in calibrations[1:]:
        if other.robot != first.robot:
            raise CompareError(
                f"{other.source}: robot '{other.robot}', but {first.source} is of robot "
                f"'{first.robot}'; compare calibrations of one robot"
            )
        if set(other.values) != set(first.values):
            only_first = sorted(set(first.values) - set(other.values))
            only_other = sorted(set(other.values) - set(first.values))
            raise CompareError(
                f"{other.source}: offsets {sorted(other.values)} differ from "
                f"{first.source}'s (only there: {only_first}; only here: {only_other}); "
                "calibrate both with the same --offsets"
            )
    ordered = list(calibrations)
    if all(c.calibrated_at is not None for c in ordered):
        ordered.sort(key=lambda c: c.calibrated_at)  # stable: equal times keep the order given
    steps = []
    for i, new in enumerate(ordered[1:], start=1):
        old = 0 if baseline else i - 1
        joint = joint_change(ordered[old], new, limit)
        steps.append(Step(old, i, offset_changes(ordered[old], new, limit, joint), joint))
    return History(first.robot, tuple(ordered), tuple(steps), limit, baseline)


def history_table(history: History) -> str:
    """The calibrations and, per step, every offset's change as plain text."""
    lines = [f"{len(history.calibrations)} calibrations of {history.robot}, in time order:"]
    for i, c in enumerate(history.calibrations):
        lines.append(f"  [{i + 1}] {c.time_text}  {c.source}")
    # angles only: the headings say [deg]; with lengths each name carries its unit
    labels, width, unit = offset_labels(list(history.calibrations[0].values))
    for step in history.steps:
        lines += [
            "",
            f"[{step.old + 1}] -> [{step.new + 1}]",
            f"{'offset':<{width}}{'old' + unit:>11}{'new' + unit:>11}{'change' + unit:>14}"
            f"{'comb. s.e.':>12}{'change [s.e.]':>15}",
        ]
        for c in step.changes:
            z = f"{c.change_se:+15.1f}" if math.isfinite(c.change_se) else f"{'undetermined':>15}"
            lines.append(
                f"{labels[c.offset]:<{width}}{c.shown(c.old):>11.4f}{c.shown(c.new):>11.4f}"
                f"{c.shown(c.change):>+14.4f}{c.shown(c.combined_se):>12.4f}{z}"
                + (
                    "  CHANGED: camera knocked?"
                    if c.flagged
                    else "  within noise jointly"
                    if c.exceeds
                    else ""
                )
            )
        if step.joint is not None:
            lines.append(step.joint.text)
    lines += ["", history.verdict]
    return "\n".join(lines)


def drift_figure(history: History):  # noqa: ANN201
    """A matplotlib Figure: every offset minus its first value over the history [deg],
    camera position offsets [mm].

    One panel per offset; error bars +-``limit`` s.e. of each calibration; a
    flagged step's new point in red. The x axis is the calibration time when
    every calibration has one, else the index.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    names = list(history.calibrations[0].values)
    timed = all(c.calibrated_at is not None for c in history.calibrations)
    x: list[Any] = (
        [c.calibrated_at for c in history.calibrations]
        if timed
        else list(range(1, len(history.calibrations) + 1))
    )
    flagged = {(s.new, c.offset) for s, c in history.flagged}
    figure = Figure(figsize=(8.0, 1.8 * len(names) + 0.8), layout="constrained")
    axes = figure.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, names, strict=True):
        scale = 1000.0 if is_length(name) else 1.0  # lengths [m] drawn in mm
        first = history.calibrations[0].values[name]
        y = [scale * (c.values[name] - first) for c in history.calibrations]
        bars = [
            scale * history.limit * c.standard_errors[name]
            if math.isfinite(c.standard_errors[name])
            else 0.0
            for c in history.calibrations
        ]
        ax.errorbar(x, y, yerr=bars, fmt="o-", color="tab:blue", capsize=3, lw=1, ms=4)
        red = [i for i in range(len(y)) if (i, name) in flagged]
        if red:
            label = f"changed > {history.limit:g} s.e."
            ax.plot(
                [x[i] for i in red], [y[i] for i in red], "o", color="tab:red", ms=8, label=label
            )
            ax.legend(loc="best", fontsize=8)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_ylabel(f"{name}\n[{'mm' if is_length(name) else 'deg'}]", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("calibration time (UTC)" if timed else "calibration (argument order)")
    if timed:
        from matplotlib.dates import AutoDateLocator, ConciseDateFormatter

        locator = AutoDateLocator()
        axes[-1].xaxis.set_major_locator(locator)
        axes[-1].xaxis.set_major_formatter(ConciseDateFormatter(locator))
    figure.suptitle(
        f"{history.robot}: offsets relative to the first calibration "
        f"(bars +-{history.limit:g} s.e.)",
        fontsize=10,
    )
    return figure
