"""Moved to :mod:`monopick.sim.env`; this alias goes in the next release."""

from .sim.env import *  # noqa: F403
from .sim.env import ACTION_DIM, PickPlaceEnv

__all__ = ["ACTION_DIM", "PickPlaceEnv"]
