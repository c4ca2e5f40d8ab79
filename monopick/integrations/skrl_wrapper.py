"""skrl 2.x on :class:`monopick.PickPlaceEnv`: its torch ``Wrapper`` contract, models, and a command.

    python -m monopick.integrations.skrl_wrapper --num-envs 64 --timesteps 3200 --device cpu --out runs/skrl

:class:`SkrlWrapper` gives skrl flat observations (N, 23), the privileged state, and the same state as the critic's
``state()``; rewards and flags as (N, 1). One copy per step: skrl records ``observations`` and
``next_observations`` of a step together, and the env rewrites its buffers in place, so the wrapper hands out a
copy of the state (rewards and flags are views of the env's tensors). Actions come as float32 tensors on the env's
device (skrl's unclipped Gaussian samples: the env clips them).

Time-outs: skrl 2.x's PPO with ``time_limit_bootstrap`` adds ``gamma * V(next_observations)`` to a truncated step's
reward. Finished worlds reset inside the step, and skrl reads the next step's observation from the same tensors, so
``next_observations`` of a timed-out world is its *next* episode's first observation, not its last: the bootstrap
uses the value of a start pose. :func:`paper_agent` keeps it on (Isaac Lab's skrl configurations do the same); the
project's own PPO bootstraps with the value of the step's own observation instead (rl_games' way).

Episode rates: skrl averages the scalars of ``infos["episode"]`` over the steps that carry them, so the wrapper
counts the outcomes of ended episodes on the device and hands out, every ``log_every`` steps in which episodes
ended, the share of those episodes that grasped, lifted and aligned, and stacked (a per-step rate would count the
many steps in which no episode ends as 0).

:func:`paper_agent` builds skrl's PPO with the paper's settings where skrl has them: MLP 256-128-64 ELU for policy
and value, a state-independent log-std, and :class:`~monopick.rl.config.TrainConfig`'s defaults read from there
(initial log-std, horizon, epochs and minibatches, gamma, lambda, lr with skrl's KL-adaptive scheduler, clip (ratio
and value), entropy, value loss scale (half ``value_coef``: rl_games' critic loss carries a factor 0.5), grad norm),
with running standardisation of observations and values.
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium
import numpy as np
import torch
import warp as wp
from skrl.envs.wrappers.torch import Wrapper
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from torch import nn

from ..kernels.observe import STATE_DIM
from ..rl.config import TrainConfig, UpdateConfig
from ..sim.buffers import PHASE_FLAGS
from ..sim.config import EnvConfig, resolve_device
from ..sim.env import ACTION_DIM, PickPlaceEnv


class SkrlWrapper(Wrapper):
    """skrl's torch ``Wrapper`` over a :class:`PickPlaceEnv` (module doc)."""

    def __init__(self, env: PickPlaceEnv, log_every: int = 32) -> None:
        super().__init__(env)
        self.log_every = log_every
        self._steps = 0
        self._outcomes = torch.zeros(len(PHASE_FLAGS) + 1, device=env.device)  # ended episodes, then each flag
        self._observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)
        self._action_space = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._state: torch.Tensor | None = None

    @property
    def observation_space(self) -> gymnasium.Space:
        return self._observation_space

    @property
    def state_space(self) -> gymnasium.Space:
        return self._observation_space

    @property
    def action_space(self) -> gymnasium.Space:
        return self._action_space

    def reset(self) -> tuple[torch.Tensor, dict[str, Any]]:
        self._state = self._env.reset()["state"].clone()
        return self._state, {}

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, Any]:
        obs, reward, terminated, truncated, info = self._env.step(actions.contiguous())
        self._state = obs["state"].clone()
        ended = terminated | truncated
        self._outcomes += torch.stack([ended.sum(), *((info[k] & ended).sum() for k in PHASE_FLAGS)])
        self._steps += 1
        infos = dict(info)
        if self._steps % self.log_every == 0 and self._outcomes[0] > 0:  # one host sync per log_every steps
            count = self._outcomes[0]
            infos["episode"] = {f"{k}_rate": self._outcomes[1 + i] / count for i, k in enumerate(PHASE_FLAGS)}
            self._outcomes.zero_()
        return self._state, reward.view(-1, 1), terminated.view(-1, 1), truncated.view(-1, 1), infos

    def state(self) -> torch.Tensor | None:
        return self._state

    def render(self, *args: Any, **kwargs: Any) -> None:
        return None

    def close(self) -> None:
        return None


def _mlp(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, 256), nn.ELU(), nn.Linear(256, 128), nn.ELU(), nn.Linear(128, 64), nn.ELU(),
        nn.Linear(64, outputs),
    )  # fmt: skip


class Policy(GaussianMixin, Model):
    """Gaussian policy: MLP mean, state-independent learned log-std (initially ``init_log_std``)."""

    def __init__(
        self, observation_space: Any, state_space: Any, action_space: Any, device: Any, init_log_std: float
    ) -> None:
        Model.__init__(
            self, observation_space=observation_space, state_space=state_space, action_space=action_space, device=device
        )
        GaussianMixin.__init__(
            self, clip_actions=False, clip_log_std=True, min_log_std=-20, max_log_std=2, role="policy"
        )
        self.net = _mlp(self.num_observations, self.num_actions)
        self.log_std_parameter = nn.Parameter(torch.full((self.num_actions,), init_log_std))

    def compute(self, inputs: dict[str, torch.Tensor], role: str = "") -> tuple[torch.Tensor, dict[str, Any]]:
        return self.net(inputs["observations"]), {"log_std": self.log_std_parameter}


class Value(DeterministicMixin, Model):
    """Value function: MLP on the critic's state."""

    def __init__(self, observation_space: Any, state_space: Any, action_space: Any, device: Any) -> None:
        Model.__init__(
            self, observation_space=observation_space, state_space=state_space, action_space=action_space, device=device
        )
        DeterministicMixin.__init__(self, clip_actions=False, role="value")
        self.net = _mlp(self.num_states, 1)

    def compute(self, inputs: dict[str, torch.Tensor], role: str = "") -> tuple[torch.Tensor, dict[str, Any]]:
        return self.net(inputs["states"]), {}


def paper_agent(env: SkrlWrapper, out: str, horizon: int = UpdateConfig.horizon) -> Any:
    """skrl's PPO agent with the paper's settings (module doc), logging under ``out``."""
    from skrl.agents.torch.ppo import PPO, PPO_CFG
    from skrl.memories.torch import RandomMemory
    from skrl.resources.preprocessors.torch import RunningStandardScaler
    from skrl.resources.schedulers.torch import KLAdaptiveLR

    device, spaces = env.device, (env.observation_space, env.state_space, env.action_space)
    paper = TrainConfig()
    update, ppo = paper.update, paper.ppo
    models = {"policy": Policy(*spaces, device, paper.model.init_log_std), "value": Value(*spaces, device)}
    cfg = PPO_CFG(
        rollouts=horizon, learning_epochs=update.mini_epochs, mini_batches=update.num_minibatches,
        discount_factor=ppo.gamma, gae_lambda=ppo.gae_lambda, learning_rate=update.lr,
        learning_rate_scheduler=KLAdaptiveLR, learning_rate_scheduler_kwargs={"kl_threshold": ppo.kl_threshold},
        observation_preprocessor=RunningStandardScaler,
        observation_preprocessor_kwargs={"size": env.observation_space, "device": device},
        state_preprocessor=RunningStandardScaler, state_preprocessor_kwargs={"size": env.state_space, "device": device},
        value_preprocessor=RunningStandardScaler, value_preprocessor_kwargs={"size": 1, "device": device},
        grad_norm_clip=update.max_grad_norm, ratio_clip=ppo.clip, value_clip=ppo.clip if ppo.clip_value else 0.0,
        entropy_loss_scale=ppo.entropy_coef, value_loss_scale=0.5 * ppo.value_coef,
        time_limit_bootstrap=True,
    )  # fmt: skip
    cfg.experiment.directory, cfg.experiment.experiment_name = out, "ppo"
    cfg.experiment.write_interval, cfg.experiment.checkpoint_interval = horizon, 0
    memory = RandomMemory(memory_size=horizon, num_envs=env.num_envs, device=device)
    return PPO(models=models, memory=memory, observation_space=spaces[0], state_space=spaces[1],
               action_space=spaces[2], device=device, cfg=cfg)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from skrl.trainers.torch import SequentialTrainer

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument(
        "--device", type=resolve_device, default=resolve_device(None), help="default: the first GPU, else the CPU"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timesteps", type=int, default=3200, help="env steps per env")
    parser.add_argument("--out", default="runs/skrl", help="log folder (TensorBoard)")
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    torch.manual_seed(args.seed)
    env = SkrlWrapper(PickPlaceEnv(EnvConfig(num_envs=args.num_envs, device=args.device, seed=args.seed, image_size=8)))
    agent = paper_agent(env, args.out)
    SequentialTrainer(env=env, agents=agent, cfg={"timesteps": args.timesteps, "headless": True}).train()
    print(f"skrl run in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
