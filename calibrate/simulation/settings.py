"""What a simulated session is made with: its settings and the default camera.

Angles are in radians unless a name ends in ``_deg``; times in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from calibrate.exceptions import CalibrationError
from calibrate.session.dataset import Placement
from calibrate.simulation.camera_error import CameraError, check_camera_errors
from calibrate.simulation.false_detections import FALSE_KINDS
from ipm.camera import CameraModel

#: The largest bow or side lean the simulator accepts [deg].
LEAN_LIMIT_DEG = 60.0


def default_camera() -> CameraModel:
    """A 640x480 kid-size robot camera, 67 deg horizontal FOV, noticeable barrel distortion."""
    return CameraModel(
        width=640,
        height=480,
        camera_matrix=np.array([[480.0, 0.0, 319.5], [0.0, 480.0, 239.5], [0.0, 0.0, 1.0]]),
        distortion_model="plumb_bob",
        distortion=np.array([-0.25, 0.08, 0.0005, -0.0003, -0.01]),
    )


@dataclass(frozen=True)
class SimulationSettings:
    """What to simulate. Angles [rad] unless named ``_deg``; times [s]."""

    n_frames: int = 600
    render: bool = False
    noise_px: float = 0.5
    false_positive_rate: float = 0.0  # fraction of all detections that are false, [0, 1)
    orientation: str = "frames"
    seed: int = 0
    frame_interval: float = 0.1
    settle_time: float = 5.0
    imu_rate: float = 200.0
    sway_deg: float = 0.4
    lean_deg: tuple[float, float] = (0.3, 1.5)  # mean torso roll, pitch
    #: The lean protocol (None: stand still): (forward bow, side lean) amplitudes [deg].
    #: During the sweep the torso bows forward 0..bow (a 17 s cosine) and leans
    #: +-side sideways (an 11 s sine), moved by the hip (or waist) joints with the
    #: feet flat: :func:`calibrate.simulation.lean.lean_joints`. It makes a yaw offset
    #: about the torso's z separable from the placement's yaw (docs/field.md).
    lean_sweep_deg: tuple[float, float] | None = None
    joint_noise: float = 0.003  # true legs/arms around the stance
    encoder_noise: float = 0.0015  # recorded vs true
    orientation_noise_deg: float = 0.05  # 'frames': per-frame error of the robot's filter
    min_side_px: float = 12.0
    placement: Placement = field(default_factory=Placement)
    false_kind: str = "random"  # one of FALSE_KINDS
    #: None: no joint stream (dataset v1, joints in frames.csv). A number [s]: a
    #: continuous sweep recorded as joints.csv at ``joint_rate``, with image stamps
    #: late by this much (the dataset's true time offset is its negative)
    latency: float | None = None
    joint_rate: float = 200.0  # [Hz] of joints.csv
    #: None: a global shutter. A number [s]: the camera's rolling-shutter readout time,
    #: the delay from exposing the first image row to the last (continuous sweeps only:
    #: ``latency`` set); each detection is seen from the pose at its own row's time
    #: (:mod:`calibrate.simulation.rolling_shutter`)
    rolling_shutter: float | None = None
    #: The true intrinsics' error (:mod:`calibrate.simulation.camera_error`): None (the
    #: dataset's camera is the true one), one CameraError for every recording camera, or
    #: {camera name: CameraError} (a one-camera dataset's camera is ``camera``). The
    #: images are made through the true camera; the dataset gets the nominal one.
    camera_error: CameraError | Mapping[str, CameraError] | None = None

    def __post_init__(self) -> None:
        check_camera_errors(self.camera_error)
        if self.latency is not None and not abs(self.latency) < 1.0:  # also refuses NaN
            raise CalibrationError(f"simulate: --latency must be within +-1 s, got {self.latency}")
        if not (math.isfinite(self.joint_rate) and self.joint_rate >= 10.0):
            raise CalibrationError(
                f"simulate: --joint-rate must be at least 10 Hz, got {self.joint_rate}"
            )
        self._check_rolling_shutter()
        if self.n_frames < 1:
            raise CalibrationError(f"simulate: --frames must be >= 1, got {self.n_frames}")
        if self.orientation not in ("frames", "imu"):
            raise CalibrationError(
                f"simulate: orientation must be 'frames' or 'imu', got {self.orientation!r}"
            )
        if not 0.0 <= self.false_positive_rate < 1.0:  # also refuses NaN
            raise CalibrationError(
                f"simulate: --false-frac must be in [0, 1), got {self.false_positive_rate}"
            )
        if self.false_kind not in FALSE_KINDS:
            raise CalibrationError(
                f"simulate: --false-kind must be one of {', '.join(FALSE_KINDS)}, "
                f"got {self.false_kind!r}"
            )
        if self.noise_px < 0:
            raise CalibrationError(f"simulate: --noise-px must be >= 0, got {self.noise_px}")
        if self.lean_sweep_deg is not None:
            bow, side = self.lean_sweep_deg
            if not (0.0 <= bow <= LEAN_LIMIT_DEG and 0.0 <= side <= LEAN_LIMIT_DEG):
                raise CalibrationError(
                    f"simulate: --lean BOW,SIDE must be within 0..{LEAN_LIMIT_DEG:g} deg each, "
                    f"got {bow:g},{side:g}"
                )

    def _check_rolling_shutter(self) -> None:
        readout = self.rolling_shutter
        if readout is None:
            return
        if self.latency is None:
            raise CalibrationError(
                "simulate: --rolling-shutter needs a continuous sweep with a joint stream: "
                "give --latency S too (0: a stream without latency)"
            )
        if not (math.isfinite(readout) and 0.0 <= readout <= self.frame_interval):
            raise CalibrationError(
                f"simulate: --rolling-shutter must be between 0 and the frame interval "
                f"({self.frame_interval:g} s), got {readout}"
            )
        if self.render:
            raise CalibrationError(
                "simulate: --rolling-shutter is simulated on projected detections; --render "
                "renders every row at once (drop one of them)"
            )
