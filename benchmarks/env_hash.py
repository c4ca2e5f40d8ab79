"""Fingerprints of the env's behaviour, to show that a refactor changed nothing: SHA-256 of every ``obs["rgb"]``
byte, and separately of the state, CPE, reward, flags and episode counters, over random-action steps.

    python -m benchmarks.env_hash                      # 32 CPU worlds, 64x64, 60 steps, seed 0
    PYTHONPATH=../old-checkout python benchmarks/env_hash.py    # another version's env, by this script
"""

from __future__ import annotations

import argparse
import hashlib

import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv


def fingerprints(num_envs: int, steps: int, image_size: int, seed: int) -> dict[str, str]:
    env = PickPlaceEnv(EnvConfig(num_envs=num_envs, device="cpu", seed=seed, image_size=image_size))
    obs = env.reset()
    actions = torch.Generator().manual_seed(1234)
    rgb, rest = hashlib.sha256(), hashlib.sha256()
    rgb.update(obs["rgb"].numpy().tobytes())
    rest.update(obs["state"].numpy().tobytes())
    rest.update(obs["cpe"].numpy().tobytes())
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(torch.rand(num_envs, 7, generator=actions) * 2 - 1)
        rgb.update(obs["rgb"].numpy().tobytes())
        for x in (obs["state"], obs["cpe"], reward, terminated, truncated, info["grasped"], info["episode_steps"],
                  info["episode_return"]):  # fmt: skip
            rest.update(x.numpy().tobytes())
    return {"rgb": rgb.hexdigest(), "rest": rest.hexdigest()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    for name, digest in fingerprints(args.num_envs, args.steps, args.image_size, args.seed).items():
        print(name, digest)


if __name__ == "__main__":
    main()
