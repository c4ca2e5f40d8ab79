"""Moved to :mod:`monopick.sim.physics`; this alias goes in the next release."""

from .sim.physics import *  # noqa: F403
from .sim.physics import (
    GRASP_FRICTION_C,
    PHYSICS_BACKENDS,
    MuJoCoCPhysics,
    Physics,
    make_physics,
    make_solver,
    newton_arrays,
)

__all__ = [
    "GRASP_FRICTION_C",
    "MuJoCoCPhysics",
    "PHYSICS_BACKENDS",
    "Physics",
    "make_physics",
    "make_solver",
    "newton_arrays",
]
