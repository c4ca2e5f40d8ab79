"""Moved to :mod:`monopick.sim.buffers`; this alias goes in the next release."""

from .sim.buffers import *  # noqa: F403
from .sim.buffers import INFO_KEYS, PHASE_FLAGS, EnvBuffers

__all__ = ["EnvBuffers", "INFO_KEYS", "PHASE_FLAGS"]
