"""Full environment step throughput (IK + physics + reward + resets + CPE + rendering) for a sweep of N.

    python -m benchmarks.env_step --device cuda --num-envs 1024 4096 16384
    python -m benchmarks.env_step --device cpu --num-envs 16
    python -m benchmarks.env_step --device cpu --renderer none --policy-rate 20 --num-envs 128 512 \
        --physics-backend mujoco-warp mujoco-c     # a state env's step on both physics backends, side by side

Actions are uniform random (drawn on the device), so episodes run to the time limit and resets are part of the
measurement. As in training, the per-step NaN check on actions (a host sync) is off unless ``--validate-actions``.
"""

from __future__ import annotations

import argparse
import time

import torch

from benchmarks.common import median_seconds, report
from monopick import EnvConfig, PickPlaceEnv
from monopick.sim.config import PHYSICS_BACKENDS, RENDERERS


def measure(num_envs: int, backend: str, args: argparse.Namespace) -> dict:
    rate = {"policy_rate": args.policy_rate, "episode_seconds": 5.0} if args.policy_rate else {}
    cfg = EnvConfig(
        num_envs=num_envs,
        device=args.device,
        image_size=args.image_size,
        renderer=args.renderer,
        validate_actions=args.validate_actions,
        physics_backend=backend,
        **rate,
    )
    cuda = cfg.resolved_device().startswith("cuda")
    free_before = torch.cuda.mem_get_info()[0] if cuda else 0
    start = time.perf_counter()
    env = PickPlaceEnv(cfg)
    env.reset()
    setup_s = time.perf_counter() - start
    generator = torch.Generator(device=env.device).manual_seed(0)

    def step() -> None:
        env.step(torch.rand(num_envs, 7, generator=generator, device=env.device) * 2 - 1)

    seconds = median_seconds(step, env.wp_device, args.steps, args.warmup, args.repeats)
    # Device-wide, so Warp's and torch's allocations both count.
    used = free_before - torch.cuda.mem_get_info()[0] if cuda else None
    return {
        "benchmark": "env_step",
        "card": env.wp_device.name,
        "renderer": args.renderer,
        "physics": backend,
        "policy_hz": round(1.0 / cfg.policy_dt, 1),
        "num_envs": num_envs,
        "image_size": args.image_size,
        "setup_s": round(setup_s, 2),
        "step_ms": round(1e3 * seconds / args.steps, 3),
        "env_steps_per_s": round(num_envs * args.steps / seconds, 1),
        "gpu_mem_per_env_kb": round(used / num_envs / 1024, 1) if used is not None else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--renderer", default="warp", choices=RENDERERS)
    parser.add_argument("--physics-backend", nargs="+", default=["mujoco-warp"], choices=PHYSICS_BACKENDS)
    parser.add_argument("--policy-rate", type=float, default=None, help="Hz (physics stays at 120 Hz); default 60")
    parser.add_argument(
        "--validate-actions", action="store_true", help="keep the per-step NaN check (a host sync), as a user env has"
    )
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = [measure(n, backend, args) for n in args.num_envs for backend in args.physics_backend]
    report(rows, ("card", "renderer", "physics", "policy_hz", "num_envs", "image_size", "step_ms", "env_steps_per_s"))


if __name__ == "__main__":
    main()
