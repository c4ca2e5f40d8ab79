"""Moved to :mod:`monopick.sim.kernel_params`; this alias goes in the next release."""

from .sim.kernel_params import *  # noqa: F403
from .sim.kernel_params import (
    control_params,
    episode_params,
    reset_params,
    reward_params,
    step_reward_bound,
    success_bonus_rate,
)

__all__ = [
    "control_params",
    "episode_params",
    "reset_params",
    "reward_params",
    "step_reward_bound",
    "success_bonus_rate",
]
