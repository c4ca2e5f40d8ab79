"""rsl_rl 5.x (``rsl-rl-lib``) on :class:`monopick.PickPlaceEnv`: its ``VecEnv`` contract, and a command.

    python -m monopick.integrations.rsl_rl_vecenv --num-envs 64 --iterations 100 --device cpu --out runs/rsl_rl
    python -m monopick.integrations.rsl_rl_vecenv --obs pixels ...   # actor: image + CPE (CNN), critic: state

Observation groups (rsl_rl's ``obs_groups``): ``state`` (N, 23), the privileged state; ``cpe`` (N, 3); with
``--obs pixels`` also ``rgb`` float32 (N, 3, H, W) in [0, 1]. :func:`train_config` maps them to the actor (``state``,
or ``rgb`` + ``cpe``) and the critic (``state``: an asymmetric critic for the pixel actor).

One copy per step: rsl_rl keeps the returned TensorDict until the next step's transition is stored, while the env
rewrites its buffers in place, so :meth:`RslRlVecEnv.step` copies the observation groups into a TensorDict of its
own (the image's copy is also its conversion to float, which rsl_rl's CNN needs). Rewards, dones and the extras are
the env's tensors. Done = terminated | truncated; ``extras["time_outs"]`` = truncated & ~terminated feeds rsl_rl's
time-out bootstrap; ``extras["log"]`` carries the outcome (0 or 1) of each episode that ended in the step, so
rsl_rl's mean over an iteration is the share of its episodes that grasped, lifted and aligned, and stacked.

PPO settings: :class:`~monopick.rl.config.TrainConfig`'s defaults (the paper's rl_games ones), read from there where
rsl_rl has them: horizon, epochs and minibatches, clip (ratio and value), gamma, lambda, lr with the KL-adaptive
schedule, entropy, value loss coefficient (half ``value_coef``: rl_games' critic loss carries a factor 0.5), grad
norm, input normalisation, initial std (``exp(init_log_std)``). rsl_rl has no bounds loss and no value
normalisation.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import torch
import warp as wp
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from ..rl.config import TrainConfig, UpdateConfig
from ..sim.buffers import PHASE_FLAGS
from ..sim.config import EnvConfig, resolve_device
from ..sim.env import ACTION_DIM, PickPlaceEnv

GROUPS = {
    "state": {"actor": ["state"], "critic": ["state"]},
    "pixels": {"actor": ["rgb", "cpe"], "critic": ["state"]},
}
"""rsl_rl obs_groups per ``--obs`` choice."""


class RslRlVecEnv(VecEnv):
    """rsl_rl's ``VecEnv`` over one :class:`PickPlaceEnv` (module doc).

    Args:
        cfg: the env's settings.
        pixels: also return the ``rgb`` group.
    """

    def __init__(self, cfg: EnvConfig, pixels: bool = False) -> None:
        self.env = PickPlaceEnv(cfg)
        self.pixels = pixels
        self.num_envs, self.num_actions = self.env.num_envs, ACTION_DIM
        self.max_episode_length = cfg.episode_length
        self.device = self.env.device
        self.cfg = {k: v for k, v in vars(cfg).items() if k != "scene"}
        self.episode_length_buf = self.env.episode_step
        self._obs = self._groups(self.env.reset())

    def _groups(self, obs: dict[str, torch.Tensor]) -> TensorDict:
        groups = {"state": obs["state"].clone(), "cpe": obs["cpe"].clone()}
        if self.pixels:
            groups["rgb"] = obs["rgb"].to(torch.float32).div_(255.0)
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions.contiguous())
        self._obs = self._groups(obs)
        ended = terminated | truncated
        # One entry per episode that ended in this step (none in most steps): rsl_rl concatenates each key's
        # tensors over the iteration and takes their mean, which is then the share of ended episodes. (A per-step
        # rate would count the steps in which no episode ends as 0.) Selecting the rows syncs with the host.
        log = {f"Episode/{k}_rate": info[k][ended].float() for k in PHASE_FLAGS}
        extras = {"time_outs": truncated & ~terminated, "log": log, "info": info}
        return self._obs, reward, ended, extras


def train_config(obs: str = "state", horizon: int = UpdateConfig.horizon) -> dict[str, Any]:
    """rsl_rl's ``train_cfg`` with the paper's PPO settings (module doc) for ``obs`` in :data:`GROUPS`."""
    paper = TrainConfig()
    model, update, ppo = paper.model, paper.update, paper.ppo
    init_std = math.exp(model.init_log_std)
    actor: dict[str, Any] = {
        "class_name": "MLPModel",
        "hidden_dims": [256, 128, 64],
        "activation": "elu",
        "obs_normalization": model.normalize_input,
        "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": init_std, "std_type": "scalar"},
    }
    if obs == "pixels":  # the paper's image branch: four 3x3 convs, each followed by a 2x2 max-pool
        actor["class_name"] = "CNNModel"
        actor["cnn_cfg"] = {
            "output_channels": [8, 16, 32, 64],
            "kernel_size": 3,
            "padding": "zeros",
            "max_pool": True,
            "activation": "elu",
            "global_pool": "none",
            "flatten": True,
        }
    return {
        "num_steps_per_env": horizon,
        "save_interval": 50,
        "check_for_nan": False,  # it reads every step back to the host; the env counts its own faults
        "obs_groups": GROUPS[obs],
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": update.mini_epochs,
            "num_mini_batches": update.num_minibatches,
            "clip_param": ppo.clip,
            "gamma": ppo.gamma,
            "lam": ppo.gae_lambda,
            "value_loss_coef": 0.5 * ppo.value_coef,
            "entropy_coef": ppo.entropy_coef,
            "learning_rate": update.lr,
            "max_grad_norm": update.max_grad_norm,
            "use_clipped_value_loss": ppo.clip_value,
            "schedule": ppo.lr_schedule,
            "desired_kl": ppo.kl_threshold,
        },
        "actor": actor,
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": [256, 128, 64],
            "activation": "elu",
            "obs_normalization": model.normalize_input,
        },
    }


def main(argv: list[str] | None = None) -> int:
    from rsl_rl.runners import OnPolicyRunner

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument(
        "--device", type=resolve_device, default=resolve_device(None), help="default: the first GPU, else the CPU"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--obs", choices=tuple(GROUPS), default="state")
    parser.add_argument("--image-size", type=int, default=64, help="with --obs pixels")
    parser.add_argument("--iterations", type=int, default=100, help="PPO iterations")
    parser.add_argument("--out", default="runs/rsl_rl", help="log folder (TensorBoard, checkpoints)")
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    size = args.image_size if args.obs == "pixels" else 8
    env = RslRlVecEnv(EnvConfig(num_envs=args.num_envs, device=args.device, seed=args.seed, image_size=size),
                      pixels=args.obs == "pixels")  # fmt: skip
    torch.manual_seed(args.seed)
    runner = OnPolicyRunner(env, train_config(args.obs), log_dir=str(Path(args.out)), device=args.device)
    runner.learn(num_learning_iterations=args.iterations)
    print(f"rsl_rl run in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
