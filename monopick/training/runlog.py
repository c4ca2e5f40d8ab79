"""The run's metrics log: ``metrics.csv`` with fixed columns, and the same scalars for TensorBoard when it is
installed. One row per training iteration; per-episode columns are means over the episodes that ended in it
(``episodes`` says how many), those that began with the cube in the gripper apart (``grasped_start_*``, and at
the stack pose ``stack_start_*``); ``widening`` is the share of DAgger's scheduled ranges in use
(``DaggerConfig.teacher_widen_at``); ``collect_s`` / ``update_s`` [s] split the iteration's time between the env
steps (with the actor's and teacher's forward passes) and the learner's update, on rank 0."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

CSV_COLUMNS = (
    "iteration", "env_steps", "wall_s", "steps_per_s", "collect_s", "update_s", "episodes", "episode_reward",
    "episode_length", "grasp_rate", "lift_align_rate", "stack_rate", "r_dis", "r_lif", "r_ali", "r_sta",
    "actor_loss", "critic_loss", "kl", "clip_fraction", "entropy", "lr", "teacher_share", "val_loss",
    "widening", "physics_resets", "nonfinite_actions", "solver_overflow_worlds",
    "grasped_start_lift_align_rate", "grasped_start_stack_rate", "stack_start_stack_rate",
)  # fmt: skip
FROM_RUNNER = {
    "episodes": "episode/episodes",
    "episode_reward": "episode/episode_return",
    "episode_length": "episode/episode_length",
    "grasp_rate": "episode/grasped_rate",
    "lift_align_rate": "episode/lifted_aligned_rate",
    "stack_rate": "episode/stacked_rate",
    "r_dis": "episode/r_dis",
    "r_lif": "episode/r_lif",
    "r_ali": "episode/r_ali",
    "r_sta": "episode/r_sta",
    "steps_per_s": "time/steps_per_s",
    "collect_s": "time/collect_s",
    "update_s": "time/update_s",
    "physics_resets": "episode/physics_resets",
    "nonfinite_actions": "episode/nonfinite_actions",
    "solver_overflow_worlds": "episode/solver_overflow",
    "grasped_start_lift_align_rate": "episode/grasped_start_lifted_aligned_rate",
    "grasped_start_stack_rate": "episode/grasped_start_stacked_rate",
    "stack_start_stack_rate": "episode/stack_start_stacked_rate",
}


def row_from_metrics(iteration: int, env_steps: int, wall_s: float, metrics: dict[str, float]) -> dict[str, float]:
    """The CSV row of one iteration from a runner's metrics (NaN for what the runner did not report)."""
    row = {"iteration": iteration, "env_steps": env_steps, "wall_s": wall_s}
    row.update({k: float(metrics.get(FROM_RUNNER.get(k, k), math.nan)) for k in CSV_COLUMNS[3:]})
    return row


def _upgrade_columns(path: Path) -> None:
    """Rewrite a ``metrics.csv`` of an older version under today's :data:`CSV_COLUMNS` (new columns empty), so
    that a resumed run appends rows that match its header."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
        f.seek(0)
        header = next(csv.reader(f), [])
    if tuple(header) == CSV_COLUMNS:
        return
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


class MetricLog:
    """CSV (fixed columns) and, when tensorboard is installed, TensorBoard scalars."""

    def __init__(self, folder: Path, resume: bool) -> None:
        self.path = folder / "metrics.csv"
        keep = resume and self.path.is_file()
        if keep:
            _upgrade_columns(self.path)
        self.file = self.path.open("a" if keep else "w", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=CSV_COLUMNS)
        if not keep:
            self.writer.writeheader()
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(folder / "tb"))
        except ImportError:
            self.tb = None

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()
        if self.tb is not None:
            for key in CSV_COLUMNS[2:]:
                if isinstance(row[key], float) and math.isfinite(row[key]):
                    self.tb.add_scalar(key, row[key], row["env_steps"])

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()
