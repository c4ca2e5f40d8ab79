"""Moved to :mod:`monopick.render.camera` (:data:`RENDERERS` to :mod:`monopick.sim.config`); this alias goes in the
next release."""

from .render.camera import *  # noqa: F403
from .render.camera import (
    THIRD_PERSON_FOV_DEG,
    NewtonCamera,
    ThirdPersonView,
    WarpCamera,
    look_at,
    make_camera,
    third_person_pose,
    unpack_rgba,
)
from .sim.config import RENDERERS

__all__ = [
    "NewtonCamera",
    "RENDERERS",
    "THIRD_PERSON_FOV_DEG",
    "ThirdPersonView",
    "WarpCamera",
    "look_at",
    "make_camera",
    "third_person_pose",
    "unpack_rgba",
]
