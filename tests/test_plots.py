"""Training curves: one run's figures and the side-by-side comparison of several runs, from handmade metrics."""

import csv
import math
import random

import numpy as np
import pytest

from monopick.cli import main as cli
from monopick.training.plots import _curve, read_metrics
from monopick.training.runlog import CSV_COLUMNS


def write_run(folder, rows: int, seed: int) -> list[float]:
    rng = random.Random(seed)
    folder.mkdir(parents=True)
    stack = [rng.random() if i % 3 else float("nan") for i in range(rows)]  # no episode ended in every third row
    with (folder / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for i in range(rows):
            row = {name: rng.random() for name in CSV_COLUMNS}
            row.update(iteration=i + 1, env_steps=1000 * (i + 1), stack_rate=stack[i])
            writer.writerow(row)
    return stack


def test_read_metrics_gives_nan_for_iterations_without_episodes(tmp_path):
    stack = write_run(tmp_path / "a", 12, seed=random.randrange(1 << 30))
    steps, columns = read_metrics(tmp_path / "a")
    assert steps == [1000.0 * (i + 1) for i in range(12)]
    assert [v != v for v in columns["stack_rate"]] == [v != v for v in stack]


def test_compare_plots_runs_side_by_side_and_names_bad_input(tmp_path, capsys):
    for name, seed in (("fs2", 1), ("fs4", 2)):
        write_run(tmp_path / name, 40, seed)
    out = tmp_path / "cmp" / "ablation.png"
    runs = [str(tmp_path / "fs2"), str(tmp_path / "fs4")]
    assert cli(["compare", *runs, "--out", str(out), "--metrics", "stack_rate", "actor_loss", "kl"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert cli(["compare", str(tmp_path / "nope"), "--out", str(out)]) == 2
    assert "holds no metrics.csv" in capsys.readouterr().err
    assert cli(["compare", *runs, "--out", str(out), "--metrics", "no_such_column"]) == 2
    assert "no column 'no_such_column'" in capsys.readouterr().err


def test_per_episode_curves_weigh_each_iteration_by_its_episodes():
    rng = np.random.default_rng(random.randrange(1 << 30))
    n, window = 60, 7
    steps = [1000.0 * (i + 1) for i in range(n)]
    episodes = rng.integers(0, 130, n).astype(float)
    rate = np.where(episodes > 0, rng.random(n), np.nan)
    columns = {"episodes": list(episodes), "grasp_rate": list(rate), "actor_loss": list(rate)}
    xs, ys = _curve(steps, columns, "grasp_rate", window)
    kept = np.flatnonzero(episodes > 0)
    assert xs == [steps[i] for i in kept]
    for j, y in enumerate(ys):
        span = kept[max(0, j - window + 1) : j + 1]
        assert y == pytest.approx(np.sum(rate[span] * episodes[span]) / np.sum(episodes[span]), rel=1e-12)
    # Losses are per iteration, not per episode: equal weights.
    _, losses = _curve(steps, columns, "actor_loss", window)
    assert losses[-1] == pytest.approx(np.mean(rate[kept[-window:]]), rel=1e-12)


def test_one_straggling_episode_moves_the_rate_curve_by_its_share():
    steps = [1.0, 2.0, 3.0, 4.0]
    columns = {"episodes": [128.0, 128.0, 128.0, 1.0], "grasp_rate": [0.0, 0.0, 0.0, 1.0]}
    assert _curve(steps, columns, "grasp_rate", 4)[1][-1] == pytest.approx(1.0 / 385.0)
    # A run logged before the ``episodes`` column weighs iterations equally.
    old = {"episodes": [math.nan] * 4, "grasp_rate": [0.0, 0.0, 0.0, 1.0]}
    assert _curve(steps, old, "grasp_rate", 4)[1][-1] == pytest.approx(0.25)
