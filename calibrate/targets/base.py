"""The Target protocol: what a robot calibrates against, and what every target provides.

A target is a kind of thing with known geometry that the robot's camera sees:
the carpet of ArUco markers (:mod:`calibrate.targets.carpet`), the soccer
field's white lines (:mod:`calibrate.targets.field`), or any other. A dataset
names its target in ``dataset.yaml`` (``target:``, default ``carpet``);
:mod:`calibrate.registry` maps the name to the target object. The
``ipmcal`` commands (``simulate``, ``detect``, ``calibrate``, ``report``,
``demo``) take the target's own options and steps from it, and never ask which
target it is: adding a target is one folder plus one registry line.

Each step returns what the command prints: :class:`Outcome` (plain-text lines,
or the JSON object with ``--json``). ``calibrate`` is split so that the command
owns what every target shares (refusing a bad ``--out`` before any work, the
output folder that replaces the old one at once, the summary or JSON, the
implausible refusal, ``--strict``): :meth:`Target.load` reads the session,
:meth:`Target.calibrate` calibrates it into a :class:`Calibrated`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from calibrate.exceptions import ImplausibleResultError
    from calibrate.session.dataset import Dataset
    from calibrate.session.target import DatasetTarget
    from calibrate.simulation.settings import SimulationSettings
    from robot_description.model import RobotModel


@dataclass(frozen=True)
class Outcome:
    """What a command prints: ``lines`` (plain text), or ``mapping`` as JSON (``--json``)."""

    lines: tuple[str, ...] = ()
    mapping: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class SimulationRequest:
    """What ``ipmcal simulate`` asks a target to write: a session of ``robot`` with the
    true offsets ``truth`` [rad] and the session ``settings`` into ``out``.

    ``trajectory``: a plan's head trajectory to follow (None: the built-in sweep);
    ``cameras``: {name: intrinsics} of the cameras that record (None: one camera);
    ``robot_reference`` / ``config_reference``: how dataset.yaml names the robot;
    ``options``: the command line, for the target's own options.
    """

    robot: RobotModel
    truth: dict[str, float]
    settings: SimulationSettings
    out: Path
    trajectory: Any = None
    cameras: Mapping[str, Any] | None = None
    robot_reference: str | None = None
    config_reference: str | None = None
    options: argparse.Namespace = field(default_factory=argparse.Namespace)


class Session(Protocol):
    """A target's loaded dataset: the shared session (frames, cameras, IMU, joints) and
    the target's own observations."""

    @property
    def dataset(self) -> Dataset: ...


@dataclass(frozen=True, eq=False)
class Calibrated:
    """A target's calibration of a session, ready to be written and shown.

    ``record``: the target's result record (``to_mapping(dataset_path)`` is
    calibration.yaml's content, ``selfcheck`` its self-check; what
    :func:`calibrate.results.write_results` writes); ``dataset_path``: the
    dataset it names; ``report``: writes the report into a folder and returns
    report.md's path; ``summary``: the plain-text summary ``ipmcal calibrate`` prints.
    """

    record: Any
    dataset_path: str
    report: Callable[[Path], Path]
    summary: Callable[[], str]

    @property
    def mapping(self) -> dict[str, Any]:
        """calibration.yaml's content (also ``--json``)."""
        return self.record.to_mapping(self.dataset_path)

    @property
    def selfcheck_passed(self) -> bool:
        return bool(self.record.selfcheck.passed)

    @property
    def selfcheck_message(self) -> str:
        return str(self.record.selfcheck.message)

    def write(
        self, folder: Path, *, accept_implausible: bool, shown_dir: Path, report: bool
    ) -> tuple[dict[str, Path], ImplausibleResultError | None]:
        """calibration.yaml, calibrated.urdf (only when plausible or accepted) and, with
        ``report``, the report, into ``folder`` (which becomes ``shown_dir``): the files
        written, and the refusal of an implausible result (raised by the command once
        the folder is in place: an implausible result is when the report is most needed)."""
        from calibrate.exceptions import ImplausibleResultError
        from calibrate.results import write_results

        implausible: ImplausibleResultError | None = None
        try:
            written = write_results(
                self.record,
                folder,
                accept_implausible=accept_implausible,
                dataset_path=self.dataset_path,
                shown_dir=shown_dir,
            )
        except ImplausibleResultError as error:
            implausible, written = error, {}
        if report:
            written["report"] = self.report(folder)
        return written, implausible


class Target(Protocol):
    """What every calibration target provides (module doc)."""

    #: ``target:`` in dataset.yaml
    name: str
    #: what the robot sees, in a few words (``--target`` help)
    summary: str
    #: ``ipmcal simulate``'s default number of frames, and its default lean
    #: (``SimulationSettings.lean_sweep_deg``: (bow, side) [deg], None: standing)
    default_frames: int
    default_lean_deg: tuple[float, float] | None
    #: what ``simulate`` writes into ``--out`` (never an input of the command)
    simulation_files: tuple[str, ...]
    #: what ``calibrate`` writes into ``--out`` (replaced all at once on a rerun)
    calibration_outputs: tuple[str, ...]
    #: the name of its group of ``ipmcal calibrate`` options: targets that calibrate alike
    #: share one (every point target's is ``point targets``), and a group's options are
    #: refused on the datasets of targets without it
    calibrate_options: str

    def read_layout(self, root: Path, mapping: Mapping[str, Any]) -> DatasetTarget:
        """This target's part of dataset.yaml ``mapping`` (files relative to ``root``):
        its points at known positions, if it has any."""
        ...

    def layout_keys(self, dataset: Dataset) -> dict[str, Any]:
        """This target's keys of ``dataset``'s dataset.yaml (its ``target:`` is metadata)."""
        ...

    def write_layout(self, dataset: Dataset, folder: Path) -> None:
        """Write this target's files of ``dataset`` (its layout, its detections) into ``folder``."""
        ...

    def add_simulate_arguments(self, group: argparse._ArgumentGroup) -> None:
        """This target's own ``ipmcal simulate`` options."""
        ...

    def add_calibrate_arguments(self, group: argparse._ArgumentGroup) -> None:
        """The options of its ``calibrate_options`` group (added once per group)."""
        ...

    def simulate(self, request: SimulationRequest) -> Outcome:
        """Write a simulated dataset of this target (and its truth.yaml) into ``request.out``."""
        ...

    def detect(self, dataset_dir: Path, options: argparse.Namespace) -> Outcome:
        """Detect this target's features in a dataset's images; write them into it."""
        ...

    def load(self, dataset_dir: Path) -> Session:
        """Read a dataset of this target (one-line errors naming file, line or key)."""
        ...

    def calibrate(self, session: Session, options: argparse.Namespace) -> Calibrated:
        """Calibrate a loaded session with the command line's options."""
        ...

    def report(
        self, calibration_dir: Path, mapping: dict[str, Any], options: argparse.Namespace
    ) -> Outcome:
        """Rebuild the report of a saved calibration (``mapping``: its calibration.yaml)."""
        ...

    def demo(self, options: argparse.Namespace, say: Callable[[str], None]) -> Outcome:
        """Simulate, detect, calibrate and report a session of this target; ``say``
        shows each step as it starts."""
        ...
