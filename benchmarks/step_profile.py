"""Where an environment step spends its time: each stage timed alone (synchronise, clock, median of repeats).

    python -m benchmarks.step_profile --device cuda --num-envs 4096

Stages, in the order a step runs them: ``check`` (action validation), ``ik`` (actions to joint targets),
``physics`` (substeps; a CUDA graph on a GPU), ``evaluate`` (reward and episode kernels), ``reset`` (reset kernel +
forward kinematics), ``kinematics`` (pytorch-kinematics pose and Jacobian), ``gather`` (observation kernel),
``render`` (camera); then the whole ``step``.
"""

from __future__ import annotations

import argparse

import torch

from benchmarks.common import median_seconds, report
from monopick import EnvConfig, PickPlaceEnv


def stages(env: PickPlaceEnv, actions: torch.Tensor) -> dict:
    """The step's stages (the env's own stage methods, each timed alone) and the whole step."""
    return {
        "check": lambda: env.check_actions(actions),
        "ik": lambda: env._apply_actions(actions),
        "physics": env.physics.step,
        "evaluate": env._evaluate,
        "reset": env._reset_done_worlds,
        "kinematics": env._kinematics,
        "gather": env._gather,
        "render": env._render,
        "step": lambda: env.step(actions),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--renderer", default="warp", choices=("warp", "newton"))
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    env = PickPlaceEnv(
        EnvConfig(num_envs=args.num_envs, device=args.device, image_size=args.image_size, renderer=args.renderer)
    )
    env.reset()
    actions = torch.rand(args.num_envs, 7, device=env.device) * 2 - 1
    rows = []
    for name, fn in stages(env, actions).items():
        seconds = median_seconds(fn, env.wp_device, args.steps, warmup=3, repeats=3)
        rows.append(
            {
                "card": env.wp_device.name,
                "num_envs": args.num_envs,
                "stage": name,
                "ms": round(1e3 * seconds / args.steps, 3),
            }
        )
    report(rows, ("card", "num_envs", "stage", "ms"))


if __name__ == "__main__":
    main()
