"""Command line: ``monopick demo ...`` and ``monopick eval ...``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
import warp as wp
from tqdm import tqdm

from .cli_args import in_flag_words, non_negative_float, non_negative_int, positive_int, unit_float
from .evaluate import PAPER_ROWS, FailureRecorder, markdown_table, run_episodes
from .policy import BUILT_IN, DEFAULT_IMAGE_SIZE, PRETRAINED_DIR, make_policy, policy_env_config, pretrained_paths
from .render.perturbations import HELD_OUT
from .render.viz import mosaic, save_png
from .sim.buffers import PHASE_FLAGS
from .sim.config import PHYSICS_BACKENDS
from .sim.env import PickPlaceEnv
from .sim.video import EpisodeVideo


def run_demo(args: argparse.Namespace) -> dict:
    """Run one episode in every env with the chosen policy; return the phase counts and write mosaics."""
    length = {}
    if args.episode_length is not None:
        length = {"episode_length": args.episode_length, "policy_rate": None}  # a step count replaces the seconds
    cfg = policy_env_config(
        args.policy,
        args.image_size,
        **length,
        num_envs=args.num_envs,
        device=args.device,
        seed=args.seed,
        renderer=args.renderer,
        physics_backend=args.physics,
    )
    out = Path(args.out)
    start = time.perf_counter()
    env = PickPlaceEnv(cfg)
    policy = make_policy(args.policy, env, args.seed)
    video = EpisodeVideo(env, args.video, worlds=args.video_worlds) if args.video else None
    if video is not None:
        policy = video.wrap(policy)
    obs = env.reset()
    n = env.num_envs
    finished = torch.zeros(n, dtype=torch.bool, device=env.device)
    counts = {key: torch.zeros(n, dtype=torch.bool, device=env.device) for key in PHASE_FLAGS}
    steps = torch.zeros(n, dtype=torch.int32, device=env.device)
    returns = torch.zeros(n, device=env.device)
    save_png(mosaic(obs["rgb"]), out / "mosaic_start.png", scale=args.png_scale)
    progress = tqdm(range(cfg.episode_length), desc=f"demo {args.policy} x{n}", unit="step", disable=args.quiet)
    for step in progress:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        ended = (terminated | truncated) & ~finished
        for key, flag in counts.items():
            flag |= ended & info[key]
        steps = torch.where(ended, info["episode_steps"], steps)
        returns = torch.where(ended, info["episode_return"], returns)
        finished |= ended
        if args.watch and step % args.watch == 0:
            save_png(mosaic(obs["rgb"]), out / f"mosaic_{step:04d}.png", scale=args.png_scale)
        if step % 10 == 0:
            progress.set_postfix(done=int(finished.sum()), stacked=int(counts["stacked"].sum()))
        if bool(finished.all()):
            break
    progress.close()
    save_png(mosaic(obs["rgb"]), out / "mosaic.png", scale=args.png_scale)
    if video is not None:
        video.add(obs)
    stacked = counts["stacked"]
    summary = {
        "policy": args.policy,
        "episodes": n,
        "device": str(env.device),
        "grasped": int(counts["grasped"].sum()),
        "lifted_aligned": int(counts["lifted_aligned"].sum()),
        "stacked": int(stacked.sum()),
        "mean_steps_of_stacks": float(steps[stacked].float().mean()) if bool(stacked.any()) else None,
        "mean_return": float(returns.mean()),
        "physics_resets": int(info["physics_resets"].sum()),
        "wall_s": round(time.perf_counter() - start, 2),
        "mosaic": str(out / "mosaic.png"),
        "video": str(video.close()) if video is not None else None,
    }
    return summary


def run_eval(args: argparse.Namespace) -> list[dict]:
    """Table 1 for every ``--policy``: exactly ``--episodes`` fresh episodes each; writes JSON and markdown."""
    rows = []
    names = list(args.policy or [])
    if args.pretrained:
        names = ["expert", *map(str, pretrained_paths()), *names]
    if not names:
        raise ValueError("name at least one --policy, or pass --pretrained")
    looks = ["none", *(args.perturb or [])]
    if args.record_failures is None:
        args.record_failures = 0 if args.renderer == "none" else 3
    if args.renderer == "none" and (args.record_failures or args.video or args.perturb):
        raise ValueError("--renderer none renders no image: --record-failures, --video and --perturb need a camera")
    strength = args.perturb_strength
    if strength is not None and not args.perturb:
        raise ValueError("--perturb-strength scales the --perturb perturbations: name at least one")
    for index, (name, look) in enumerate((name, look) for name in names for look in looks):
        cfg = policy_env_config(
            name,
            args.image_size,
            num_envs=args.num_envs or min(args.episodes, 256),
            device=args.device,
            seed=args.seed,
            renderer=args.renderer,
            physics_backend=args.physics,
            appearance=look,
        )
        env = PickPlaceEnv(cfg)
        if look != "none" and strength is not None:
            env.set_appearance_strength(strength)  # the first reset of run_episodes draws at it
        policy = make_policy(name, env, args.seed)
        on_step = None
        if args.record_failures:
            label = Path(name).stem if Path(name).suffix else name
            recorder = FailureRecorder(env, Path(args.out) / "failures" / label, per_cause=args.record_failures)
            policy, on_step = recorder.wrap(policy), recorder.on_step
        video = None
        if args.video:
            path = Path(args.video)
            path = path if len(names) == 1 else path.with_name(f"{path.stem}_{index}_{Path(name).stem}{path.suffix}")
            video = EpisodeVideo(env, path, worlds=args.video_worlds, steps=args.video_steps)
            policy = video.wrap(policy)
        records = run_episodes(env, policy, args.episodes, on_step=on_step, progress=not args.quiet)
        if video is not None:
            print(f"video: {video.close()}")
        shipped = Path(name).resolve().parent == PRETRAINED_DIR.resolve()
        label = f"pretrained/{Path(name).name}" if shipped else name
        if look != "none":
            label = f"{label} [{look}]" if strength is None else f"{label} [{look} x{strength:g}]"
        rows.append(records.row(label, policy_dt=cfg.policy_dt))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows + [dict(r) for r in PAPER_ROWS])
    (out / "table.md").write_text(table + "\n")
    (out / "table.json").write_text(
        json.dumps({"seed": args.seed, "perturb_strength": strength, "rows": rows, "reported": PAPER_ROWS}, indent=1)
    )
    print(table)
    for row in rows:
        failures = ", ".join(f"{k} {v}" for k, v in row["failures"].items() if v)
        print(f"{row['policy']}: failures: {failures or 'none'}")
    print(f"written: {out / 'table.md'}, {out / 'table.json'}")
    return rows


def run_export_usd(args: argparse.Namespace) -> None:
    """Write the scene, and with ``--policy`` a recorded rollout, of the chosen worlds to ``--out``."""
    from .usd import export_scene, record_rollout

    worlds = [int(w) for w in args.worlds.split(",") if w.strip()]
    if not worlds or min(worlds) < 0:
        raise ValueError(f"--worlds must list world indices >= 0, got {args.worlds!r}")
    cfg = policy_env_config(
        args.policy,
        args.image_size,
        num_envs=max(worlds) + 1,
        device=args.device,
        seed=args.seed,
        renderer=args.renderer,
        physics_backend=args.physics,
    )
    env = PickPlaceEnv(cfg)
    if args.policy is None:
        env.reset()
        path = export_scene(env, args.out, worlds)
    else:
        path = record_rollout(env, make_policy(args.policy, env, args.seed), args.steps, args.out, worlds)
    print(f"written: {path} ({path.stat().st_size / 1024:.0f} KiB, worlds {worlds})")


def run_export_onnx(args: argparse.Namespace) -> None:
    from .onnx_export import export_onnx

    path = export_onnx(args.policy, args.out)
    print(f"written: {path} ({path.stat().st_size / 1024:.0f} KiB)")


def _add_env_arguments(parser: argparse.ArgumentParser, renderers: tuple[str, ...] = ("warp", "newton")) -> None:
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:K (default: a GPU if there is one)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the cube placements and random policies")
    parser.add_argument(
        "--image-size",
        type=int,
        default=None,
        help=f"camera image side [px] (default: a checkpoint's own, else {DEFAULT_IMAGE_SIZE})",
    )
    parser.add_argument("--renderer", default="warp", choices=renderers, help="camera back end")
    parser.add_argument(
        "--physics", default="mujoco-warp", choices=PHYSICS_BACKENDS,
        help="physics back end (mujoco-c: MuJoCo's C library, CPU only, experimental; Table 1 is MuJoCo-Warp's)",
    )  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--verbose", action="store_true", help="also print Warp's kernel-module load messages")


def _add_video_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--video",
        default=None,
        metavar="FILE",
        help="write a video (.mp4, or .gif) of every env's camera beside a third-person view of the first worlds; "
        "with several policies, one file each (FILE's name + its index and policy)",
    )
    parser.add_argument("--video-worlds", type=positive_int, default=16, help="worlds in the video's third-person grid")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="monopick", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("train", help="PPO training (see monopick train --help)", add_help=False)
    sub.add_parser(
        "grad-demo", help="recover hidden parameters by gradients through the kit (see monopick grad-demo --help)",
        add_help=False,
    )  # fmt: skip
    demo = sub.add_parser("demo", help="run one episode per env with a built-in policy, count successes, save mosaics")
    demo.add_argument("--policy", default="expert", help=f"one of {BUILT_IN}, or a policy file of monopick train")
    demo.add_argument("--num-envs", type=positive_int, default=16, help="parallel envs, one episode each")
    _add_env_arguments(demo)
    demo.add_argument(
        "--episode-length",
        type=positive_int,
        default=None,
        help="time limit [policy steps] (default: the trained policy's episode; 300 steps at the paper's 60 Hz)",
    )
    demo.add_argument(
        "--watch", type=non_negative_int, default=0, metavar="EVERY", help="also write the mosaic every EVERY steps"
    )
    demo.add_argument("--out", default="runs/demo", help="folder for the PNG mosaics")
    demo.add_argument("--png-scale", type=positive_int, default=2, help="upscale factor of the written mosaics")
    demo.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    _add_video_arguments(demo)
    evaluate = sub.add_parser("eval", help="the paper's Table 1: grasp / lift & align / stack over N fresh episodes")
    evaluate.add_argument("--policy", action="append", help=f"one of {BUILT_IN} or a checkpoint path; repeatable")
    evaluate.add_argument(
        "--pretrained", action="store_true", help="evaluate the expert and the shipped state and pixel policies"
    )
    evaluate.add_argument("--episodes", type=positive_int, default=150, help="fresh episodes per policy")
    evaluate.add_argument(
        "--perturb",
        action="append",
        choices=HELD_OUT,
        help="also evaluate each policy under this held-out image perturbation (monopick.render.perturbations); "
        "repeatable",
    )
    evaluate.add_argument(
        "--perturb-strength",
        type=unit_float,
        default=None,
        metavar="K",
        help="scale each --perturb perturbation's departure from the plain scene by K in [0, 1] (0: the plain scene; "
        "default: the full ranges); rows are labelled [name xK]",
    )
    evaluate.add_argument(
        "--num-envs", type=positive_int, default=None, help="parallel envs (default: min(episodes, 256))"
    )
    evaluate.add_argument("--out", default="runs/eval", help="folder for table.md and table.json")
    evaluate.add_argument(
        "--record-failures",
        type=non_negative_int,
        default=None,
        metavar="K",
        help="save the first K failures of each cause as GIFs under OUT/failures (0: none; default 3, or 0 with "
        "--renderer none)",
    )
    _add_video_arguments(evaluate)
    evaluate.add_argument(
        "--video-steps", type=positive_int, default=300, help="with --video: the first this many env steps"
    )
    _add_env_arguments(evaluate, renderers=("warp", "newton", "none"))  # none: state policies, no camera
    usd = sub.add_parser("export-usd", help="write the scene (and a recorded rollout) as USD with physics schemas")
    usd.add_argument("--out", required=True, help="output file: .usda (text) or .usd / .usdc (binary)")
    usd.add_argument("--policy", default=None, help=f"record a rollout of this policy ({BUILT_IN} or a checkpoint)")
    usd.add_argument("--steps", type=positive_int, default=300, help="policy steps to record")
    usd.add_argument("--worlds", default="0", help="comma-separated world indices to write, e.g. 0,1,2")
    _add_env_arguments(usd)
    onnx = sub.add_parser("export-onnx", help="export a trained policy's actor to ONNX")
    onnx.add_argument("--policy", required=True, help="policy.pt or checkpoint.pt written by monopick train")
    onnx.add_argument("--out", required=True, help="output .onnx file")
    soup = sub.add_parser(
        "soup", help="average the weights of several fine-tunes of one policy into one policy file (a model soup)"
    )
    soup.add_argument("policies", nargs="+", help="policy.pt or checkpoint.pt files holding the same networks")
    soup.add_argument(
        "--weights", nargs="+", type=non_negative_float, default=None,
        help="one mixing weight per file, normalised to sum 1 (default: uniform)",
    )  # fmt: skip
    soup.add_argument("--out", required=True, help="the policy file to write")
    compare = sub.add_parser("compare", help="plot several training runs' curves side by side (ablations)")
    compare.add_argument("runs", nargs="+", help="run folders written by monopick train (each holds metrics.csv)")
    compare.add_argument("--out", required=True, help="output .png")
    compare.add_argument(
        "--metrics", nargs="+", default=["stack_rate", "actor_loss"], help="metrics.csv columns, one panel each"
    )
    parser.commands = sub.choices  # name -> its parser, for error messages in its flags' words
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["train"]:
        from .train import main as train_main

        return train_main(argv[1:])
    if argv[:1] == ["grad-demo"]:
        from .grad_demo import main as grad_demo_main

        return grad_demo_main(argv[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # argparse answered --help, or refused a flag and said why
        return int(stop.code or 0)
    wp.config.log_level = wp.LOG_INFO if getattr(args, "verbose", False) else wp.LOG_WARNING
    try:
        if args.command == "eval":
            run_eval(args)
            return 0
        if args.command == "export-usd":
            run_export_usd(args)
            return 0
        if args.command == "export-onnx":
            run_export_onnx(args)
            return 0
        if args.command == "soup":
            from .training.soup import soup_weights, write_soup

            path = write_soup(args.out, args.policies, args.weights)
            weights = soup_weights(len(args.policies), args.weights)
            mix = " + ".join(f"{w:.3g} x {name}" for w, name in zip(weights, args.policies, strict=True))
            print(f"written: {path} ({mix}, weight by weight)")
            return 0
        if args.command == "compare":
            from .training.plots import compare_runs

            print(compare_runs([Path(r) for r in args.runs], Path(args.out), tuple(args.metrics)))
            return 0
        summary = run_demo(args)
    except (ValueError, TypeError, FileNotFoundError) as error:
        print(
            f"monopick {args.command}: error: {in_flag_words(str(error), parser.commands[args.command])}",
            file=sys.stderr,
        )
        return 2
    if args.json:
        print(json.dumps(summary))
    else:
        n = summary["episodes"]
        print(f"{summary['policy']} on {n} envs ({summary['device']}, {summary['wall_s']} s):")
        grasp, align, stack = summary["grasped"], summary["lifted_aligned"], summary["stacked"]
        print(f"  grasp {grasp}/{n}  lift & align {align}/{n}  stack {stack}/{n}")
        print(f"  mean steps of stacks {summary['mean_steps_of_stacks']}  mean return {summary['mean_return']:.1f}")
        print(f"  physics resets {summary['physics_resets']}  mosaic {summary['mosaic']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
