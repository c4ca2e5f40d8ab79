"""Where a trained student's actions leave the expert's: imitation error per action group and per phase.

The expert drives every env, so each policy is scored on the same states; at each step the student's deterministic
action (with its own frame history) is compared with the expert's. The phase of a step comes from the state and the
episode's flags so far: ``far`` (grip site over 5 cm from the white cube in xy, not yet grasped), ``near`` (within
5 cm, not grasped), ``carry`` (grasped, not yet lifted & aligned), ``place`` (lifted & aligned).

    python -m benchmarks.imitation_error --policy monopick/pretrained/paper-pixels.pt --device cpu
    python -m benchmarks.imitation_error ... --perturb mount --perturb-strength 0.05   # the student sees it

Prints one JSON line per (policy, phase) and a markdown table: RMS error of the position part (3 numbers) and the
rotation part (3), the gripper sign's agreement, the share of steps in that phase, and where the expert's gripper is
closed the 95th percentile of the student's gripper action (``closed_grip_p95``: near -1 it is sure, above 0 it
opens the hand in more than 5 % of those steps).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import torch

from benchmarks.common import report
from monopick import EnvConfig, PickPlaceEnv
from monopick.cli_args import unit_float
from monopick.kernels.observe import STATE_SLICES
from monopick.policy import make_policy, trained_image_size
from monopick.render.perturbations import HELD_OUT
from monopick.training.expert import ScriptedExpert

PHASES = ("far", "near", "carry", "place")


def phase_of(state: torch.Tensor, grasped: torch.Tensor, aligned: torch.Tensor) -> torch.Tensor:
    """Index into :data:`PHASES` per env, int64 (N,), from the state (N, 23) and the episode flags (N,) bool."""
    s = STATE_SLICES
    xy_distance = (state[:, s["white_pos"]][:, :2] - state[:, s["grip_pos"]][:, :2]).norm(dim=1)
    phase = torch.where(xy_distance > 0.05, 0, 1)
    phase = torch.where(grasped, 2, phase)
    return torch.where(aligned, 3, phase)


Rollout = Iterator[tuple[int, dict[str, torch.Tensor], torch.Tensor, torch.Tensor]]


def expert_rollout(env: PickPlaceEnv, steps: int) -> Rollout:
    """The scripted expert drives every env of ``env`` for ``steps`` steps: yields ``(step, obs, expert action (N, 7),
    phase index into :data:`PHASES` (N,))`` before each step is taken."""
    expert = ScriptedExpert(env)
    grasped = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
    aligned = torch.zeros_like(grasped)
    obs = env.reset()
    for step in range(steps):
        target = expert(obs)
        yield step, obs, target, phase_of(obs["state"], grasped, aligned)
        obs, _, terminated, truncated, info = env.step(target)
        done = (terminated | truncated).bool()
        grasped = info["grasped"].bool() & ~done
        aligned = info["lifted_aligned"].bool() & ~done


def measure(policy: str, args: argparse.Namespace) -> list[dict]:
    size = args.image_size or trained_image_size(policy) or 64
    look = args.perturb or "none"
    env = PickPlaceEnv(
        EnvConfig(num_envs=args.num_envs, device=args.device, seed=args.seed, image_size=size, appearance=look)
    )
    if args.perturb_strength is not None:
        env.set_appearance_strength(args.perturb_strength)
    student = make_policy(policy, env)
    sums = torch.zeros(len(PHASES), 4, dtype=torch.float64, device=env.device)  # pos sq, rot sq, grip agree, count
    closed_phases, closed_grips = [], []  # the student's gripper action wherever the expert's is closed
    for _, obs, target, phase in expert_rollout(env, args.steps):
        own = student(obs)
        closed = target[:, 6] < 0
        closed_phases.append(phase[closed])
        closed_grips.append(own[closed, 6])
        error = (own - target).double()
        row = torch.stack(
            (
                error[:, :3].square().sum(1),
                error[:, 3:6].square().sum(1),
                ((own[:, 6] >= 0) == (target[:, 6] >= 0)).double(),
                torch.ones_like(error[:, 0]),
            ),
            1,
        )
        sums.index_add_(0, phase, row)
    total = float(sums[:, 3].sum())
    closed_phase, closed_grip = torch.cat(closed_phases), torch.cat(closed_grips).double()
    rows = []
    for i, name in enumerate(PHASES):
        n = float(sums[i, 3])
        grips = closed_grip[closed_phase == i]
        rows.append(
            {
                "benchmark": "imitation_error",
                "policy": policy,
                "perturb": f"{look} x{args.perturb_strength}" if args.perturb_strength is not None else look,
                "phase": name,
                "share": round(n / total, 3),
                "pos_rms": round(float((sums[i, 0] / max(n, 1) / 3) ** 0.5), 4),
                "rot_rms": round(float((sums[i, 1] / max(n, 1) / 3) ** 0.5), 4),
                "gripper_agree": round(float(sums[i, 2] / max(n, 1)), 3),
                "closed_grip_p95": round(float(grips.quantile(0.95)), 2) if grips.numel() else None,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", nargs="+", required=True, help="policy.pt files (or expert / zero)")
    parser.add_argument("--device", default=None)
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=150, help="env steps (the expert stacks in about 80)")
    parser.add_argument("--image-size", type=int, default=None, help="default: the size the policy was trained on")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--perturb", choices=HELD_OUT, default=None, help="the student sees this perturbation")
    parser.add_argument("--perturb-strength", type=unit_float, default=None, help="of --perturb, in [0, 1]")
    args = parser.parse_args()
    if args.perturb_strength is not None and args.perturb is None:
        parser.error("--perturb-strength needs --perturb")
    rows = [row for policy in args.policy for row in measure(policy, args)]
    report(rows, ("policy", "perturb", "phase", "share", "pos_rms", "rot_rms", "gripper_agree", "closed_grip_p95"))


if __name__ == "__main__":
    main()
