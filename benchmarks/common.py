"""Timing and reporting shared by the benchmark scripts."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence

import warp as wp


def median_seconds(step: Callable[[], None], device: wp.context.Device, steps: int, warmup: int, repeats: int) -> float:
    """Median wall time of ``steps`` calls of ``step`` over ``repeats`` runs, after ``warmup`` untimed calls.

    The device is synchronised before each clock read, so asynchronous GPU work is counted.
    """
    for _ in range(warmup):
        step()
    times = []
    for _ in range(repeats):
        wp.synchronize_device(device)
        begin = time.perf_counter()
        for _ in range(steps):
            step()
        wp.synchronize_device(device)
        times.append(time.perf_counter() - begin)
    return statistics.median(times)


def report(rows: Sequence[dict], columns: Sequence[str]) -> None:
    """Print each row as a JSON line as it is, then all of them as a markdown table of ``columns``."""
    for row in rows:
        print(json.dumps(row), flush=True)
    print("\n| " + " | ".join(columns) + " |\n|" + "---|" * len(columns))
    for row in rows:
        cells = [f"{row[c]:,.0f}" if isinstance(row[c], float) and row[c] >= 1000 else str(row[c]) for c in columns]
        print("| " + " | ".join(cells) + " |")
