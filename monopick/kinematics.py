"""Moved to :mod:`monopick.sim.kinematics`; this alias goes in the next release."""

from .sim.kinematics import *  # noqa: F403
from .sim.kinematics import GripKinematics, quat_to_matrix, rotation_error

__all__ = ["GripKinematics", "quat_to_matrix", "rotation_error"]
