"""Moved to :mod:`monopick.integrations.gym`; this alias goes in the next release."""

from .integrations.gym import *  # noqa: F403
from .integrations.gym import VARIANTS, PickStackEnv, PickStackVectorEnv, observation_space, register

__all__ = ["PickStackEnv", "PickStackVectorEnv", "VARIANTS", "observation_space", "register"]
