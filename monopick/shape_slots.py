"""Moved to :mod:`monopick.render.shape_slots`; this alias goes in the next release."""

from .render.shape_slots import *  # noqa: F403
from .render.shape_slots import RENDERED_TYPES, world_slots

__all__ = ["RENDERED_TYPES", "world_slots"]
