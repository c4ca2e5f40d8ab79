"""``monopick grad-demo pose|mount|sysid``: recover hidden parameters per world by gradient descent through the
differentiable kit, beside a gradient-free (1+1)-ES given as many forward evaluations.

- ``pose``: the white cube's position and yaw from an eye-in-hand image (soft camera, :mod:`monopick.diff.demo_pose`);
- ``mount``: the wrist camera's mounting offset from four views (:mod:`monopick.diff.demo_mount`);
- ``sysid``: a cube's friction and mass from its sliding path (physics, :mod:`monopick.diff.demo_sysid`).

Writes ``OUT/summary.json`` (both methods: success rate, median errors, evaluations, wall time), ``OUT/curves.png``
(median loss and success rate per evaluation) and ``OUT/result.png`` (the target, the starting guess and each
method's estimate, for the first worlds); ``--json`` prints the summary as one line.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import torch
import warp as wp

from .cli_args import in_flag_words, positive_int
from .diff.search import Problem, SearchResult, evolution_strategy, gradient_descent
from .sim.config import resolve_device

DEMOS: dict[str, dict] = {
    "pose": {"iterations": 60, "lr": 0.05, "doc": "the white cube's x, y and yaw from one eye-in-hand image"},
    "mount": {"iterations": 150, "lr": 0.05, "doc": "the wrist camera's mounting offset from four views"},
    "sysid": {"iterations": 30, "lr": 1.0, "doc": "a sliding cube's friction coefficient and mass from its path"},
}
SHOWN_WORLDS = 4


def _problem(name: str, num_envs: int, seed: int, device: str) -> tuple[Problem, dict]:
    if name == "pose":
        from .diff.demo_pose import pose_problem as make
    elif name == "mount":
        from .diff.demo_mount import mount_problem as make
    else:
        from .diff.demo_sysid import sysid_problem as make
    return make(num_envs, seed, device)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="monopick grad-demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("demo", choices=list(DEMOS), help="which parameters to recover")
    parser.add_argument("--num-envs", type=positive_int, default=8, help="worlds, each with its own hidden truth")
    parser.add_argument("--seed", type=int, default=0, help="draws the truths and the starting guesses")
    parser.add_argument(
        "--device", default=None, help="warp/torch device (default: cuda:0 if a GPU is present, else cpu)"
    )
    parser.add_argument(
        "--iterations", type=positive_int, default=None, help="evaluations per method (default: the demo's own)"
    )
    parser.add_argument("--out", default=None, help="folder for summary.json and the figures (default: runs/grad_DEMO)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def run(args: argparse.Namespace) -> dict:
    """Both methods on one draw of the demo's problem; writes the outputs and returns the summary."""
    device = resolve_device(args.device)
    settings = DEMOS[args.demo]
    iterations = args.iterations or settings["iterations"]
    out = Path(args.out or f"runs/grad_{args.demo}")
    problem, figure = _problem(args.demo, args.num_envs, args.seed, device)
    initial_errors = {k: float(v.median()) for k, v in problem.errors(problem.initial).items()}
    gradient = gradient_descent(problem, iterations, lr=settings["lr"], quiet=args.quiet)
    # as many evaluations as the gradient made (L-BFGS's line search may finish a step past the budget)
    search = evolution_strategy(problem, gradient.evaluations, seed=args.seed, quiet=args.quiet)
    summary = {
        "demo": args.demo,
        "worlds": args.num_envs,
        "device": device,
        "seed": args.seed,
        "initial_median_errors": initial_errors,
        "success_rate": gradient.success_rate,
        "baseline_success_rate": search.success_rate,
        "gradient": gradient.summary(),
        "baseline": search.summary(),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    summary["figures"] = _figures(args.demo, problem, figure, gradient, search, out)
    return summary


def _figures(demo: str, problem: Problem, figure: dict, gradient: SearchResult, search: SearchResult,
             out: Path) -> list[str]:  # fmt: skip
    try:
        from .training.plots import pyplot

        plt = pyplot()
    except ImportError:
        print("monopick grad-demo: matplotlib is not installed (pip install monopick[train]): no figures")
        return []
    fig, (loss_ax, rate_ax) = plt.subplots(1, 2, figsize=(10, 3.6))
    for result in (gradient, search):
        loss_ax.plot(range(1, len(result.loss_curve) + 1), result.loss_curve, label=result.method)
        rate_ax.plot(range(1, len(result.success_curve) + 1), result.success_curve, label=result.method)
    loss_ax.set(yscale="log", xlabel="evaluations", ylabel="median loss over the worlds", title=f"{demo}: loss")
    rate_ax.set(xlabel="evaluations", ylabel="worlds within tolerance", ylim=(-0.02, 1.02), title=f"{demo}: success")
    loss_ax.legend()
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=110)
    plt.close(fig)
    shown = min(SHOWN_WORLDS, problem.initial.shape[0])
    columns = {"start": problem.initial, gradient.method: gradient.params, search.method: search.params}
    if demo == "sysid":
        _paths_figure(plt, figure, columns, shown, out / "result.png")
    else:
        _images_figure(plt, figure, columns, shown, out / "result.png")
    return [str(out / "curves.png"), str(out / "result.png")]


def _images_figure(plt, figure: dict, columns: dict[str, torch.Tensor], shown: int, path: Path) -> None:
    """Per world: the target image, then each estimate rendered (top) and its difference to the target (below)."""
    render: Callable = figure["render"]
    target = figure["target"][:shown]
    images = {name: render(params, 0.25).detach().cpu()[:shown] for name, params in columns.items()}
    fig, axes = plt.subplots(2 * shown, 1 + len(images), figsize=(2.2 * (1 + len(images)), 4.2 * shown), squeeze=False)
    for w in range(shown):
        axes[2 * w, 0].imshow(target[w].permute(1, 2, 0).clamp(0, 1).numpy())
        axes[2 * w, 0].set_title(f"world {w}: target", fontsize=8)
        for c, (name, image) in enumerate(images.items(), start=1):
            axes[2 * w, c].imshow(image[w].permute(1, 2, 0).clamp(0, 1).numpy())
            axes[2 * w, c].set_title(name, fontsize=8)
            difference = (image[w] - target[w]).abs().mean(0).numpy()
            axes[2 * w + 1, c].imshow(difference, cmap="magma", vmin=0.0, vmax=0.5)
            axes[2 * w + 1, c].set_title(f"|difference| mean {difference.mean():.4f}", fontsize=8)
    for ax in axes.flat:
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _paths_figure(plt, figure: dict, columns: dict[str, torch.Tensor], shown: int, path: Path) -> None:
    """Per world: the recorded path of the cube on the table and the path each estimate predicts."""
    recorded = figure["recorded"]
    paths = {name: figure["path"](params) for name, params in columns.items()}
    fig, axes = plt.subplots(1, shown, figsize=(3.4 * shown, 3.2), squeeze=False)
    for w in range(shown):
        ax = axes[0, w]
        ax.plot(1e3 * recorded[:, w, 0], 1e3 * recorded[:, w, 1], "k.", markersize=4, label="recorded")
        for name, p in paths.items():
            ax.plot(1e3 * p[:, w, 0], 1e3 * p[:, w, 1], label=name)
        ax.set(title=f"world {w}", xlabel="x [mm]", ylabel="y [mm]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    except SystemExit as stop:
        return int(stop.code or 0)
    wp.config.log_level = wp.LOG_WARNING
    try:
        summary = run(args)
    except (ValueError, TypeError, RuntimeError) as error:
        print(f"monopick grad-demo: error: {in_flag_words(str(error), parser)}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary))
        return 0
    for key, result in (("gradient", summary["gradient"]), ("baseline", summary["baseline"])):
        errors = "  ".join(f"{k} {v:.3g}" for k, v in result["median_errors"].items())
        print(f"{key:>8}: {result['success_rate']:.0%} of {summary['worlds']} worlds within tolerance, "
              f"median {errors}, {result['evaluations']} evaluations, {result['wall_s']} s")  # fmt: skip
    print(f"  start: median {summary['initial_median_errors']}; figures {summary['figures']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
