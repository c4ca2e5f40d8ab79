"""PPO learns on the real environment: a reach task (distance shaping only, state observations, short episodes) and,
under the staged reward, carrying a grasped cube over the purple one."""

import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.rl.config import TrainConfig
from monopick.rl.learner import Learner
from monopick.rl.runner import Runner

ITERATIONS = 64
WINDOW = 8
MARGIN = 0.07
"""Mean per-step reward must rise by at least this much (it starts near 0.10 with this reward gain)."""


def metric_per_iteration(env_cfg: EnvConfig, learner: dict, metric: str, iterations: int) -> list[float]:
    """PPO on a fresh env of ``env_cfg`` with the flat learner settings ``learner``: ``metric`` of each iteration."""
    torch.set_num_threads(1)
    env = PickPlaceEnv(env_cfg)
    runner = Runner(env, Learner.from_env(TrainConfig.from_flat(learner), env))
    return [runner.train_iteration()[metric] for _ in range(iterations)]


def test_reach_reward_rises_within_a_cpu_budget():
    cfg = EnvConfig(
        num_envs=16,
        device="cpu",
        seed=0,
        renderer="none",
        episode_length=40,
        reward_alpha=0.5,  # shaping that reaches across the table: r_dis ~ 0.1 at the start pose
        reward_weights=(1.0, 0.0, 0.0, 0.0),
    )
    learner = dict(obs_mode="state", horizon=16, num_minibatches=2, mini_epochs=4, lr=1e-3)
    rewards = metric_per_iteration(cfg, learner, "episode/reward_mean", ITERATIONS)
    first = sum(rewards[:WINDOW]) / WINDOW
    last = sum(rewards[-WINDOW:]) / WINDOW
    assert last > first + MARGIN, (first, last)


CARRY_START_ARM_Q = (-1.3966, -1.844, -1.8763, -0.9374, 1.5846, 1.3607)
"""Arm joints [rad] that hold the grip site 22 cm over the table centre, hand down (the default pose, 55 cm up,
lowered along z): with a grasped start the cube hangs 7 cm above the lift & align band over a purple cube nearby."""
CARRY_ITERATIONS = 60
CARRY_RATE = 0.06
"""Lift & align rate of the grasped-start episodes over the last 20 iterations; it is 0 over the first 10, and
the calibration run (seed 0) gave 0.10-0.21 from iteration 30 on."""


def test_ppo_learns_to_carry_a_grasped_cube_over_the_purple_one_under_the_staged_reward():
    """The staged reward's order (carry pays more than reach) is what makes PPO hold the cube and bring it down
    over the purple one: with the carry stage paying less than reach, dropping the cube would pay and the rate
    stays at 0 (checked by hand against a kernel with the stages swapped)."""
    from monopick.sim.scene_spec import SceneSpec

    cfg = EnvConfig(
        num_envs=32,
        device="cpu",
        seed=0,
        renderer="none",
        policy_rate=20.0,
        episode_seconds=1.5,
        grasped_starts=0.95,
        reward="staged",
        action_speed=(0.5, 0.5, 0.5, 0.0, 0.0, 0.0),
        cube_xy_range=0.05,  # the purple cube within 5 cm of the table centre, under the hand
        min_cube_separation=0.05,
        success_settle_steps=3,
        solver_iterations=5,
        solver_ls_iterations=4,
        scene=SceneSpec(default_arm_q=CARRY_START_ARM_Q),
    )
    learner = dict(obs_mode="state", horizon=15, num_minibatches=2, mini_epochs=5, lr=1e-3, init_log_std=-1.0,
                   lr_schedule="fixed", gamma=0.95)  # fmt: skip
    rates = metric_per_iteration(cfg, learner, "episode/grasped_start_lifted_aligned_rate", CARRY_ITERATIONS)

    def mean(values):
        seen = [v for v in values if v == v]  # iterations in which no grasped-start episode ended give NaN
        return sum(seen) / len(seen)

    assert mean(rates[:10]) < 0.02 and mean(rates[-20:]) > CARRY_RATE, rates
