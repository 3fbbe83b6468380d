"""The runtime mapping a robot program calls every frame: pixels -> ground points.

``GroundMapper`` holds the robot model, the camera and the calibration. Per
frame it takes the joint state (by URDF joint name) and the IMU orientation,
and maps raw pixels to the ground plane z = h in the robot's feet frame
(x forward, y left, origin between the soles on the ground; the placement
argument moves it, e.g. onto a field). Use ``height=0`` for field marks and
``height=ball_radius`` (:meth:`GroundMapper.ball`) for the ball.

Calibration comes either as offsets (``offsets={"torso_roll": 0.12, ...}``
[rad], or an offsets / calibration.yaml file) on the original URDF, or as the
calibrated URDF with no offsets: both give the same points. A calibration.yaml
that refined the camera's intrinsics (its ``intrinsics:`` key) provides them:
the mapper uses those instead of the ones given (``intrinsics`` may then be
left out) and logs one line saying so; with the calibrated URDF, load the
calibration's camera file instead (``CameraModel.from_file("calib/camera.yaml")``).

A robot with several cameras (robot config version 2) has one mapper per
camera: ``GroundMapper(robot, top_intrinsics, camera="top", config=...,
offsets="calibration.yaml")``; the joint calibration's file serves them all.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ipm.camera import CameraModel
from ipm.exceptions import IpmError
from ipm.ground import pixel_to_ground, pixels_to_ground
from ipm.refined_intrinsics import read_refined_intrinsics, refined_camera
from robot_description.kinematics import camera_pose_chain
from robot_description.model import RobotModel, quaternions_to_matrices
from robot_description.offsets import read_offsets

log = logging.getLogger(__name__)


class GroundMapper:
    """Per-frame pixel -> ground mapping for one robot and camera.

    Args:
        robot: URDF path or bundled name, or a :class:`RobotModel`.
        intrinsics: the camera model of the raw image (may be left out when the
            calibration.yaml of ``offsets`` refined this camera's intrinsics).
        camera: which of the robot's cameras (a name of its config's ``cameras``;
            needed when it has several). A :class:`CameraModel` here is taken
            as ``intrinsics``.
        config: robot config file (when ``robot`` is a path or name).
        offsets: calibration offsets [rad] by name, or the path of an offsets
            file or calibration.yaml (its refined intrinsics of this camera, if any,
            replace ``intrinsics``); default none (e.g. for a calibrated URDF).
        placement: (x [m], y [m], yaw [rad]) of the feet centre in the output frame.
    """

    def __init__(
        self,
        robot: str | Path | RobotModel,
        intrinsics: CameraModel | None = None,
        *,
        camera: str | CameraModel | None = None,
        config: str | Path | None = None,
        offsets: Mapping[str, float] | str | Path | None = None,
        placement: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        values = read_offsets(offsets) if isinstance(offsets, str | Path) else dict(offsets or {})
        if isinstance(robot, RobotModel):
            model = (
                robot
                if set(values) <= set(robot.offsets)
                else RobotModel(robot.config, list(values))
            )
        else:
            model = RobotModel.load(robot, config, offsets=list(values))
        if isinstance(camera, CameraModel):
            if intrinsics is not None:
                raise IpmError("give the intrinsics once: camera=NAME names the robot's camera")
            intrinsics, camera = camera, None
        if intrinsics is not None and not isinstance(intrinsics, CameraModel):
            raise IpmError(f"intrinsics: expected a CameraModel, got {type(intrinsics).__name__}")
        names = model.camera_names
        if camera is None and len(names) > 1:
            raise IpmError(
                f"{model.config.source}: the robot has cameras {', '.join(names)}; name one "
                "with camera=NAME"
            )
        if camera is not None and camera not in names and len(names) > 1:
            raise IpmError(f"camera {camera!r}: not a camera of the robot ({', '.join(names)})")
        self.robot = model
        #: which robot camera (index into ``robot.camera_names``)
        self.camera_index = names.index(camera) if camera in names else 0
        self.camera_name = names[self.camera_index]
        # a calibration.yaml may carry the camera's refined intrinsics
        calibration = str(offsets) if isinstance(offsets, str | Path) else None
        refined = None
        if calibration is not None:
            refined = refined_camera(
                read_refined_intrinsics(calibration), self.camera_name, len(names)
            )
        #: the intrinsics of the raw image
        self.camera: CameraModel = _intrinsics(intrinsics, refined, calibration, self.camera_name)
        #: where :attr:`camera` comes from: ``"given"``, or the calibration.yaml that refined it
        self.intrinsics_source = "given" if refined is None else calibration
        self.placement = tuple(float(v) for v in placement)
        self.offsets = np.array([values.get(name, 0.0) for name in model.offsets])

    def camera_pose(
        self, joints: Mapping[str, float], imu_quaternion: Sequence[float] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``R_world_camera`` (3, 3) and ``t_world_camera`` (3,) [m] for one frame.

        Args:
            joints: URDF joint name -> position [rad] (joints the config fixes may be missing).
            imu_quaternion: (4,) measured IMU orientation (x, y, z, w); yaw is ignored.
        """
        q = self.robot.configuration({k: [v] for k, v in joints.items()}, self.offsets)
        kinematics = self.robot.torso_kinematics(q, cameras=[self.camera_index])
        R_world_imu = quaternions_to_matrices(np.asarray(imu_quaternion, float)[None], 1)
        R, t, _ = camera_pose_chain(kinematics, R_world_imu, self.placement)
        return R[0], t[0]

    def ground_points(
        self,
        pixels: np.ndarray,
        joints: Mapping[str, float],
        imu_quaternion: Sequence[float] | np.ndarray,
        height: float | np.ndarray = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) raw pixels -> (N, 3) ground points [m] (NaN where a ray misses) and (N,) valid."""
        R, t = self.camera_pose(joints, imu_quaternion)
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        index = np.zeros(len(pixels), dtype=int)
        return pixels_to_ground(self.camera, R[None], t[None], pixels, index, height)

    def ground_point(
        self,
        pixel: Sequence[float] | np.ndarray,
        joints: Mapping[str, float],
        imu_quaternion: Sequence[float] | np.ndarray,
        height: float = 0.0,
    ) -> np.ndarray:
        """One raw pixel -> (3,) ground point [m]; raises ``RayMissesGroundError`` on a miss."""
        R, t = self.camera_pose(joints, imu_quaternion)
        return pixel_to_ground(self.camera, R, t, pixel, height)

    def ball(
        self,
        pixel: Sequence[float] | np.ndarray,
        joints: Mapping[str, float],
        imu_quaternion: Sequence[float] | np.ndarray,
        radius: float,
    ) -> np.ndarray:
        """The ball's centre (3,) [m] from the pixel of its centre: the plane z = radius."""
        return self.ground_point(pixel, joints, imu_quaternion, height=radius)


def _intrinsics(
    given: CameraModel | None, refined: CameraModel | None, source: str | None, name: str
) -> CameraModel:
    """The camera model the mapper uses: the refined one of calibration.yaml ``source``,
    else the given one; the refined one at another image size than the given is an error."""
    if refined is None:
        if given is None:
            where = f"{source} refines none of camera {name!r}" if source else "none given"
            raise IpmError(
                f"intrinsics: expected a CameraModel ({where}; CameraModel.from_file(...))"
            )
        return given
    if given is not None and (given.width, given.height) != (refined.width, refined.height):
        raise IpmError(
            f"{source}: camera {name!r} was calibrated at {refined.width}x{refined.height} px, "
            f"the intrinsics given are {given.width}x{given.height} px"
        )
    log.info(
        "camera %r: the refined intrinsics of %s (fx %.2f, fy %.2f, cx %.2f, cy %.2f px)%s",
        name, source, refined.fx, refined.fy, refined.cx, refined.cy,
        "" if given is None else ", not the ones given",
    )  # fmt: skip
    return refined
