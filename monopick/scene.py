"""Moved to :mod:`monopick.sim.scene` (:class:`SceneSpec` to :mod:`monopick.sim.scene_spec`); this alias goes in the
next release."""

from .sim.scene import *  # noqa: F403
from .sim.scene import (
    ARM_JOINTS,
    FINGER_JOINTS,
    ROBOT_URDF,
    SceneIndex,
    SceneSpec,
    build_scene,
    default_joint_q,
    robot_urdf_path,
)

__all__ = [
    "ARM_JOINTS",
    "FINGER_JOINTS",
    "ROBOT_URDF",
    "SceneIndex",
    "SceneSpec",
    "build_scene",
    "default_joint_q",
    "robot_urdf_path",
]
