"""Where the robot stands on the field: placements a user can reproduce.

A placement is the feet centre (x, y) [m] and heading yaw [rad] in the field
frame (:mod:`calibrate.targets.field.model`), the dataset's ``placement``. The named
ones are the field's marks, facing the goal at +x:

- ``penalty_mark``: feet centre on the penalty mark in front of the +x goal;
- ``centre``: feet centre on the centre mark.

The few centimetres and degrees by which a real robot misses them are
estimated with the offsets (``place_x``, ``place_y``, ``place_yaw``,
:mod:`calibrate.targets.field.problem`).
"""

from __future__ import annotations

from calibrate.session.dataset import Placement
from calibrate.targets.field.model import FieldError, FieldModel

PLACEMENTS = ("penalty_mark", "centre")


def named_placement(field: FieldModel, name: str) -> Placement:
    """The placement ``name`` (one of :data:`PLACEMENTS`) on ``field``, facing the +x goal."""
    if name == "centre":
        return Placement(0.0, 0.0, 0.0)
    if name == "penalty_mark":
        marks = field.features[field.feature_kinds == "mark"]
        x = float(marks[:, 0].max())
        return Placement(x, 0.0, 0.0)
    raise FieldError(f"placement '{name}': unknown; valid: {', '.join(PLACEMENTS)}")
