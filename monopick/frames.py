"""Moved to :mod:`monopick.sim.frames`; this alias goes in the next release."""

from .sim.frames import *  # noqa: F403
from .sim.frames import FrameHistory, FrameStack

__all__ = ["FrameHistory", "FrameStack"]
