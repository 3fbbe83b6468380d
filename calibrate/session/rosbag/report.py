"""What an import did, for the terminal and ``--json``: the pairing errors, the
topics, frames and samples written."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True, eq=False)
class PairingReport:
    """How close in time each frame's image is to its samples.

    Attributes:
        joint_gap: (F,) [s] per frame, the largest over joints of the distance to
            the nearest joint state.
        imu_gap: (F,) [s] distance to the nearest IMU sample used.
        max_gap: [s] the pairing limit on either side.
        left_out: reason -> images left out (``skip_unpaired``).
    """

    joint_gap: np.ndarray
    imu_gap: np.ndarray
    max_gap: float
    left_out: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        """One or two lines for the terminal."""

        def stats(gaps: np.ndarray) -> str:
            return f"median {1e3 * np.median(gaps):.1f} ms, max {1e3 * gaps.max():.1f} ms"

        text = (
            f"pairing error (image to nearest sample): joint states {stats(self.joint_gap)}; "
            f"IMU {stats(self.imu_gap)} (limit {1e3 * self.max_gap:g} ms on both sides)"
        )
        if self.left_out:
            text += "\nleft out: " + ", ".join(
                f"{n} image(s) {reason}" for reason, n in self.left_out.items()
            )
        return text


@dataclass(frozen=True, eq=False)
class BagImport:
    """What ``import_bag`` did: topics used, frames written, pairing errors."""

    dataset_dir: Path
    bag: Path
    topics: dict[str, str]
    image_type: str
    orientation: str
    images: int
    frames: int
    pairing: PairingReport
    dropped_samples: dict[str, int]
    ignored_joints: tuple[str, ...]
    #: samples written to joints.csv (0: no joint stream, a version-1 dataset)
    joint_samples: int = 0

    def summary(self) -> str:
        """A few lines for the terminal."""
        source = {
            "field": "the Imu orientation field (orientation: frames)",
            "ekf": "raw gyro / accel through the EKF (orientation: imu, imu.csv)",
        }[self.orientation]
        lines = [
            f"bag {self.bag}: " + ", ".join(f"{role} {t}" for role, t in self.topics.items()),
            f"{self.frames} frames from {self.images} images ({self.image_type}); "
            f"orientation from {source}",
            self.pairing.summary(),
        ]
        if self.joint_samples:
            lines.append(
                f"joints.csv: {self.joint_samples} joint states (dataset v2: calibrate "
                "estimates the camera's time offset)"
            )
        dropped = {k: v for k, v in self.dropped_samples.items() if v}
        if dropped:
            lines.append(
                "samples dropped: " + ", ".join(f"{n} {what}" for what, n in dropped.items())
            )
        if self.ignored_joints:
            lines.append("ignored JointState names: " + ", ".join(self.ignored_joints))
        return "\n".join(lines)
