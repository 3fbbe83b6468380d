"""The refined intrinsics of a calibration: calibration.yaml's ``intrinsics:`` key and the
camera_info file of each refined camera.

A calibration that refines a camera's intrinsics writes them (docs/ipm-model.md,
"Intrinsics refinement"):

- in calibration.yaml, ``intrinsics:`` maps each refined camera's name (``camera``
  for a one-camera dataset) to the keys of a dataset's camera entry (``width``,
  ``height``, ``camera_matrix``, ``distortion_model``, ``distortion_coefficients``:
  :meth:`CameraModel.to_mapping`); the key is absent when nothing was refined;
- as a ROS camera_info YAML per refined camera beside the calibrated URDF
  (:func:`camera_info_files`).

This module reads and writes the key and names the files; the robot's side
(:class:`ipm.GroundMapper`) and the calibration's (``calibrate.results``) share it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from ipm.camera import CameraModel
from ipm.exceptions import CameraModelError
from robot_description.config import SINGLE_CAMERA
from robot_description.plumbing.safe_yaml import read_yaml

#: calibration.yaml's key of the refined intrinsics.
INTRINSICS_KEY = "intrinsics"
#: The camera_info file of a one-camera calibration's camera (named ``camera``).
CAMERA_INFO_FILE = "camera.yaml"
#: The camera_info file of camera ``name`` otherwise.
CAMERA_INFO_PATTERN = "camera_{name}.yaml"


def intrinsics_mapping(cameras: Mapping[str, CameraModel]) -> dict[str, dict[str, Any]]:
    """calibration.yaml's ``intrinsics:`` value: camera name -> its camera entry's keys
    (plain numbers, an exact round trip)."""
    return {name: camera.to_mapping() for name, camera in cameras.items()}


def intrinsics_from_mapping(
    mapping: Any, source: str, error: Callable[[str], Exception] = CameraModelError
) -> dict[str, CameraModel]:
    """The refined intrinsics of a parsed calibration.yaml (``source`` names it): camera
    name -> :class:`CameraModel`; empty when ``intrinsics:`` is absent (nothing was
    refined, or an offsets file). A malformed entry raises ``error`` (one line naming
    ``source``, the key and the camera)."""
    if not isinstance(mapping, Mapping) or mapping.get(INTRINSICS_KEY) is None:
        return {}
    entries = mapping[INTRINSICS_KEY]
    if not isinstance(entries, Mapping) or not entries:
        raise error(
            f"{source}: key '{INTRINSICS_KEY}' must map camera names to intrinsics (width, "
            "height, camera_matrix, distortion_model, distortion_coefficients)"
        )
    cameras: dict[str, CameraModel] = {}
    for name, entry in entries.items():
        where = f"{source}: key '{INTRINSICS_KEY}.{name}'"
        if not isinstance(name, str) or not isinstance(entry, Mapping):
            raise error(f"{where} must map a camera name to its intrinsics")
        try:
            cameras[name] = CameraModel.from_mapping(entry, where)
        except CameraModelError as exc:
            raise error(str(exc)) from None
    return cameras


def read_refined_intrinsics(path: str | Path) -> dict[str, CameraModel]:
    """The refined intrinsics of calibration.yaml ``path`` (camera name -> intrinsics;
    empty when it refines none, or for an offsets file). ``CameraModelError`` on a
    file that cannot be read or a malformed entry."""
    return intrinsics_from_mapping(read_yaml(Path(path), CameraModelError), str(path))


def camera_info_files(names: Iterable[str]) -> dict[str, str]:
    """The camera_info file name of each refined camera: ``camera.yaml`` for a one-camera
    calibration's camera (named ``camera``), ``camera_<name>.yaml`` otherwise."""
    names = list(names)
    if names == [SINGLE_CAMERA]:
        return {SINGLE_CAMERA: CAMERA_INFO_FILE}
    return {name: CAMERA_INFO_PATTERN.format(name=name) for name in names}


def refined_camera(
    refined: Mapping[str, CameraModel], name: str, cameras: int
) -> CameraModel | None:
    """The refined intrinsics of camera ``name`` of a robot or dataset with ``cameras``
    cameras: the entry of that name; with one camera, a one-camera calibration's entry
    (``camera``) whatever the camera's name (as a one-camera dataset and robot pair);
    None when the calibration refines no intrinsics of this camera."""
    if name in refined:
        return refined[name]
    if cameras == 1 and list(refined) == [SINGLE_CAMERA]:
        return refined[SINGLE_CAMERA]
    return None
