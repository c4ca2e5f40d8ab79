"""Training curves from a run folder's ``metrics.csv``: one run's figures, and several runs side by side.

Iterations in which no episode ended log no reward or rates; the curves skip them and show a running mean over the
last ~2 % of the points. Per-episode columns (:data:`PER_EPISODE`) weigh each point by the episodes that ended in its
iteration (the ``episodes`` column; runs logged before it have none and get equal weights), so that an iteration in
which one straggling env finished counts as one episode, not as a whole iteration's worth.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path


def read_metrics(folder: Path) -> tuple[list[float], dict[str, list[float]]]:
    """``(env_steps, {column: values})`` of ``folder / "metrics.csv"``; missing or empty cells are NaN."""
    path = Path(folder) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{folder} holds no metrics.csv (not a monopick train run folder)")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    names = rows[0].keys() if rows else ()
    columns = {
        name: [float(r[name]) if r.get(name) not in (None, "", "nan") else math.nan for r in rows] for name in names
    }
    return columns.get("env_steps", []), columns


PER_EPISODE = ("episode_reward", "episode_length", "grasp_rate", "lift_align_rate", "stack_rate")
"""Columns that are means over the episodes that ended in an iteration."""


def _smoothed(
    steps: list[float], values: list[float], window: int, weights: list[float] | None = None
) -> tuple[list[float], list[float]]:
    """The finite points of a column, each the mean of itself and up to ``window - 1`` finite points before it,
    weighted by ``weights`` (equal weights when None)."""
    weights = [1.0] * len(values) if weights is None else weights
    points = [(x, y, w) for x, y, w in zip(steps, values, weights, strict=True) if math.isfinite(y) and w > 0]
    xs = [x for x, _, _ in points]
    means = []
    for i in range(len(points)):
        span = points[max(0, i - window + 1) : i + 1]
        means.append(sum(y * w for _, y, w in span) / sum(w for _, _, w in span))
    return xs, means


def _column(steps: list[float], columns: dict[str, list[float]], name: str) -> list[float]:
    """One column's values, all NaN for a column the run did not log."""
    return columns.get(name, [math.nan] * len(steps))


def _curve(steps: list[float], columns: dict[str, list[float]], name: str, window: int) -> tuple[list, list]:
    """:func:`_smoothed` of one column, per-episode columns weighted by the episodes behind each point."""
    weights = columns.get("episodes") if name in PER_EPISODE else None
    if weights is not None and not any(math.isfinite(w) for w in weights):
        weights = None  # a run logged before the ``episodes`` column
    return _smoothed(steps, _column(steps, columns, name), window, weights)


def plot_run(folder: Path) -> list[Path]:
    """Reward and actor / critic loss over training (the paper's Figures 5 and 6): ``reward.png``, ``losses.png``.

    A DAgger run has no critic loss: its right panel shows its schedules, the teacher's share of control, the
    learning rate as a fraction of its first value and, with ``teacher_widen_at``, the widening.
    """
    plt = pyplot()
    steps, columns = read_metrics(folder)
    if not steps:
        return []
    window = max(1, len(steps) // 50)
    written = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(*_curve(steps, columns, "episode_reward", window), label="episode reward")
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean episode reward")
    twin = ax.twinx()
    for name in ("grasp_rate", "lift_align_rate", "stack_rate"):
        twin.plot(*_curve(steps, columns, name, window), "--", label=name.replace("_rate", ""))
    twin.set_ylabel("success rate")
    twin.set_ylim(0, 1.02)
    fig.legend(loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))  # the legend row stays clear of the axes
    fig.savefig(folder / "reward.png", dpi=120)
    written.append(folder / "reward.png")
    dagger = any(math.isfinite(v) for v in _column(steps, columns, "teacher_share"))
    panels = (
        ("actor_loss", "imitation loss (variance-weighted MSE)", "dataset"),
        ("teacher_share", "schedules", "teacher's share of control"),
    )
    if not dagger:
        panels = (("actor_loss", "actor loss", "dataset"), ("critic_loss", "critic loss", "dataset"))
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, (name, title, label) in zip(axes, panels, strict=True):
        xs, ys = _curve(steps, columns, name, window)
        ax.plot(xs, ys, label=label)
        if name == "actor_loss" and dagger:
            held_xs, held_ys = _curve(steps, columns, "val_loss", window)
            if held_ys:
                ax.plot(held_xs, held_ys, label="held-out envs")
                ax.legend(fontsize=8)
            if min(ys + held_ys, default=0.0) > 0:
                ax.set_yscale("log")
        if name == "teacher_share":
            lr = _column(steps, columns, "lr")
            if lr and math.isfinite(lr[0]) and lr[0] > 0:
                ax.plot(steps, [v / lr[0] for v in lr], label="lr / first lr")
            widening = _column(steps, columns, "widening")
            if any(math.isfinite(v) and v < 1.0 for v in widening):
                ax.plot(steps, widening, label="widening")
            ax.legend(fontsize=8)
        ax.set_title(title)
        ax.set_xlabel("env steps")
    fig.tight_layout()
    fig.savefig(folder / "losses.png", dpi=120)
    written.append(folder / "losses.png")
    plt.close("all")
    return written


def compare_runs(folders: list[Path], out: Path, metrics: tuple[str, ...] = ("stack_rate", "actor_loss")) -> Path:
    """One panel per metric, one curve per run folder (labelled with the folder's name), against env steps."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.4), squeeze=False)
    for folder in folders:
        steps, columns = read_metrics(folder)
        window = max(1, len(steps) // 50)
        for ax, name in zip(axes[0], metrics, strict=True):
            if name not in columns:
                raise ValueError(f"{folder}/metrics.csv has no column {name!r}")
            ax.plot(*_curve(steps, columns, name, window), label=Path(folder).name)
    for ax, name in zip(axes[0], metrics, strict=True):
        ax.set_title(name)
        ax.set_xlabel("env steps")
        if name.endswith("loss"):
            ax.set_yscale("log")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def pyplot():
    """``matplotlib.pyplot`` on the file-only Agg back end (no display needed); ImportError without matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
