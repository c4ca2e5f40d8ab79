"""Soak: run N worlds for a long time under random actions, the scripted expert and trained policies, and count
every fault.

    python -m benchmarks.soak --device cuda --num-envs 4096 --minutes 2 \
        --policy random expert monopick/pretrained/paper-pixels.pt
    python -m benchmarks.soak --device cpu --num-envs 32 --steps 600 --policy random expert

Per policy: env steps run; physics resets (a body faster than ``EnvConfig.max_body_speed``: the world is reset and
counted in ``info["physics_resets"]``) in all and per million env steps; steps whose observation (CPE, state) or
reward held NaN / inf (0 is required); steps whose actions held NaN / inf (``info["nonfinite_actions"]``); the
worlds that hit each MuJoCo-Warp overflow (``info["solver_overflow"]``: contact and constraint buffers, solver and
line-search iteration limits, EPA horizon); and memory (GPU memory allocated by Warp's and torch's pools, or the
process's resident memory on a CPU) after the first chunk and at the end. The loop reads the device once per chunk
of ``--chunk`` steps, never inside it.
"""

from __future__ import annotations

import argparse
import time

import mujoco_warp
import psutil
import torch
import warp as wp

from benchmarks.common import report
from monopick import EnvConfig, PickPlaceEnv
from monopick.policy import make_policy, trained_image_size
from monopick.sim.config import resolve_device

OVERFLOWS = {
    "contacts": mujoco_warp.OverflowType.NARROWPHASE | mujoco_warp.OverflowType.BROADPHASE,
    "constraints": mujoco_warp.OverflowType.NEFC | mujoco_warp.OverflowType.NJMAX_NNZ,
    "solver_iterations": mujoco_warp.OverflowType.ITERATIONS,
    "ls_iterations": mujoco_warp.OverflowType.LS_ITERATIONS,
    "epa_horizon": mujoco_warp.OverflowType.EPA_HORIZON,
}


def _memory_mb(env: PickPlaceEnv) -> float:
    if env.wp_device.is_cuda:
        used = wp.get_mempool_used_mem_current(env.wp_device) + torch.cuda.memory_allocated(env.device)
        return used / 2**20
    return psutil.Process().memory_info().rss / 2**20


def soak(name: str, args: argparse.Namespace) -> dict:
    cfg = EnvConfig(num_envs=args.num_envs, device=args.device, seed=args.seed,
                    image_size=args.image_size or trained_image_size(name) or 64,
                    validate_actions=False)  # fmt: skip
    env = PickPlaceEnv(cfg)
    policy = make_policy(name, env, args.seed)
    obs = env.reset()
    bad_obs = torch.zeros((), dtype=torch.long, device=env.device)
    bad_reward = torch.zeros((), dtype=torch.long, device=env.device)
    steps, memory_first, start = 0, None, time.perf_counter()
    while True:
        with torch.no_grad():
            for _ in range(args.chunk):
                obs, reward, _, _, info = env.step(policy(obs))
                finite = torch.isfinite(obs["cpe"]).all(1) & torch.isfinite(obs["state"]).all(1)
                bad_obs += (~finite).sum()
                bad_reward += (~torch.isfinite(reward)).sum()
        steps += args.chunk * env.num_envs
        memory_first = memory_first if memory_first is not None else _memory_mb(env)
        elapsed = time.perf_counter() - start
        if (args.steps and steps >= args.steps * env.num_envs) or (not args.steps and elapsed >= 60 * args.minutes):
            break
    overflow = info["solver_overflow"]
    resets = int(info["physics_resets"].sum())
    row = {"policy": name, "device": str(env.device), "num_envs": env.num_envs, "env_steps": steps,
           "env_steps_per_s": round(steps / elapsed), "physics_resets": resets,
           "resets_per_M_steps": round(1e6 * resets / steps, 2), "nan_obs": int(bad_obs), "nan_reward": int(bad_reward),
           "nonfinite_actions": int(info["nonfinite_actions"].sum())}  # fmt: skip
    for kind, bits in OVERFLOWS.items():
        row[f"worlds_{kind}"] = int(((overflow & int(bits)) != 0).sum())
    row["memory_mb_first"], row["memory_mb_end"] = round(memory_first, 1), round(_memory_mb(env), 1)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None, help="default: cuda:0 if present, else cpu")
    parser.add_argument("--num-envs", type=int, default=None, help="default: 4096 on a GPU, 32 on a CPU")
    parser.add_argument("--policy", nargs="+", default=["random", "expert"], help="built-in names or policy files")
    parser.add_argument("--minutes", type=float, default=1.0, help="per policy (unless --steps)")
    parser.add_argument("--steps", type=int, default=0, help="policy steps per policy instead of --minutes")
    parser.add_argument("--chunk", type=int, default=100, help="steps between reads of the device")
    parser.add_argument("--image-size", type=int, default=None, help="default: the policy's, else 64")
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    args.device = resolve_device(args.device)
    args.num_envs = args.num_envs or (4096 if args.device.startswith("cuda") else 32)
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    rows = [soak(name, args) for name in args.policy]
    report(rows, list(rows[0]))


if __name__ == "__main__":
    main()
