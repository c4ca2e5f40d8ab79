"""Full environment step throughput (IK + physics + reward + resets + CPE + rendering) for a sweep of N.

    python benchmarks/env_step.py --device cuda --num-envs 1024 4096 16384
    python benchmarks/env_step.py --device cpu --num-envs 16

Prints one JSON line per configuration, then a markdown table. Actions are uniform random (drawn on the device),
so episodes run to the time limit and resets are part of the measurement. Timing: warm-up steps excluded,
synchronise then clock, median over repeats.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv


def measure(num_envs: int, args: argparse.Namespace) -> dict:
    cfg = EnvConfig(num_envs=num_envs, device=args.device, image_size=args.image_size, renderer=args.renderer)
    start = time.perf_counter()
    env = PickPlaceEnv(cfg)
    env.reset()
    setup_s = time.perf_counter() - start
    generator = torch.Generator(device=env.device).manual_seed(0)

    def run(steps: int) -> float:
        wp.synchronize_device(env.wp_device)
        begin = time.perf_counter()
        for _ in range(steps):
            actions = torch.rand(num_envs, 7, generator=generator, device=env.device) * 2 - 1
            env.step(actions)
        wp.synchronize_device(env.wp_device)
        return time.perf_counter() - begin

    run(args.warmup)
    times = [run(args.steps) for _ in range(args.repeats)]
    seconds = statistics.median(times)
    return {
        "benchmark": "env_step",
        "device": str(env.wp_device),
        "card": env.wp_device.name,
        "renderer": args.renderer,
        "num_envs": num_envs,
        "image_size": args.image_size,
        "steps": args.steps,
        "repeats": args.repeats,
        "setup_s": round(setup_s, 2),
        "step_ms": round(1e3 * seconds / args.steps, 3),
        "env_steps_per_s": round(num_envs * args.steps / seconds, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--renderer", default="warp", choices=("warp", "newton"))
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = []
    for n in args.num_envs:
        row = measure(n, args)
        print(json.dumps(row), flush=True)
        rows.append(row)
    print("\n| card | renderer | N | image | step [ms] | env-steps/s |\n|---|---|---|---|---|---|")
    for r in rows:
        cells = (r["card"], r["renderer"], r["num_envs"], r["image_size"], r["step_ms"], f"{r['env_steps_per_s']:,.0f}")
        print("| " + " | ".join(str(c) for c in cells) + " |")


if __name__ == "__main__":
    main()
