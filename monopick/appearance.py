"""Moved to :mod:`monopick.render.appearance` (the named ranges to :mod:`monopick.render.perturbations`); this alias
goes in the next release."""

from .render.appearance import *  # noqa: F403
from .render.appearance import Appearance
from .render.perturbations import PERTURBATIONS, Perturbation, Range

__all__ = ["Appearance", "PERTURBATIONS", "Perturbation", "Range"]
