"""The rolling shutter: each image row exposed later than the one above it.

A camera with a rolling shutter reads its rows out one after the other over
its readout time ``r`` [s] (tens of ms for a webcam or the NAO's camera), so
the line time is ``r / height``. A detection at raw pixel row ``v`` of a frame
stamped ``stamp`` is exposed at

    stamp + time_offset + (r / height) * (v - (height - 1) / 2)

(:func:`row_delay`). The reference row is the image centre, ``(height - 1) / 2``:
the time offset is then the frame's mean exposure, which is what a time offset
estimated without the rolling shutter measures, so the two estimates agree.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: The name of a camera's readout time [s] in a problem's parameter vector (with several
#: cameras ``<camera>/readout_time``).
READOUT = "readout_time"


def row_delay(v: np.ndarray, height: int | np.ndarray, readout: float | np.ndarray) -> np.ndarray:
    """(N,) [s] how much later than the image centre's row the raw pixel rows ``v`` (N,)
    [px] are exposed by a camera ``height`` rows high reading out in ``readout`` [s]
    (scalars or (N,) each)."""
    height = np.asarray(height, dtype=float)
    return np.asarray(readout, dtype=float) / height * (np.asarray(v, float) - 0.5 * (height - 1.0))


def readout_names(camera_names: Sequence[str]) -> tuple[str, ...]:
    """The readout parameters of the cameras ``camera_names``: ``readout_time`` for one
    camera, ``<camera>/readout_time`` for each of several."""
    if len(camera_names) == 1:
        return (READOUT,)
    return tuple(f"{name}/{READOUT}" for name in camera_names)

