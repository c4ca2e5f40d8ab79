"""Command line: ``monopick demo ...``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from tqdm import tqdm

from .config import EnvConfig
from .env import PickPlaceEnv
from .expert import ScriptedExpert
from .viz import mosaic, save_png

POLICIES = ("expert", "random", "zero")


def _make_policy(name: str, env: PickPlaceEnv, seed: int):
    if name == "expert":
        return ScriptedExpert(env)
    generator = torch.Generator(device=env.device).manual_seed(seed)
    if name == "random":
        return lambda obs: torch.rand(env.num_envs, 7, generator=generator, device=env.device) * 2.0 - 1.0
    if name == "zero":
        return lambda obs: torch.zeros(env.num_envs, 7, device=env.device)
    raise ValueError(f"unknown policy {name!r}; choose one of {POLICIES}")


def run_demo(args: argparse.Namespace) -> dict:
    """Run one episode in every env with the chosen policy; return the phase counts and write mosaics."""
    cfg = EnvConfig(
        num_envs=args.num_envs,
        device=args.device,
        seed=args.seed,
        image_size=args.image_size,
        renderer=args.renderer,
        episode_length=args.episode_length,
    )
    out = Path(args.out)
    start = time.perf_counter()
    env = PickPlaceEnv(cfg)
    policy = _make_policy(args.policy, env, args.seed)
    obs = env.reset()
    n = env.num_envs
    finished = torch.zeros(n, dtype=torch.bool, device=env.device)
    counts = {
        key: torch.zeros(n, dtype=torch.bool, device=env.device) for key in ("grasped", "lifted_aligned", "stacked")
    }
    steps = torch.zeros(n, dtype=torch.int32, device=env.device)
    returns = torch.zeros(n, device=env.device)
    save_png(mosaic(obs["rgb"]), out / "mosaic_start.png", scale=args.png_scale)
    progress = tqdm(range(cfg.episode_length), desc=f"demo {args.policy} x{n}", unit="step", disable=args.quiet)
    for step in progress:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        ended = (terminated | truncated) & ~finished
        for key, flag in counts.items():
            flag |= ended & info[key]
        steps = torch.where(ended, info["episode_steps"], steps)
        returns = torch.where(ended, info["episode_return"], returns)
        finished |= ended
        if args.watch and step % args.watch == 0:
            save_png(mosaic(obs["rgb"]), out / f"mosaic_{step:04d}.png", scale=args.png_scale)
        if step % 10 == 0:
            progress.set_postfix(done=int(finished.sum()), stacked=int(counts["stacked"].sum()))
        if bool(finished.all()):
            break
    progress.close()
    save_png(mosaic(obs["rgb"]), out / "mosaic.png", scale=args.png_scale)
    stacked = counts["stacked"]
    summary = {
        "policy": args.policy,
        "episodes": n,
        "device": str(env.device),
        "grasped": int(counts["grasped"].sum()),
        "lifted_aligned": int(counts["lifted_aligned"].sum()),
        "stacked": int(stacked.sum()),
        "mean_steps_of_stacks": float(steps[stacked].float().mean()) if bool(stacked.any()) else None,
        "mean_return": float(returns.mean()),
        "physics_resets": int(info["physics_resets"].sum()),
        "wall_s": round(time.perf_counter() - start, 2),
        "mosaic": str(out / "mosaic.png"),
    }
    return summary


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="monopick", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run one episode per env with a built-in policy, count successes, save mosaics")
    demo.add_argument("--policy", choices=POLICIES, default="expert")
    demo.add_argument("--num-envs", type=int, default=16)
    demo.add_argument("--device", default=None, help="cpu, cuda or cuda:K (default: a GPU if there is one)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--image-size", type=int, default=64)
    demo.add_argument("--renderer", default="warp", choices=("warp", "newton"))
    demo.add_argument("--episode-length", type=int, default=300)
    demo.add_argument("--watch", type=int, default=0, metavar="EVERY", help="also write the mosaic every EVERY steps")
    demo.add_argument("--out", default="runs/demo", help="folder for the PNG mosaics")
    demo.add_argument("--png-scale", type=int, default=2, help="upscale factor of the written mosaics")
    demo.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        summary = run_demo(args)
    except (ValueError, TypeError) as error:
        print(f"monopick: error: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary))
    else:
        n = summary["episodes"]
        print(f"{summary['policy']} on {n} envs ({summary['device']}, {summary['wall_s']} s):")
        grasp, align, stack = summary["grasped"], summary["lifted_aligned"], summary["stacked"]
        print(f"  grasp {grasp}/{n}  lift & align {align}/{n}  stack {stack}/{n}")
        print(f"  mean steps of stacks {summary['mean_steps_of_stacks']}  mean return {summary['mean_return']:.1f}")
        print(f"  physics resets {summary['physics_resets']}  mosaic {summary['mosaic']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
