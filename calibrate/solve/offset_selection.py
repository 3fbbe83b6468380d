"""The default offset set of a robot without a neck: what this data can tell apart.

A camera fixed to the torso turns with the IMU, so a camera-mount rotation
and the same torso rotation differ only in where they move the camera: the
torso offsets tilt the whole robot about its feet, the mount offsets turn the
camera alone. Whether a session separates them depends on its sweep. The
robot config's candidate set (``offsets: auto``, the default without neck
joints) is therefore pruned on the data:

1. the candidates that are not camera-mount offsets (torso roll/pitch and any
   neck joint's zero) are kept;
2. each mount offset, in the order yaw, roll, pitch (most to least distinct
   from the torso offsets), is added when the set stays well determined: the
   smallest singular value of the column-normalised Jacobian at x = 0 is at
   least :data:`~calibrate.solve.problem.WEAK_SINGULAR_VALUE` and no two
   offsets' design correlation reaches
   :data:`~calibrate.solve.problem.PAIR_CORRELATION_LIMIT`;
3. an offset left out is named with the reason (the offset it cannot be told
   apart from, or the weak combination).

Only the geometry of the data matters here (the Jacobian), not its noise.
The problem may be any target's :class:`~calibrate.solve.problem.Problem` (a
field problem's placement parameters are kept as the torso offsets are: they
are not candidates, and only the robot's offsets are returned).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.binding import BoundDataset, bind, robot_for_dataset
from calibrate.session.dataset import Dataset
from calibrate.solve.problem import PAIR_CORRELATION_LIMIT, WEAK_SINGULAR_VALUE, Problem
from robot_description.model import RobotModel
from robot_description.offsets import ALIASES, CAMERA_MOUNT_OFFSETS, split_camera

log = logging.getLogger(__name__)

#: Mount offsets in the order they are tried (most distinct from the torso's first).
_TRY_ORDER = ("camera_yaw", "camera_roll", "camera_pitch")

#: Builds a target's problem on a bound dataset (x = 0 for the selection), e.g.
#: ``CalibrationProblem.build``.
ProblemBuilder = Callable[[BoundDataset], Problem]


@dataclasses.dataclass(frozen=True)
class OffsetSelection:
    """The chosen offsets, and one note per candidate left out (or kept) with why;
    ``left_out``: {candidate left out: the reason}."""

    offsets: tuple[str, ...]
    notes: tuple[str, ...]
    left_out: dict[str, str] = dataclasses.field(default_factory=dict)


def _geometry(jacobian: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Smallest singular value of the column-normalised Jacobian, its right singular
    vector, and the design correlation (K, K) of ``(J^T J)^-1``."""
    norms = np.linalg.norm(jacobian, axis=0)
    scaled = jacobian / np.where(norms > 0, norms, 1.0)
    _, s, vt = np.linalg.svd(scaled, full_matrices=False)
    information = scaled.T @ scaled
    try:
        inverse = np.linalg.inv(information)
        d = np.sqrt(np.abs(np.diag(inverse)))
        correlation = inverse / np.outer(d, d)
    except np.linalg.LinAlgError:
        correlation = np.ones_like(information)
    return float(s[-1]), vt[-1], correlation


def select_offsets(problem: Problem) -> OffsetSelection:
    """Prune ``problem``'s offset set (the candidates) as the module docstring says.

    Of ``problem`` only ``offsets`` (K names) and ``jacobian(x)`` (M, K) at x = 0 are
    used; every name that is not a camera-mount offset is kept."""
    names = problem.offsets
    jacobian = problem.jacobian(np.zeros(len(names)))
    column = {name: jacobian[:, i] for i, name in enumerate(names)}

    def is_mount(name: str) -> bool:
        return ALIASES.get(name, name) in CAMERA_MOUNT_OFFSETS

    kept = [n for n in names if not is_mount(n)]
    mounts = sorted(
        (n for n in names if is_mount(n)), key=lambda n: _TRY_ORDER.index(ALIASES.get(n, n))
    )
    notes, left_out = [], {}
    for name in mounts:
        trial = [*kept, name]
        smallest, direction, correlation = _geometry(np.column_stack([column[n] for n in trial]))
        partners = np.abs(correlation[-1, :-1])
        worst = int(np.argmax(partners)) if len(partners) else 0
        if len(partners) and partners[worst] >= PAIR_CORRELATION_LIMIT:
            notes.append(
                f"{name} left out: this data cannot tell it apart from {trial[worst]} "
                f"(design correlation {partners[worst]:.3f})"
            )
        elif smallest < WEAK_SINGULAR_VALUE:
            involved = [n for n, v in zip(trial, direction, strict=True) if abs(v) > 0.3]
            notes.append(
                f"{name} left out: with it, {' + '.join(involved)} are weakly determined by "
                f"this data (singular value {smallest:.3f} < {WEAK_SINGULAR_VALUE})"
            )
        else:
            kept.append(name)
            notes.append(f"{name} kept (smallest singular value {smallest:.3f})")
            continue
        left_out[name] = notes[-1].split(": ", 1)[1]
    chosen = tuple(n for n in names if n in kept)  # the config's order
    return OffsetSelection(chosen, tuple(notes), left_out)


def model_for_dataset(
    dataset: Dataset,
    offsets: Sequence[str] | None = None,
    robot: str | Path | None = None,
    config: str | Path | None = None,
    *,
    build: ProblemBuilder,
) -> tuple[RobotModel, OffsetSelection | None]:
    """The robot model for ``dataset`` with its offset set decided.

    An explicit ``offsets`` or a config with a fixed set is used as it is
    (selection None); a candidate set (``offsets: auto``) is pruned on this
    dataset by :func:`select_offsets`, on the problem ``build`` makes of it.
    """
    model = robot_for_dataset(dataset, offsets, robot, config)
    if offsets is not None or not model.config.offsets_auto:
        return model, None
    return choose_on(dataset, model, build)


def choose_on(
    dataset: Dataset, model: RobotModel, build: ProblemBuilder
) -> tuple[RobotModel, OffsetSelection]:
    """``model`` with its candidate offsets pruned on ``dataset``'s detections (the
    problem ``build`` makes of ``dataset`` bound to ``model``)."""
    return choose_with(build(bind(dataset, model)), model)


def choose_with(problem: Problem, model: RobotModel) -> tuple[RobotModel, OffsetSelection]:
    """``model`` with its candidate offsets pruned on ``problem`` (built on ``model``:
    :func:`select_offsets`); the selection's offsets are the robot's only (a field
    problem's placement parameters dropped)."""
    selection = select_offsets(problem)
    selection = dataclasses.replace(
        selection, offsets=tuple(n for n in selection.offsets if n in model.offsets)
    )
    config = dataclasses.replace(
        model.config,
        offsets=selection.offsets,
        offsets_auto=False,
        notes=(*model.config.notes, *(f"offsets: {note}" for note in selection.notes)),
    )
    return RobotModel(config), selection


def with_held(model: RobotModel, held: Mapping[str, float]) -> RobotModel:
    """``model`` with the ``held`` offsets that are not in its set added to it: held offsets
    act on the poses (and go into the URDF) but are not estimated, e.g. a carpet
    calibration's camera_pitch that a session's choice left out (the robot model checks
    the names: one line naming a bad one). Raises when every offset is held."""
    extra = tuple(name for name in held if name not in model.offsets)
    if extra:
        model = RobotModel(model.config, (*model.offsets, *extra))
    if held and all(name in held for name in model.offsets):
        raise CalibrationError(
            f"every offset ({', '.join(model.offsets)}) is held: nothing to calibrate"
        )
    return model


def without_absent_cameras(model: RobotModel, dataset: Dataset) -> RobotModel:
    """``model`` without the mount offsets of cameras ``dataset`` has no frames of
    (the default set of a robot with several cameras: a session of some of them)."""
    if not model.config.multi_camera:
        return model
    present = {None, *dataset.camera_names}
    absent = [n for n in model.offsets if split_camera(n)[0] not in present]
    if not absent:
        return model
    log.info("offsets %s left out: the dataset has no frames of their camera", absent)
    return RobotModel(model.config, tuple(n for n in model.offsets if n not in absent))
