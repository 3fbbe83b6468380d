"""Numbers read from and written to files: finite checks, YAML numbers, values in messages."""

from __future__ import annotations

import math
from typing import Any


def yaml_number(value: float) -> float | str:
    """``value`` for a YAML output file: a float, or the string ``"inf"`` when it is not
    finite (an undetermined standard error), as calibration.yaml writes it."""
    return float(value) if math.isfinite(value) else "inf"


def finite_number(value: Any, limit: float = math.inf) -> float | None:
    """``value`` as a float when it is a real number (not a bool) with ``|value| <= limit``
    (finite), else None. Integers too big for a float (401 digits) are None, not an
    OverflowError."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) and abs(number) <= limit else None


def shown_value(value: Any, limit: int = 40) -> str:
    """``repr`` of a value read from a file, for messages: plain Python types (no
    ``np.float64(5.0)``), cut to ``limit`` characters (a 401-digit integer)."""
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        value = value.item()
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit // 2]}...({len(text)} characters)"
