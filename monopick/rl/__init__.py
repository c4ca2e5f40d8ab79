"""PPO learning core of monopick (pure torch: no newton / warp imports).

Modules: :mod:`.config` (PPOConfig, argparse flags, overrides), :mod:`.networks`
(actor-critic presets), :mod:`.normalize` (running mean/std), :mod:`.storage` (rollout
buffer, GAE, minibatches), :mod:`.ppo` (the learner), :mod:`.runner` (rollout collection
against the env contract documented in :mod:`.ppo`).
"""

from .config import PPOConfig, add_config_arguments, apply_overrides, config_from_args, config_to_argv
from .networks import ActorCritic
from .normalize import RunningMeanStd
from .ppo import PPO, ActOutput
from .runner import EpisodeStats, Runner, collect_rollout
from .storage import RolloutStorage, bootstrap_timeouts, compute_gae

__all__ = [
    "PPOConfig",
    "add_config_arguments",
    "apply_overrides",
    "config_from_args",
    "config_to_argv",
    "ActorCritic",
    "RunningMeanStd",
    "PPO",
    "ActOutput",
    "EpisodeStats",
    "Runner",
    "collect_rollout",
    "RolloutStorage",
    "bootstrap_timeouts",
    "compute_gae",
]
