"""Gradient evaluations per second of the differentiable camera (:class:`monopick.diff.camera.SoftCamera`): one
soft render of N worlds (colour and depth) forward, and forward plus backward to the body poses, the camera poses
and the colours, beside the hard ray caster's frame on the same states; and the memory a render keeps for its
backward, per world.

    python -m benchmarks.grad_camera --device cpu --num-envs 16 --sizes 64
    python -m benchmarks.grad_camera --device cuda --num-envs 1024 4096 --sizes 64
"""

from __future__ import annotations

import argparse

import torch
import warp as wp

from benchmarks.common import median_seconds, report
from monopick import EnvConfig, PickPlaceEnv
from monopick.diff.camera import SoftCamera, to_srgb
from monopick.kernels import soft_raycast
from monopick.render.camera import look_at
from monopick.sim.config import resolve_device


def measure(num_envs: int, size: int, args: argparse.Namespace) -> dict:
    env = PickPlaceEnv(EnvConfig(num_envs=num_envs, device=args.device, image_size=size, seed=1))
    env.reset()
    device = env.model.device
    body_q = wp.to_torch(env.state.body_q).view(num_envs, -1, 7).clone()
    white = body_q[:, env.index.white, :3].cpu().double()
    eyes = white + torch.tensor([0.03, -0.02, 0.25], dtype=torch.float64)
    poses = torch.tensor([list(look_at(e.tolist(), c.tolist())) for e, c in zip(eyes, white, strict=True)],
                         dtype=torch.float32, device=body_q.device)  # fmt: skip
    camera = SoftCamera(env.camera.camera)
    colors = camera.base_colors.clone()
    body_q.requires_grad_()
    poses.requires_grad_()
    colors.requires_grad_()
    target = torch.rand(num_envs, 3, size, size, device=body_q.device)

    def forward() -> None:
        with torch.no_grad():
            camera.render(body_q, poses, colors, edge_px=1.0)

    def forward_backward() -> None:
        rgb, depth = camera.render(body_q, poses, colors, edge_px=1.0)
        ((to_srgb(rgb) - target).square().mean() + depth.mean()).backward()

    hard_bytes = torch.empty(num_envs, 3, size, size, dtype=torch.uint8, device=body_q.device)
    hard_poses = wp.from_torch(poses.detach(), dtype=wp.transform)

    def hard() -> None:
        env.camera.camera.render(env.state.body_q, hard_poses, wp.from_torch(hard_bytes))

    timing = {"steps": args.steps, "warmup": 1, "repeats": args.repeats}
    cases = {"hard": hard, "forward": forward, "forward_backward": forward_backward}
    seconds = {name: median_seconds(fn, device, **timing) / args.steps for name, fn in cases.items()}
    pixels = size * size
    # kept for the backward: the layer lists (index, two floats per layer) and the images with their gradients
    kept = pixels * soft_raycast.LAYERS * 3 * 4 + pixels * 4 * 4 * 2
    return {"device": str(device), "num_envs": num_envs, "size": size,
            "hard_ms": round(1e3 * seconds["hard"], 2), "soft_forward_ms": round(1e3 * seconds["forward"], 2),
            "soft_forward_backward_ms": round(1e3 * seconds["forward_backward"], 2),
            "grad_evals_per_s": round(1.0 / seconds["forward_backward"], 2),
            "world_grad_evals_per_s": round(num_envs / seconds["forward_backward"]),
            "kept_kib_per_world": round(kept / 1024, 1)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None, help="default: cuda:0 if present, else cpu")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64])
    parser.add_argument("--steps", type=int, default=3, help="renders per timed repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    args.device = resolve_device(args.device)
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    rows = [measure(n, size, args) for n in args.num_envs for size in args.sizes]
    report(rows, list(rows[0]))


if __name__ == "__main__":
    main()
