"""PPO learns on the real environment: a reach task (distance shaping only, state observations, short episodes)."""

import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.rl.config import TrainConfig
from monopick.rl.learner import Learner
from monopick.rl.runner import Runner

ITERATIONS = 64
WINDOW = 8
MARGIN = 0.07
"""Mean per-step reward must rise by at least this much (it starts near 0.10 with this reward gain)."""


def test_reach_reward_rises_within_a_cpu_budget():
    torch.set_num_threads(1)
    cfg = EnvConfig(
        num_envs=16,
        device="cpu",
        seed=0,
        image_size=8,
        episode_length=40,
        reward_alpha=0.5,  # shaping that reaches across the table: r_dis ~ 0.1 at the start pose
        reward_weights=(1.0, 0.0, 0.0, 0.0),
    )
    env = PickPlaceEnv(cfg)
    cfg = TrainConfig.from_flat(dict(obs_mode="state", horizon=16, num_minibatches=2, mini_epochs=4, lr=1e-3))
    runner = Runner(env, Learner.from_env(cfg, env))
    rewards = [runner.train_iteration()["episode/reward_mean"] for _ in range(ITERATIONS)]
    first = sum(rewards[:WINDOW]) / WINDOW
    last = sum(rewards[-WINDOW:]) / WINDOW
    assert last > first + MARGIN, (first, last)
