"""Speed against fidelity: the physics settings that buy speed, and what each costs the task.

    python -m benchmarks.fidelity --device cpu --num-envs 32            # CPU, small N (a few minutes)
    python -m benchmarks.fidelity --device cuda --num-envs 4096 --episodes 256

For every setting (substeps per policy step, MuJoCo-Warp's solver and line-search iterations, integrator, friction
cone; :data:`SETTINGS`), on the same draws of the scene:

- env-steps/s of the full step under the scripted expert (no rendering: 8x8 images), after a warm-up;
- the scripted expert's Table 1 over ``--episodes`` fresh episodes (grasp, lift & align, stack);
- drift: the reference setting's expert actions replayed open loop for ``--drift-steps`` steps; the white cube's
  largest distance from its reference path (median and largest over the worlds) [mm]. Open loop, a grasp that
  slips under one setting drifts for the rest of the replay: the drift says where paths part, the stack rate what
  that costs.

The fastest setting whose expert still stacks at >= 99 % of the episodes is named at the end.
"""

from __future__ import annotations

import argparse
import time

import torch
import warp as wp

from benchmarks.common import report
from monopick import EnvConfig, PickPlaceEnv
from monopick.evaluate import run_episodes
from monopick.sim.config import resolve_device
from monopick.training.expert import ScriptedExpert

REFERENCE = {"physics_substeps": 2, "solver_iterations": 20, "solver_ls_iterations": 10,
             "solver_integrator": "implicitfast", "solver_cone": "elliptic"}  # fmt: skip
SETTINGS: dict[str, dict] = {
    "reference": {},
    "substeps 1": {"physics_substeps": 1},
    "substeps 4": {"physics_substeps": 4},
    "iterations 10": {"solver_iterations": 10},
    "iterations 5": {"solver_iterations": 5},
    "ls iterations 4": {"solver_ls_iterations": 4},
    "euler": {"solver_integrator": "euler"},
    "pyramidal cone": {"solver_cone": "pyramidal"},
    "substeps 1, iterations 10": {"physics_substeps": 1, "solver_iterations": 10},
}


def _config(args: argparse.Namespace, settings: dict, **extra) -> EnvConfig:
    return EnvConfig(num_envs=args.num_envs, device=args.device, seed=args.seed, image_size=8,
                     validate_actions=False, **{**REFERENCE, **settings, **extra})  # fmt: skip


def _reference_replay(args: argparse.Namespace) -> tuple[list[torch.Tensor], torch.Tensor]:
    """The reference expert's actions per step and the white cube's path (T, N, 3), without resets."""
    env = PickPlaceEnv(_config(args, {}, autoreset=False, episode_length=args.drift_steps + 1))
    expert = ScriptedExpert(env)
    obs = env.reset()
    actions, path = [], []
    for _ in range(args.drift_steps):
        action = expert(obs).clone()
        obs, *_ = env.step(action)
        actions.append(action)
        path.append(obs["state"][:, :3].clone())
    return actions, torch.stack(path)


def _drift(args: argparse.Namespace, settings: dict, actions: list[torch.Tensor], path: torch.Tensor) -> torch.Tensor:
    env = PickPlaceEnv(_config(args, settings, autoreset=False, episode_length=args.drift_steps + 1))
    env.reset()
    gaps = []
    for t, action in enumerate(actions):
        obs, *_ = env.step(action)
        gaps.append((obs["state"][:, :3] - path[t]).norm(dim=1))
    return 1e3 * torch.stack(gaps).amax(dim=0)  # (N,) mm


def _speed(args: argparse.Namespace, env: PickPlaceEnv) -> float:
    expert = ScriptedExpert(env)
    obs = env.reset()
    for _ in range(3):
        obs, *_ = env.step(expert(obs))
    wp.synchronize_device(env.wp_device)
    start = time.perf_counter()
    for _ in range(args.speed_steps):
        obs, *_ = env.step(expert(obs))
    wp.synchronize_device(env.wp_device)
    return args.num_envs * args.speed_steps / (time.perf_counter() - start)


def measure(args: argparse.Namespace, chosen: dict[str, dict]) -> list[dict]:
    actions, path = _reference_replay(args)
    rows = []
    for name, settings in chosen.items():
        env = PickPlaceEnv(_config(args, settings))
        records = run_episodes(env, ScriptedExpert(env), args.episodes, progress=False)
        drift = _drift(args, settings, actions, path)
        rows.append({
            "setting": name, "device": str(env.device), "num_envs": args.num_envs,
            "env_steps_per_s": round(_speed(args, env)), "episodes": args.episodes,
            "grasp": int(records.grasped.sum()), "lift_align": int(records.lifted_aligned.sum()),
            "stack": int(records.stacked.sum()),
            "drift_median_mm": round(float(drift.median()), 2), "drift_max_mm": round(float(drift.max()), 2),
        })  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None, help="default: cuda:0 if present, else cpu")
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--episodes", type=int, default=64, help="fresh expert episodes per setting")
    parser.add_argument("--drift-steps", type=int, default=150, help="policy steps of the open-loop replay")
    parser.add_argument("--speed-steps", type=int, default=20, help="timed policy steps")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--only", nargs="+", choices=list(SETTINGS), default=None, help="a subset of the settings")
    args = parser.parse_args()
    args.device = resolve_device(args.device)
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    keep = {"reference", *(args.only or SETTINGS)}
    rows = measure(args, {name: settings for name, settings in SETTINGS.items() if name in keep})
    report(rows, list(rows[0]))
    reference = rows[0]
    keeps = [r for r in rows if r["stack"] >= 0.99 * r["episodes"]]
    fastest = max(keeps, key=lambda r: r["env_steps_per_s"], default=None)
    if fastest is not None:
        speedup = fastest["env_steps_per_s"] / reference["env_steps_per_s"]
        print(
            f"\nfastest setting with the expert at >= 99 % stacks: {fastest['setting']} ({speedup:.2f}x the reference)"
        )
    else:
        print("\nno setting keeps the expert at >= 99 % stacks")


if __name__ == "__main__":
    main()
