"""Moved to :mod:`monopick.training.expert`; this alias goes in the next release."""

from .training.expert import *  # noqa: F403
from .training.expert import ExpertConfig, ScriptedExpert, downward_grip, yaw_of

__all__ = ["ExpertConfig", "ScriptedExpert", "downward_grip", "yaw_of"]
