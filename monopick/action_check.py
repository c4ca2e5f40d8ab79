"""Moved to :mod:`monopick.sim.action_check`; this alias goes in the next release."""

from .sim.action_check import *  # noqa: F403
from .sim.action_check import ActionCheck

__all__ = ["ActionCheck"]
