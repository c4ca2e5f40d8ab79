"""Moved to :mod:`monopick.render.raycaster`; this alias goes in the next release."""

from .render.raycaster import *  # noqa: F403
from .render.raycaster import RayCastCamera, tile_divides

__all__ = ["RayCastCamera", "tile_divides"]
