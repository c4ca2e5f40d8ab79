"""Moved to :mod:`monopick.sim.video`; this alias goes in the next release."""

from .sim.video import *  # noqa: F403
from .sim.video import SUFFIXES, EpisodeVideo, Policy, WatchClips

__all__ = ["EpisodeVideo", "Policy", "SUFFIXES", "WatchClips"]
