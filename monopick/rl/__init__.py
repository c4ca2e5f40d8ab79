"""The learning core of monopick (pure torch: no newton / warp imports).

Modules: :mod:`.config` (settings per concern, flags), :mod:`.networks` (actor-critic presets), :mod:`.normalize`
(running mean / std), :mod:`.learner` (networks, optimiser, normalisers, RNGs: what both algorithms train),
:mod:`.losses` (PPO's formulas), :mod:`.augment` (image shifts), :mod:`.storage` (rollout buffer, GAE, minibatches),
:mod:`.ppo` (the PPO update), :mod:`.runner` (PPO's rollout collection and episode statistics), :mod:`.starts`
(expert starts), :mod:`.dagger` (DAgger on a teacher), :mod:`.distributed` (data-parallel ranks).
"""

from .config import TrainConfig
from .learner import ActOutput, Learner
from .ppo import PPO
from .runner import EpisodeStats, Runner, collect_rollout
from .storage import RolloutStorage, bootstrap_timeouts, compute_gae

__all__ = [
    "TrainConfig",
    "Learner",
    "ActOutput",
    "PPO",
    "EpisodeStats",
    "Runner",
    "collect_rollout",
    "RolloutStorage",
    "bootstrap_timeouts",
    "compute_gae",
]
