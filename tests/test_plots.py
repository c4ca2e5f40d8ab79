"""Training curves: one run's figures and the side-by-side comparison of several runs, from handmade metrics."""

import csv
import random

from monopick.cli import main as cli
from monopick.plots import read_metrics
from monopick.train import CSV_COLUMNS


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
