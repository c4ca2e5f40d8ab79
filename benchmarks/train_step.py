"""PPO training throughput on the real environment: collection + update, env-steps/s, for pixels and state.

    python -m benchmarks.train_step --device cuda --num-envs 4096 --modes pixels state --networks paper fast
    python -m benchmarks.train_step --device cuda --num-envs 4096 --modes pixels --networks fast \
        --mini-epochs 5 2 --critics copy asymmetric     # what makes the pixel update cheaper

Each configuration runs ``--warmup`` untimed iterations, then ``--iterations`` timed ones (one iteration =
``horizon`` env steps of all envs + the PPO update); the figure is env steps over wall time, median per iteration.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from benchmarks.common import report
from monopick import EnvConfig, PickPlaceEnv
from monopick.rl.config import TrainConfig
from monopick.rl.learner import Learner
from monopick.rl.networks import PRESETS
from monopick.rl.runner import Runner


def measure(mode: str, network: str, mini_epochs: int, critic: str, args: argparse.Namespace) -> dict:
    env = PickPlaceEnv(
        EnvConfig(num_envs=args.num_envs, device=args.device, image_size=args.image_size, validate_actions=False)
    )
    cfg = TrainConfig.from_flat(
        dict(
            obs_mode=mode,
            network=network,
            horizon=args.horizon,
            mini_epochs=mini_epochs,
            asymmetric_critic=critic == "asymmetric",
        )
    )
    runner = Runner(env, Learner.from_env(cfg, env))
    for _ in range(args.warmup):
        runner.train_iteration()
    times, collect, update = [], [], []
    for _ in range(args.iterations):
        start = time.perf_counter()
        metrics = runner.train_iteration()
        times.append(time.perf_counter() - start)
        collect.append(metrics["time/collect_s"])
        update.append(metrics["time/update_s"])
    batch = args.num_envs * cfg.update.horizon
    return {
        "benchmark": "train_step",
        "card": env.wp_device.name,
        "mode": mode,
        "network": network if mode == "pixels" else "mlp",
        "critic": critic if mode == "pixels" else "mlp",
        "num_envs": args.num_envs,
        "image_size": args.image_size,
        "horizon": cfg.update.horizon,
        "mini_epochs": cfg.update.mini_epochs,
        "collect_s": round(statistics.median(collect), 3),
        "update_s": round(statistics.median(update), 3),
        "env_steps_per_s": round(batch / statistics.median(times), 1),
        "peak_gpu_mem_gb": round(torch.cuda.max_memory_allocated() / 2**30, 2) if torch.cuda.is_available() else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--horizon", type=int, default=32)
    parser.add_argument("--modes", nargs="+", default=["pixels", "state"], choices=("pixels", "state"))
    parser.add_argument("--networks", nargs="+", default=["paper"], choices=tuple(PRESETS))
    parser.add_argument("--mini-epochs", nargs="+", type=int, default=[5], help="PPO passes over each rollout")
    parser.add_argument(
        "--critics",
        nargs="+",
        default=["copy"],
        choices=("copy", "asymmetric"),
        help="pixels: the critic is a copy of the actor's network, or an MLP on the privileged state",
    )
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--iterations", type=int, default=3)
    args = parser.parse_args()
    configs = [
        (m, n, e, c)
        for m in args.modes
        for n in (args.networks if m == "pixels" else ["paper"])
        for e in args.mini_epochs
        for c in (args.critics if m == "pixels" else ["copy"])
    ]
    rows = [measure(*config, args) for config in configs]
    columns = ("card", "mode", "network", "critic", "mini_epochs", "num_envs", "collect_s", "update_s")
    report(rows, (*columns, "env_steps_per_s"))


if __name__ == "__main__":
    main()
