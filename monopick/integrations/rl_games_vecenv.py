"""rl_games 1.6 (the paper's trainer) on :class:`monopick.PickPlaceEnv`: a vecenv, the paper's settings, a command.

    python -m monopick.integrations.rl_games_vecenv --num-envs 64 --device cpu --max-frames 1000000 --out runs/rlg

:func:`register` adds the vecenv ``MONOPICK`` and the env ``monopick`` to rl_games' registries; :func:`paper_params`
is the rl_games configuration of the authors' task (``../shared/reference/facts.md``): ``a2c_continuous``, an MLP
256-128-64 with ELU on the privileged state (their MLP baseline), a state-independent learned log-std, and the PPO
settings of :class:`~monopick.rl.config.TrainConfig`'s defaults (the paper's, read from there: returns, KL-adaptive
lr, clips, critic coefficient, grad norm, horizon, mini-epochs and minibatches, normalisations, bounds loss,
time-out bootstrap).

Observations: the env's own ``obs["state"]`` tensor (N, 23), on its device, no copy (rl_games stores it before the
next step rewrites it). Pixels are not wired: rl_games' built-in networks take one tensor, and the paper's two-branch
network (image + CPE) would need a custom network builder. Done = terminated | truncated, with ``time_outs`` =
truncated & ~terminated for rl_games' value bootstrap.

:class:`MonopickObserver` writes ``metrics.csv`` in the run folder with ``monopick train``'s columns (env steps,
episode reward and length, grasp / lift & align / stack rates, the reward terms, losses), so ``monopick compare``
draws an rl_games run beside a ``monopick train`` run.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
import warp as wp
from gymnasium import spaces
from rl_games.common import env_configurations, vecenv
from rl_games.common.algo_observer import AlgoObserver
from rl_games.common.ivecenv import IVecEnv

from ..kernels.observe import STATE_DIM
from ..rl.config import TrainConfig, UpdateConfig
from ..sim.buffers import PHASE_FLAGS
from ..sim.config import EnvConfig, merge_env_settings, parse_env_setting, resolve_device
from ..sim.env import ACTION_DIM, PickPlaceEnv
from ..training.runlog import CSV_COLUMNS

VECENV = "MONOPICK"
ENV_NAME = "monopick"
FLAGS = PHASE_FLAGS
TERMS = ("r_dis", "r_lif", "r_ali", "r_sta")


class RlGamesVecEnv(IVecEnv):
    """rl_games' vecenv interface over one :class:`PickPlaceEnv` of ``num_actors`` worlds (module doc).

    ``env_config`` keys are :class:`EnvConfig` fields; the ``seed`` rl_games adds sets ``EnvConfig.seed``.
    """

    def __init__(self, config_name: str, num_actors: int, **env_config: Any) -> None:
        self.env = PickPlaceEnv(EnvConfig(num_envs=num_actors, **env_config))
        self.observation_space = spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)

    def reset(self) -> torch.Tensor:
        return self.env.reset()["state"]

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(actions.contiguous())
        infos = dict(info, time_outs=truncated & ~terminated, ended=terminated | truncated)
        return obs["state"], reward, infos["ended"], infos

    def get_number_of_agents(self) -> int:
        return 1

    def get_env_info(self) -> dict[str, Any]:
        return {"observation_space": self.observation_space, "action_space": self.action_space, "agents": 1}


def register() -> None:
    """Make ``env_name: monopick`` / ``vecenv_type: MONOPICK`` known to rl_games (again is harmless)."""
    vecenv.register(VECENV, lambda config_name, num_actors, **kw: RlGamesVecEnv(config_name, num_actors, **kw))
    env_configurations.register(ENV_NAME, {"vecenv_type": VECENV, "env_creator": lambda **kw: None})


def paper_params(
    num_envs: int, device: str, out: Path, seed: int = 0, max_frames: int = -1, max_epochs: int = -1,
    env_config: dict[str, Any] | None = None, horizon: int = UpdateConfig.horizon,
) -> dict[str, Any]:  # fmt: skip
    """The rl_games ``params`` of the authors' MLP baseline on our env (module doc); runs write to ``out``."""
    paper = TrainConfig()
    model, update, ppo = paper.model, paper.update, paper.ppo
    return {
        "seed": seed,
        "algo": {"name": "a2c_continuous"},
        "model": {"name": "continuous_a2c_logstd"},
        "network": {
            "name": "actor_critic",
            "separate": False,
            "space": {
                "continuous": {
                    "mu_activation": "None",
                    "sigma_activation": "None",
                    "mu_init": {"name": "default"},
                    "sigma_init": {"name": "const_initializer", "val": model.init_log_std},
                    "fixed_sigma": True,
                }
            },
            "mlp": {"units": [256, 128, 64], "activation": "elu", "d2rl": False, "initializer": {"name": "default"}},
        },
        "config": {
            "name": out.name,
            "full_experiment_name": out.name,
            "train_dir": str(out.parent),
            "env_name": ENV_NAME,
            "env_config": dict(env_config or {}, device=device),
            "device": device,
            "device_name": device,
            "torch_compile": False,
            "multi_gpu": False,
            "mixed_precision": False,
            "num_actors": num_envs,
            "normalize_input": model.normalize_input,
            "normalize_value": ppo.normalize_value,
            "normalize_advantage": ppo.normalize_advantage,
            "value_bootstrap": ppo.value_bootstrap,
            "reward_shaper": {"scale_value": 1.0},
            "gamma": ppo.gamma,
            "tau": ppo.gae_lambda,
            "learning_rate": update.lr,
            "lr_schedule": ppo.lr_schedule,  # rl_games keeps any other name than "adaptive" (or "linear") constant
            "kl_threshold": ppo.kl_threshold,
            "e_clip": ppo.clip,
            "entropy_coef": ppo.entropy_coef,
            "critic_coef": ppo.value_coef,
            "clip_value": ppo.clip_value,
            "truncate_grads": update.max_grad_norm > 0,
            "grad_norm": update.max_grad_norm,
            "horizon_length": horizon,
            "minibatch_size": horizon * num_envs // update.num_minibatches,
            "mini_epochs": update.mini_epochs,
            "bounds_loss_coef": ppo.bounds_loss_coef,
            "score_to_win": 1e9,
            "max_epochs": max_epochs,
            "max_frames": max_frames,
            "save_best_after": 10**9,
            "save_frequency": 0,
            "print_stats": True,
            "games_to_track": 100,
        },
    }


class MonopickObserver(AlgoObserver):
    """Writes ``metrics.csv`` (``monopick train``'s columns) for every rl_games epoch, from the env's own episode
    reports: sums stay on the device and are read back once per epoch."""

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / "metrics.csv"
        self.written_epoch = -1

    def after_init(self, algo: Any) -> None:
        self.algo = algo
        self.sums = torch.zeros(4 + len(FLAGS) + len(TERMS), dtype=torch.float64, device=algo.ppo_device)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_COLUMNS).writeheader()

    def process_infos(self, infos: dict[str, Any], done_indices: torch.Tensor) -> None:
        ended = infos["ended"].to(torch.float64)
        per_episode = [ended, infos["episode_return"] * ended, infos["episode_steps"] * ended]
        per_episode += [infos[k] * ended for k in FLAGS]
        per_step = [torch.ones_like(ended), *(infos[k] for k in TERMS)]
        rows = torch.stack([x.to(torch.float64) for x in per_episode[:3] + per_step[:1] + per_episode[3:]])
        self.sums[: 4 + len(FLAGS)] += rows.sum(1)
        self.sums[4 + len(FLAGS) :] += torch.stack([x.to(torch.float64) for x in per_step[1:]]).sum(1)

    def after_print_stats(self, frame: int, epoch_num: int, total_time: float) -> None:
        if epoch_num == self.written_epoch:  # rl_games 1.6.5 calls this twice per epoch
            return
        self.written_epoch = epoch_num
        values = self.sums.tolist()
        self.sums.zero_()
        episodes, returns, lengths, steps = values[:4]
        flags, terms = values[4 : 4 + len(FLAGS)], values[4 + len(FLAGS) :]
        nan = math.nan
        row = dict.fromkeys(CSV_COLUMNS, nan)
        env_steps = epoch_num * self.algo.batch_size_envs  # rl_games' own frame count lags an epoch behind
        row.update(iteration=epoch_num, env_steps=env_steps, wall_s=total_time, episodes=episodes)
        row.update(steps_per_s=env_steps / total_time if total_time > 0 else nan)
        if episodes:
            row.update(episode_reward=returns / episodes, episode_length=lengths / episodes)
            rates = ("grasp_rate", "lift_align_rate", "stack_rate")
            row.update({c: f / episodes for c, f in zip(rates, flags, strict=True)})
        row.update({k: t / steps for k, t in zip(TERMS, terms, strict=True)})
        row["lr"] = float(self.algo.last_lr)
        with self.path.open("a", newline="") as f:  # rl_games tells an observer nothing when training ends
            csv.DictWriter(f, fieldnames=CSV_COLUMNS).writerow(row)


def train(args: argparse.Namespace) -> Path:
    """Train rl_games' PPO with :func:`paper_params` on the env; returns the run folder (``metrics.csv`` and
    rl_games' own ``summaries/`` (TensorBoard) and ``nn/`` (checkpoints))."""
    from rl_games.torch_runner import Runner

    register()
    out = Path(args.out)
    env_config = merge_env_settings({}, map(parse_env_setting, args.env))
    params = paper_params(args.num_envs, args.device, out, args.seed, args.max_frames, args.max_epochs, env_config)
    runner = Runner(algo_observer=MonopickObserver(out))
    runner.load({"params": params})
    runner.run({"train": True, "play": False, "checkpoint": None, "sigma": None})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument(
        "--device", type=resolve_device, default=resolve_device(None), help="default: the first GPU, else the CPU"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-frames", type=int, default=1_000_000, help="env steps to train for (all envs)")
    parser.add_argument("--max-epochs", type=int, default=-1, help="or PPO iterations (-1: no limit)")
    parser.add_argument("--env", action="append", default=[], metavar="FIELD=VALUE",
                        help="set an EnvConfig field (repeatable), as for monopick train")  # fmt: skip
    parser.add_argument("--out", default="runs/rl_games")
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    print(f"rl_games run in {train(args)} (metrics.csv: monopick compare draws it)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
