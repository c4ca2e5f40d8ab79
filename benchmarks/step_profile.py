"""Where an environment step spends its time: each stage timed alone (synchronise, clock, median of repeats).

    python -m benchmarks.step_profile --device cuda --num-envs 4096

Stages: ``ik`` (actions to joint targets), ``physics`` (substeps; a CUDA graph on a GPU), ``evaluate`` (reward and
episode kernels), ``reset`` (reset kernel + forward kinematics), ``kinematics`` (pytorch-kinematics pose and
Jacobian), ``gather`` (observation kernel), ``render`` (camera), ``check`` (action validation).
"""

from __future__ import annotations

import argparse

import torch
import warp as wp

from benchmarks.common import median_seconds, report
from monopick import EnvConfig, PickPlaceEnv


def stages(env: PickPlaceEnv, actions: torch.Tensor) -> dict:
    def physics() -> None:
        if env._graph is not None:
            wp.capture_launch(env._graph)
        else:
            env._simulate()

    return {
        "check": lambda: env._check_actions(actions),
        "ik": lambda: env._apply_actions(actions),
        "physics": physics,
        "evaluate": env._evaluate,
        "reset": env._reset_done_worlds,
        "kinematics": lambda: env.kinematics.pose_and_jacobian(env.joint_q[:, 0:6]),
        "gather": lambda: env._gather(env._wp["obs_state"]),
        "render": lambda: env.camera.render(env.state, env._camera_poses, env._wp["obs_rgb"]),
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
