"""How a pixel policy fares in closed loop when every image of an episode is moved alike: one shift, turn and zoom
per episode (:class:`monopick.rl.augment.EpisodeWarp`, what ``--ppo-episode-*`` trains under), drawn when it begins
and held until it ends, at several scales of the given strengths. Learner-side augmentation moves each image on its
own, and a student fitted on it can still drift when the whole episode looks aside; this measures that drift
without rendering anything new, beside the held-out ``--perturb`` rows of ``monopick eval`` (a camera turned on its
mount moves the image about so). Rows are Table 1's, on the same draw (``--seed``) for every scale.

    python -m benchmarks.held_warp --policy monopick/pretrained/paper-pixels-look.pt --shift 2 --rotate-deg 2 \
        --zoom 0.1 --scales 0 0.5 1 --episodes 64 --device cpu --seed 29
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

import torch

from benchmarks.common import report
from monopick import PickPlaceEnv
from monopick.cli_args import unit_float
from monopick.evaluate import run_episodes
from monopick.policy import Policy, make_policy, policy_env_config
from monopick.rl.augment import Augmentation, EpisodeWarp

OnStep = Callable[[dict, torch.Tensor, torch.Tensor, dict], None]


def warped(policy: Policy, warp: EpisodeWarp) -> tuple[Policy, OnStep]:
    """``policy`` acting on ``warp``'s images, and the ``run_episodes`` hook that tells it which envs' episodes just
    began (those that ended at the step before: the env resets them in the same step), so that each draws anew."""
    began: list[torch.Tensor | None] = [None]  # None: every env, as after env.reset()

    def act(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return policy(warp.observe(obs, began[0]))

    def on_step(obs: dict, episode_of_env: torch.Tensor, ended: torch.Tensor, info: dict) -> None:
        began[0] = ended

    return act, on_step


def measure(
    policy: str,
    strengths: Augmentation,
    scales: Sequence[float],
    episodes: int,
    device: str | None = None,
    seed: int = 0,
) -> list[dict]:
    """One Table 1 row per scale of ``strengths``' shift, turn and zoom (0: the images as rendered), each on a fresh
    env of the same draw; the warps' draws are seeded by ``seed`` too."""
    rows = []
    for scale in scales:
        cfg = policy_env_config(policy, num_envs=min(episodes, 256), device=device, seed=seed, appearance="none")
        env = PickPlaceEnv(cfg)
        warp = EpisodeWarp(env.num_envs, strengths.with_geometry_scaled(scale), seed, env.device)
        act, on_step = warped(make_policy(policy, env, seed), warp)
        row = run_episodes(env, act, episodes, on_step=on_step, progress=False).row(policy, policy_dt=cfg.policy_dt)
        failures = ", ".join(f"{k} {v}" for k, v in row.pop("failures").items() if v)
        held = f"{strengths.shift * scale:g} px, {strengths.rotate_deg * scale:g} deg, {strengths.zoom * scale:g}"
        rows.append({"benchmark": "held_warp", **row, "scale": scale, "held_warp": held, "failures": failures})
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", nargs="+", required=True, help="pixel policy.pt files")
    parser.add_argument("--shift", type=float, default=2.0, help="largest shift per axis, pixels")
    parser.add_argument("--rotate-deg", type=float, default=2.0, help="largest turn about the image centre, degrees")
    parser.add_argument("--zoom", type=float, default=0.1, help="zoom in [1 - zoom, 1 + zoom], below 1")
    parser.add_argument("--scales", type=unit_float, nargs="+", default=[0.0, 0.5, 1.0],
                        help="of the three strengths, one row each, in [0, 1]")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--device", default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be positive, got {args.episodes}")
    if min(args.shift, args.rotate_deg, args.zoom) < 0 or args.zoom >= 1:
        parser.error("--shift, --rotate-deg and --zoom must be >= 0, and --zoom below 1")
    strengths = Augmentation(shift=args.shift, rotate_deg=args.rotate_deg, zoom=args.zoom)
    rows = [
        row
        for policy in args.policy
        for row in measure(policy, strengths, args.scales, args.episodes, args.device, args.seed)
    ]
    report(rows, ("policy", "held_warp", "grasp", "lift_align", "stack", "mean_steps", "failures"))


if __name__ == "__main__":
    main()
