"""Which pixels a pixel policy's action reads: |d action / d pixel| on the expert's trajectories, per phase.

The expert drives every env (as in :mod:`benchmarks.imitation_error`); at the chosen steps the student's action
number ``--action`` (6: the gripper) is differentiated with respect to its input image (both stacked frames, summed
over channels and frames). Writes a PNG of the first frames of the chosen phase, each beside its saliency map in
red over the dimmed image, and prints how concentrated the saliency is.

    python -m benchmarks.saliency --policy monopick/pretrained/paper-pixels.pt --phase carry --out docs/x.png
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from PIL import Image

from benchmarks.imitation_error import PHASES, expert_rollout
from monopick import EnvConfig, PickPlaceEnv
from monopick.policy import load_actor_critic
from monopick.rl.networks import ActorCritic
from monopick.sim.frames import FrameHistory


def action_saliency(model: ActorCritic, obs: dict[str, torch.Tensor], action: int) -> torch.Tensor:
    """|d mu[:, action] / d rgb| summed over the channels of every stacked frame: float32 (B, H, W)."""
    normed = dict(model.normalize_obs(obs))
    rgb = normed["rgb"].float().requires_grad_(True)
    normed["rgb"] = rgb
    model.actor_mean(normed)[:, action].sum().backward()
    return rgb.grad.abs().sum(1)


def overlay(image: np.ndarray, saliency: np.ndarray) -> np.ndarray:
    """The (H, W, 3) uint8 image dimmed to a third, with ``saliency`` (H, W) scaled to its maximum in red."""
    heat = saliency / max(float(saliency.max()), 1e-12)
    red = np.stack((heat * 255.0, heat * 80.0, np.zeros_like(heat)), -1).astype(np.uint8)
    return np.maximum(image // 3, red)


def collect(args: argparse.Namespace) -> tuple[list[np.ndarray], list[float]]:
    """Tiles (image beside its saliency) of the first ``args.tiles`` frames in ``args.phase``, and for every such
    frame the share of its saliency in its ``args.top`` most salient pixels."""
    model, cfg, size = load_actor_critic(args.policy)
    env = PickPlaceEnv(EnvConfig(num_envs=args.num_envs, device="cpu", seed=args.seed, image_size=size))
    history = FrameHistory(cfg.frame_stack, env.obs["rgb"], cfg.frame_stride) if cfg.frame_stack > 1 else None
    wanted = PHASES.index(args.phase)
    tiles, shares = [], []
    for step, obs, _, phase in expert_rollout(env, args.steps):
        stacked = history.stack(obs) if history is not None else obs
        if step % args.every == 0:
            chosen = phase == wanted
            if chosen.any():
                saliency = action_saliency(model, stacked, args.action)
                for i in chosen.nonzero().flatten().tolist():
                    ranked = saliency[i].flatten().sort(descending=True).values
                    shares.append(float(ranked[: args.top].sum() / ranked.sum().clamp_min(1e-12)))
                    if len(tiles) < args.tiles:
                        image = obs["rgb"][i].permute(1, 2, 0).numpy()
                        tiles.append(np.concatenate((image, overlay(image, saliency[i].numpy())), 1))
    return tiles, shares


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True, help="a pixel policy.pt")
    parser.add_argument("--phase", choices=PHASES, default="carry")
    parser.add_argument("--action", type=int, default=6, help="action number (0-2 move, 3-5 turn, 6 gripper)")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--every", type=int, default=15, help="differentiate every this many steps")
    parser.add_argument("--tiles", type=int, default=4, help="frames in the PNG")
    parser.add_argument("--top", type=int, default=20, help="pixels counted in the printed concentration")
    parser.add_argument("--scale", type=int, default=3, help="PNG pixels per image pixel")
    parser.add_argument("--seed", type=int, default=29)
    parser.add_argument("--out", default="runs/saliency.png")
    args = parser.parse_args(argv)
    if not 0 <= args.action < 7:
        parser.error(f"--action must be in 0..6, got {args.action}")
    tiles, shares = collect(args)
    if not tiles:
        parser.error(f"no {args.phase} frame in {args.steps} steps: pass more --steps")
    grid = np.concatenate(tiles, 0)
    Image.fromarray(grid).resize((grid.shape[1] * args.scale, grid.shape[0] * args.scale), Image.NEAREST).save(args.out)
    result = {"frames": len(shares), "top_share_median": round(float(np.median(shares)), 4), "out": args.out}
    print(result)
    return result


if __name__ == "__main__":
    main()
