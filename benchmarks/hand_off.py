"""Which part of a student's action fails it: closed-loop episodes with one part of the action handed to the expert.

The student drives every env, with its own frame history; in each row one group of its action (the gripper, the
arm's translation, its rotation, or all six arm numbers) is replaced at every step by what the scripted expert (which
reads the privileged state) would do there. If handing over the gripper brings the stacks back under a perturbation,
the student's gripper decision is what breaks; if only the arm does, it is where it moves. Rows are Table 1's, on
the same draw (``--seed``) for every part, with the failure causes of :mod:`monopick.evaluate`.

    python -m benchmarks.hand_off --policy monopick/pretrained/paper-pixels-camera.pt --perturb mount --device cpu
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import torch

from benchmarks.common import report
from monopick import PickPlaceEnv
from monopick.cli_args import unit_float
from monopick.evaluate import run_episodes
from monopick.policy import Policy, make_policy, policy_env_config
from monopick.render.perturbations import HELD_OUT
from monopick.training.expert import ScriptedExpert

PARTS: dict[str, slice] = {
    "none": slice(0, 0),
    "gripper": slice(6, 7),
    "translation": slice(0, 3),
    "xy": slice(0, 2),
    "height": slice(2, 3),
    "rotation": slice(3, 6),
    "arm": slice(0, 6),
    "all": slice(0, 7),
}
"""Which of the 7 action numbers (translation 0-2: world x, y, z; rotation 3-5; gripper 6) the expert sets, per
``--part`` (``xy`` and ``height``: the translation's horizontal and vertical parts apart)."""


def handed_off(student: Policy, expert: Policy, part: str) -> Policy:
    """``student``'s action (N, 7) with the numbers of ``PARTS[part]`` taken from ``expert``; both are called at every
    step, so a student's frame history keeps up."""
    if part not in PARTS:
        raise ValueError(f"part must be one of {tuple(PARTS)}, got {part!r}")
    columns = PARTS[part]

    def act(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        action = student(obs).clone()
        action[:, columns] = expert(obs)[:, columns]
        return action

    return act


def measure(
    policy: str,
    parts: Sequence[str],
    episodes: int,
    device: str | None = None,
    seed: int = 0,
    perturb: str | None = None,
    strength: float | None = None,
    **env_settings,
) -> list[dict]:
    """One Table 1 row per part handed to the expert (``"none"``: the student alone), each on a fresh env of the
    same draw; ``env_settings`` go to :class:`EnvConfig` (e.g. ``renderer="none"`` for a state policy)."""
    rows = []
    for part in parts:
        run = {"num_envs": min(episodes, 256), "device": device, "seed": seed, "appearance": perturb or "none"}
        cfg = policy_env_config(policy, **{**run, **env_settings})
        env = PickPlaceEnv(cfg)
        if perturb is not None and strength is not None:
            env.set_appearance_strength(strength)
        mixed = handed_off(make_policy(policy, env, seed), ScriptedExpert(env), part)
        row = run_episodes(env, mixed, episodes, progress=False).row(policy, policy_dt=cfg.policy_dt)
        look = "none" if perturb is None else perturb if strength is None else f"{perturb} x{strength:g}"
        failures = ", ".join(f"{k} {v}" for k, v in row.pop("failures").items() if v)
        rows.append({"benchmark": "hand_off", **row, "perturb": look, "expert_sets": part, "failures": failures})
    return rows


def plot_rows(rows: Sequence[dict], path: str | Path) -> Path:
    """Bars of stacks (dark) and grasps (light) of ``episodes`` per row, grouped by policy and perturbation, one bar
    per part handed to the expert; written to ``path`` (PNG)."""
    from monopick.training.plots import pyplot

    plt = pyplot()
    groups = list(dict.fromkeys((Path(r["policy"]).stem, r["perturb"]) for r in rows))
    parts = list(dict.fromkeys(r["expert_sets"] for r in rows))
    width = 0.8 / len(parts)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(groups) * len(parts) / 2), 4.0))
    for j, part in enumerate(parts):
        for i, group in enumerate(groups):
            row = next(
                (r for r in rows if (Path(r["policy"]).stem, r["perturb"]) == group and r["expert_sets"] == part), None
            )
            if row is None:
                continue
            x = i + (j - (len(parts) - 1) / 2) * width
            ax.bar(x, row["grasp"], width * 0.9, color=f"C{j}", alpha=0.3)
            ax.bar(x, row["stack"], width * 0.9, color=f"C{j}", label=f"expert sets: {part}" if i == 0 else None)
            ax.text(x, row["stack"] + 1, str(row["stack"]), ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(groups)), [f"{name}\n{look}" for name, look in groups], fontsize=8)
    ax.set_ylabel(f"of {rows[0]['episodes']} episodes: stacks (grasps light)")
    ax.set_title("the student's action with one part set by the scripted expert (benchmarks.hand_off)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", nargs="+", required=True, help="policy.pt files (or zero / random)")
    parser.add_argument("--part", nargs="+", choices=tuple(PARTS), default=["none", "gripper", "arm"],
                        help="the parts handed to the expert, one row each")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--device", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--perturb", choices=HELD_OUT, default=None, help="the student sees this perturbation")
    parser.add_argument("--perturb-strength", type=unit_float, default=None, help="of --perturb, in [0, 1]")
    parser.add_argument("--plot", default=None, help="also write the rows as a bar chart to this PNG")
    args = parser.parse_args(argv)
    if args.perturb_strength is not None and args.perturb is None:
        parser.error("--perturb-strength needs --perturb")
    if args.episodes < 1:
        parser.error(f"--episodes must be positive, got {args.episodes}")
    look = (args.perturb, args.perturb_strength)
    rows = [
        row
        for policy in args.policy
        for row in measure(policy, args.part, args.episodes, args.device, args.seed, *look)
    ]
    report(rows, ("policy", "perturb", "expert_sets", "grasp", "lift_align", "stack", "mean_steps", "failures"))
    if args.plot:
        print(f"plot: {plot_rows(rows, args.plot)}")


if __name__ == "__main__":
    main()
