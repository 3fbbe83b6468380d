"""Joint tables and the independent URDF reader the robot_description tests share."""

from __future__ import annotations

import warnings

import numpy as np
import yourdfpy

from robot_description.model import RobotModel


def random_joints(model: RobotModel, rng: np.random.Generator, n: int = 1) -> dict:
    """Joint name -> (n,) positions uniform in [-0.6, 0.6] rad for every joint of the model."""
    return {name: rng.uniform(-0.6, 0.6, n) for name in model.joint_names}


def load_yourdfpy(path) -> yourdfpy.URDF:
    """The URDF at ``path`` in yourdfpy (no meshes), the reference independent of Pinocchio."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return yourdfpy.URDF.load(
            str(path), load_meshes=False, build_scene_graph=True, load_collision_meshes=False
        )
