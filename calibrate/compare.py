"""Calibrations of one robot compared: did an offset change by more than noise?

Two calibrations of the same robot differ by their statistical errors even
when nothing moved. For offset k with values ``a_k``, ``b_k`` and standard
errors ``s_a``, ``s_b`` (each calibration's reported s.e., calibration.yaml
``standard_errors_deg``; the sessions are independent) the change in
*combined standard errors* is

    z_k = (b_k - a_k) / sqrt(s_a^2 + s_b^2)

and a change with ``|z_k| > LIMIT_SE`` (3) is flagged ("camera knocked?").
The reported s.e. makes +-3 s.e. a 99.73 % interval (calibrate/uncertainty.py),
so between two sessions of an unchanged robot a flag is rare; a flag that
comes often on an unchanged robot means the standard errors are too small.

A history of many calibrations is put in time order (``calibrated_at``, UTC,
written by ``ipmcal calibrate``); each calibration is compared with the one
before it (or, ``baseline=True``, with the first). :func:`drift_figure` draws
every offset over that history.
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from calibrate.exceptions import CalibrationError
from robot_description.fileio import yaml_number

#: A change above this many combined standard errors is flagged.
LIMIT_SE = 3.0
#: The file ``ipmcal calibrate`` writes into its output directory.
CALIBRATION_FILE = "calibration.yaml"


class CompareError(CalibrationError):
    """Calibrations that cannot be compared (missing, malformed, other robot or offsets)."""


@dataclass(frozen=True)
class Calibration:
    """One calibration.yaml: where, which robot, when, offsets and s.e. [deg].

    ``standard_errors_deg`` values are ``math.inf`` for offsets the data did
    not determine; ``calibrated_at`` is None when the file has no time.
    """

    source: str
    robot: str
    calibrated_at: datetime.datetime | None
    offsets_deg: dict[str, float]
    standard_errors_deg: dict[str, float]

    @property
    def time_text(self) -> str:
        if self.calibrated_at is None:
            return "(no time)"
        return self.calibrated_at.strftime("%Y-%m-%d %H:%M:%S UTC")

    def to_mapping(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "robot": self.robot,
            "calibrated_at": None
            if self.calibrated_at is None
            else self.calibrated_at.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
            "offsets_deg": dict(self.offsets_deg),
            "standard_errors_deg": {k: yaml_number(v) for k, v in self.standard_errors_deg.items()},
        }


def calibration_file(path: str | Path) -> Path:
    """``path`` itself (a file) or ``path/calibration.yaml`` (a directory); must exist."""
    path = Path(path)
    if path.is_dir():
        inner = path / CALIBRATION_FILE
        if not inner.is_file():
            raise CompareError(
                f"{path}: no {CALIBRATION_FILE} in this directory (give a directory written "
                "by ipmcal calibrate, or a calibration.yaml)"
            )
        return inner
    if not path.exists():
        raise CompareError(f"{path}: no such file or directory")
    return path


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration directory or calibration.yaml (see :func:`calibration_from_mapping`)."""
    from robot_description.fileio import read_yaml

    file = calibration_file(path)
    return calibration_from_mapping(read_yaml(file, CompareError), str(file))


def _number(value: Any, where: str, allow_inf: bool = False) -> float:
    if allow_inf and value in ("inf", math.inf):
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CompareError(f"{where} must be a finite number, got {value!r}")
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
            raise CompareError(
                f"{where} must be an ISO 8601 time (2026-12-15T12:00:00Z), got {value!r}"
            ) from None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=datetime.UTC)
    return moment.astimezone(datetime.UTC)


def calibration_from_mapping(mapping: Any, source: str) -> Calibration:
    """A parsed calibration.yaml -> :class:`Calibration`; ``source`` names it in errors.

    Needs ``offsets_deg`` and ``standard_errors_deg`` (ipmcal calibrate writes
    both); the robot is ``robot`` (or the stem of ``robot_config.urdf`` in
    files without it), the time ``calibrated_at`` (optional).
    """
    if not isinstance(mapping, dict) or mapping.get("format") != "ipm-calibration-offsets":
        raise CompareError(
            f"{source}: not a calibration.yaml (key 'format' must be 'ipm-calibration-offsets')"
        )
    offsets = mapping.get("offsets_deg")
    if not isinstance(offsets, dict) or not offsets:
        raise CompareError(f"{source}: key 'offsets_deg' must map offset names to degrees")
    errors = mapping.get("standard_errors_deg")
    if not isinstance(errors, dict):
        raise CompareError(
            f"{source}: no key 'standard_errors_deg' (an offsets file, or a calibration.yaml "
            "of an older ipmcal): calibrate again with ipmcal calibrate to compare it"
        )
    missing = sorted(set(offsets) - set(errors))
    if missing:
        raise CompareError(f"{source}: key 'standard_errors_deg' has no value for {missing}")
    values = {str(k): _number(v, f"{source}: key 'offsets_deg.{k}'") for k, v in offsets.items()}
    se = {
        str(k): _number(errors[k], f"{source}: key 'standard_errors_deg.{k}'", allow_inf=True)
        for k in offsets
    }
    negative = [k for k, v in se.items() if v < 0]
    if negative:
        raise CompareError(f"{source}: key 'standard_errors_deg': negative for {negative}")
    robot = mapping.get("robot")
    if robot is None:
        config = mapping.get("robot_config")
        urdf = config.get("urdf") if isinstance(config, dict) else None
        robot = Path(str(urdf)).stem if urdf else None
    if not isinstance(robot, str) or not robot:
        raise CompareError(f"{source}: key 'robot' must name the robot")
    moment = _time(mapping.get("calibrated_at"), f"{source}: key 'calibrated_at'")
    return Calibration(source, robot, moment, values, se)


@dataclass(frozen=True)
class OffsetChange:
    """One offset between two calibrations: change [deg], combined s.e. [deg], change [s.e.]."""

    offset: str
    old_deg: float
    new_deg: float
    change_deg: float
    combined_se_deg: float
    change_se: float
    flagged: bool

    def to_mapping(self) -> dict[str, Any]:
        return {
            "old_deg": self.old_deg,
            "new_deg": self.new_deg,
            "change_deg": self.change_deg,
            "combined_se_deg": yaml_number(self.combined_se_deg),
            "change_se": yaml_number(self.change_se),
            "flagged": self.flagged,
        }


@dataclass(frozen=True)
class Step:
    """Calibration ``old`` against ``new`` (indices into the time-ordered history)."""

    old: int
    new: int
    changes: tuple[OffsetChange, ...]

    @property
    def flagged(self) -> tuple[OffsetChange, ...]:
        return tuple(c for c in self.changes if c.flagged)

    def to_mapping(self) -> dict[str, Any]:
        return {
            "old": self.old,
            "new": self.new,
            "changes": {c.offset: c.to_mapping() for c in self.changes},
            "flagged": [c.offset for c in self.flagged],
        }


def offset_changes(
    old: Calibration, new: Calibration, limit: float = LIMIT_SE
) -> tuple[OffsetChange, ...]:
    """Every offset's change from ``old`` to ``new`` (same offsets, in ``old``'s order).

    An offset undetermined in either (infinite s.e.) has an infinite combined
    s.e. and is never flagged.
    """
    changes = []
    for name, before in old.offsets_deg.items():
        after = new.offsets_deg[name]
        combined = math.hypot(old.standard_errors_deg[name], new.standard_errors_deg[name])
        change = after - before
        if combined > 0:
            z = change / combined
        else:  # both exact (noise-free data): any change is real
            z = 0.0 if change == 0 else math.copysign(math.inf, change)
        changes.append(OffsetChange(name, before, after, change, combined, z, bool(abs(z) > limit)))
    return tuple(changes)


@dataclass(frozen=True)
class History:
    """Calibrations of one robot in time order and the steps between them."""

    robot: str
    calibrations: tuple[Calibration, ...]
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
        if not self.changed:
            return (
                f"no offset changed by more than {self.limit:g} combined standard errors "
                f"({len(self.calibrations)} calibrations of {self.robot})"
            )
        parts = [
            f"{c.offset} {c.change_deg:+.3f} deg ({abs(c.change_se):.1f} s.e.) from "
            f"[{s.old + 1}] to [{s.new + 1}]"
            for s, c in self.flagged
        ]
        return (
            f"CHANGED beyond {self.limit:g} combined standard errors: {'; '.join(parts)}: "
            "camera knocked? (or the robot or its IMU was remounted)"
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
    calibrations: Sequence[Calibration], *, limit: float = LIMIT_SE, baseline: bool = False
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
        if set(other.offsets_deg) != set(first.offsets_deg):
            only_first = sorted(set(first.offsets_deg) - set(other.offsets_deg))
            only_other = sorted(set(other.offsets_deg) - set(first.offsets_deg))
            raise CompareError(
                f"{other.source}: offsets {sorted(other.offsets_deg)} differ from "
                f"{first.source}'s (only there: {only_first}; only here: {only_other}); "
                "calibrate both with the same --offsets"
            )
    ordered = list(calibrations)
    if all(c.calibrated_at is not None for c in ordered):
        ordered.sort(key=lambda c: c.calibrated_at)  # stable: equal times keep the order given
    steps = tuple(
        Step(
            0 if baseline else i - 1, i, offset_changes(ordered[0 if baseline else i - 1], c, limit)
        )
        for i, c in enumerate(ordered)
        if i > 0
    )
    return History(first.robot, tuple(ordered), steps, limit, baseline)


def history_table(history: History) -> str:
    """The calibrations and, per step, every offset's change as plain text."""
    lines = [f"{len(history.calibrations)} calibrations of {history.robot}, in time order:"]
    for i, c in enumerate(history.calibrations):
        lines.append(f"  [{i + 1}] {c.time_text}  {c.source}")
    for step in history.steps:
        lines += [
            "",
            f"[{step.old + 1}] -> [{step.new + 1}]",
            f"{'offset':<22}{'old [deg]':>11}{'new [deg]':>11}{'change [deg]':>14}"
            f"{'comb. s.e.':>12}{'change [s.e.]':>15}",
        ]
        for c in step.changes:
            z = f"{c.change_se:+15.1f}" if math.isfinite(c.change_se) else f"{'undetermined':>15}"
            lines.append(
                f"{c.offset:<22}{c.old_deg:>11.4f}{c.new_deg:>11.4f}{c.change_deg:>+14.4f}"
                f"{c.combined_se_deg:>12.4f}{z}"
                + ("  CHANGED: camera knocked?" if c.flagged else "")
            )
    lines += ["", history.verdict]
    return "\n".join(lines)


def drift_figure(history: History):  # noqa: ANN201
    """A matplotlib Figure: every offset minus its first value over the history [deg].

    One panel per offset; error bars +-``limit`` s.e. of each calibration; a
    flagged step's new point in red. The x axis is the calibration time when
    every calibration has one, else the index.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    names = list(history.calibrations[0].offsets_deg)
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
        first = history.calibrations[0].offsets_deg[name]
        y = [c.offsets_deg[name] - first for c in history.calibrations]
        bars = [
            history.limit * c.standard_errors_deg[name]
            if math.isfinite(c.standard_errors_deg[name])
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
        ax.set_ylabel(f"{name}\n[deg]", fontsize=9)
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
