"""The whole benchmark suite in one command: physics, rendering (ours vs Newton's), env step, PPO training.

    python -m benchmarks                      # small sizes on whatever device there is
    python -m benchmarks --gpu                # the GPU sweep: N = 1 .. 16384, images 64 .. 300
    python -m benchmarks --only env_step physics --num-envs 1 4 16

Each benchmark runs in its own process (so GPU memory and compiled state do not leak between them) and prints JSON
lines; the suite collects them into ``OUT/results.json`` (with the card, package versions, commit and the command
of each run), ``OUT/results.md`` (one table per benchmark) and ``OUT/throughput.png`` (throughput and cost per env
against N).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

BENCHMARKS = ("physics", "render", "env_step", "train_step")
CPU_SWEEP = {"num_envs": [1, 4], "sizes": [32]}
GPU_SWEEP = {"num_envs": [1, 16, 256, 1024, 4096, 16384], "sizes": [64, 84, 128, 300]}


def _commands(name: str, num_envs: list[int], sizes: list[int], device: str | None, quick: bool) -> list[list[str]]:
    py = [sys.executable]
    dev = ["--device", device] if device else []
    ns = [str(n) for n in num_envs]
    if name == "physics":
        return [[*py, "-m", "benchmarks.physics", *dev, "--num-envs", *ns, *(["--steps", "5"] if quick else [])]]
    if name == "render":
        sizes_arg = ["--sizes", *(str(s) for s in sizes)]
        return [[*py, "-m", "benchmarks.render", "--scene", "monopick", *dev, "--num-envs", *ns, *sizes_arg]
                + (["--repeats", "2", "--warmup", "1"] if quick else [])]  # fmt: skip
    if name == "env_step":
        steps = ["--steps", "3", "--warmup", "1", "--repeats", "1"] if quick else []
        return [
            [*py, "-m", "benchmarks.env_step", *dev, "--num-envs", *ns, "--image-size", str(s), *steps] for s in sizes
        ]
    big = [n for n in num_envs if n >= 2] or [2]
    extra = ["--iterations", "1", "--warmup", "0", "--horizon", "4"] if quick else []
    size = max(32, sizes[0])
    return [
        [*py, "-m", "benchmarks.train_step", *dev, "--num-envs", str(n), "--image-size", str(size), *extra] for n in big
    ]


def _metadata() -> dict:
    versions = {}
    for package in ("warp-lang", "newton", "mujoco-warp", "torch", "pytorch-kinematics"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = None
    return {"date": time.strftime("%Y-%m-%d %H:%M"), "host": platform.node(), "versions": versions, "commit": commit}


def _plot(results: list[dict], path: Path) -> None:
    from monopick.training.plots import pyplot

    plt = pyplot()
    fig, (rate_ax, cost_ax) = plt.subplots(1, 2, figsize=(10, 4))
    series: dict[str, list[tuple[int, float]]] = {}
    for row in results:
        rate = row.get("env_steps_per_s") or row.get("ours_images_per_s")
        if rate:
            label = f"{row['benchmark']} {row.get('image_size') or row.get('size') or ''}".strip()
            series.setdefault(label, []).append((int(row["num_envs"]), float(rate)))
    for label, points in sorted(series.items()):
        points.sort()
        n = [p[0] for p in points]
        rate = [p[1] for p in points]
        rate_ax.plot(n, rate, "o-", label=label)
        cost_ax.plot(n, [1e6 * k / r for k, r in zip(n, rate, strict=True)], "o-", label=label)
    for ax, ylabel in ((rate_ax, "steps (images) / s"), (cost_ax, "cost per env per step [us x N]")):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("N (parallel envs)")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
    cost_ax.set_ylabel("wall time per step x N / N [us per env-step]")
    rate_ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _markdown(results: list[dict]) -> str:
    lines = []
    for name in BENCHMARKS:
        rows = [r for r in results if r["benchmark"] == name]
        if not rows:
            continue
        keys = [k for k in rows[0] if k not in ("benchmark", "command")]
        lines += [f"## {name}", "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        for row in rows:
            cells = [f"{row.get(k):,.0f}" if isinstance(row.get(k), float) and row.get(k) >= 1000 else str(row.get(k))
                     for k in keys]  # fmt: skip
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", choices=BENCHMARKS, default=list(BENCHMARKS))
    parser.add_argument("--device", default=None)
    parser.add_argument("--gpu", action="store_true", help="use the GPU sweep of N and image sizes")
    parser.add_argument("--num-envs", type=int, nargs="+", default=None)
    parser.add_argument("--sizes", type=int, nargs="+", default=None)
    parser.add_argument("--quick", action="store_true", help="fewest steps and repeats (for the test suite)")
    parser.add_argument("--out", default="benchmarks/out")
    args = parser.parse_args(argv)
    sweep = GPU_SWEEP if args.gpu else CPU_SWEEP
    num_envs, sizes = args.num_envs or sweep["num_envs"], args.sizes or sweep["sizes"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, failures = [], []
    for name in args.only:
        for command in _commands(name, num_envs, sizes, args.device, args.quick):
            print("$", " ".join(command[1:]), flush=True)
            done = subprocess.run(command, capture_output=True, text=True)
            rows = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
            for row in rows:
                row.setdefault("benchmark", name)
                row["command"] = " ".join(["python", *command[1:]])
            results += rows
            if done.returncode != 0 or not rows:
                failures.append((name, done.returncode, done.stderr[-2000:]))
                print(done.stderr[-2000:], file=sys.stderr)
    report = {"meta": _metadata(), "results": results}
    cards = sorted({r.get("card") for r in results if r.get("card")})
    report["meta"]["cards"] = cards
    (out / "results.json").write_text(json.dumps(report, indent=1))
    (out / "results.md").write_text(
        f"Cards: {', '.join(cards)}; commit {report['meta']['commit']}\n\n" + _markdown(results)
    )
    _plot(results, out / "throughput.png")
    print(_markdown(results))
    print(f"written: {out / 'results.json'}, {out / 'results.md'}, {out / 'throughput.png'}")
    for name, code, _ in failures:
        print(f"benchmark {name} failed (exit {code})", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
