"""A joint stream: joint positions at their own rate (dataset v2 ``joints.csv``).

The stream is what a robot's joint-state topic publishes (100 Hz or more),
independent of the camera. A frame's joints are the stream's trajectory
(:attr:`JointStream.trajectory`) at the frame's ``stamp + time_offset``: the
samples smoothed by a centred moving average over ``SMOOTHING_S`` (50 ms),
then interpolated linearly. The time derivative of that interpolant (the
slope of the segment the time falls in) is the joint velocity the calibration
uses for the derivative w.r.t. ``time_offset``, so the derivative is exact for
the model being fitted.

Why smooth: encoder readings carry noise at every sample (their resolution).
Interpolated raw, the slope between two samples is mostly that noise (0.5 mrad
at 200 Hz is 8 deg/s), the cost as a function of the time offset is jagged at
the sample spacing, and the solver stops in a jag near its start: on the
simulated 25 ms session the estimate fell 1.5 to 3 ms short. Averaged over
20 ms, a slow sweep (a planned 140 s session at 6 deg/s) still left two minima
3 ms apart (-21.6 and -24.7 ms, the wrong one 0.02 % lower); over 50 ms both
sessions come within 0.4 ms. A centred average does not delay the trajectory
(it only rounds a sweep's reversal, by ``v W / 4`` at the turning point, a few
frames per reversal).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from calibrate.exceptions import DatasetError

#: Width of the centred moving average of :attr:`JointStream.trajectory` [s].
SMOOTHING_S = 0.05


@dataclass(frozen=True, eq=False)
class JointStream:
    """Joint positions sampled over time (arrays are read-only copies).

    Attributes:
        stamps: (M,) sample times [s], strictly increasing, M >= 2.
        joints: joint name -> (M,) positions [rad or m], in column order.
    """

    stamps: np.ndarray
    joints: Mapping[str, np.ndarray]

    def __post_init__(self) -> None:
        stamps = np.array(self.stamps, dtype=float, copy=True).reshape(-1)
        if stamps.size < 2:
            raise DatasetError(f"JointStream: needs at least 2 samples, got {stamps.size}")
        if not np.all(np.isfinite(stamps)) or np.any(np.diff(stamps) <= 0):
            raise DatasetError("JointStream: stamps must be finite and strictly increasing")
        joints = {}
        for name, values in self.joints.items():
            array = np.array(values, dtype=float, copy=True)
            if array.shape != stamps.shape:
                raise DatasetError(
                    f"JointStream: joint '{name}' has shape {array.shape}, expected {stamps.shape}"
                )
            array.setflags(write=False)
            joints[str(name)] = array
        stamps.setflags(write=False)
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "joints", joints)

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    @property
    def joint_names(self) -> list[str]:
        return list(self.joints)

    @property
    def span(self) -> tuple[float, float]:
        """(first, last) stamp [s]."""
        return float(self.stamps[0]), float(self.stamps[-1])

    def outside(self, times: np.ndarray) -> np.ndarray:
        """(N,) True where a time lies outside the stream's span."""
        times = np.asarray(times, dtype=float)
        return ~((times >= self.stamps[0]) & (times <= self.stamps[-1]))

    def _segments(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Segment index k (N,), its fraction s in [0, 1] and whether the time is inside.

        A time exactly on a sample belongs to the segment that starts there (the
        last sample: the last segment); outside the span the end value is held.
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        k = np.clip(np.searchsorted(self.stamps, times, side="right") - 1, 0, len(self) - 2)
        t0, t1 = self.stamps[k], self.stamps[k + 1]
        inside = ~self.outside(times)
        s = np.clip((times - t0) / (t1 - t0), 0.0, 1.0)
        return k, s, inside

    def at(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Joint positions at ``times`` (N,) [s]: linear interpolation, ends held outside."""
        k, s, _ = self._segments(times)
        return {name: v[k] + s * (v[k + 1] - v[k]) for name, v in self.joints.items()}

    def velocity(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Time derivative of :meth:`at` at ``times`` (N,) [rad/s or m/s] (0 outside)."""
        k, _, inside = self._segments(times)
        dt = self.stamps[k + 1] - self.stamps[k]
        return {
            name: np.where(inside, (v[k + 1] - v[k]) / dt, 0.0) for name, v in self.joints.items()
        }

    def smoothed(self, window: float) -> JointStream:
        """The stream with every sample replaced by the mean of the samples within
        ``window / 2`` [s] of it (the window shrinks symmetrically at the ends)."""
        t = self.stamps
        half = np.minimum(0.5 * float(window), np.minimum(t - t[0], t[-1] - t))
        lo = np.searchsorted(t, t - half - 1e-12, side="left")
        hi = np.searchsorted(t, t + half + 1e-12, side="right")
        count = hi - lo
        joints = {}
        for name, values in self.joints.items():
            total = np.concatenate([[0.0], np.cumsum(values)])
            joints[name] = (total[hi] - total[lo]) / count
        return JointStream(t, joints)

    @cached_property
    def trajectory(self) -> JointStream:
        """What a frame's joints are interpolated on: :meth:`smoothed` over ``SMOOTHING_S``."""
        return self.smoothed(SMOOTHING_S)
