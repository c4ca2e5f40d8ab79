"""Moved to :mod:`monopick.render.viz`; this alias goes in the next release."""

from .render.viz import *  # noqa: F403
from .render.viz import mosaic, save_png

__all__ = ["mosaic", "save_png"]
