"""Moved to :mod:`monopick.sim.config`; this alias goes in the next release."""

from .sim.config import *  # noqa: F403
from .sim.config import (
    MAX_IMAGE_SIZE,
    EnvConfig,
    merge_env_settings,
    parse_env_setting,
    resolve_device,
    scene_from_dict,
    scene_overrides,
)

__all__ = [
    "EnvConfig",
    "MAX_IMAGE_SIZE",
    "merge_env_settings",
    "parse_env_setting",
    "resolve_device",
    "scene_from_dict",
    "scene_overrides",
]
