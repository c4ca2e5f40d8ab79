"""``monopick train``: PPO on the pick-and-stack environment, with presets, logs, checkpoints, resume and plots.

A run lives in one folder (``--out``, default ``runs/<preset>``)::

    metrics.csv          one row per iteration, columns :data:`CSV_COLUMNS` (fixed names)
    tb/                  the same scalars for TensorBoard
    watch/               with ``--watch EVERY``: a mosaic of every env's camera every EVERY steps
    checkpoint.pt        the latest checkpoint: learner, environment state and run state (exact resume)
    policy.pt            the final policy alone (networks, normalisers, configs): small, for ``monopick eval``
    reward.png, losses.png   the paper's Figures 5 and 6 for this run

Checkpoints are written atomically (temporary file, then rename) every ``--checkpoint-every`` iterations, at the
end, and on Ctrl-C. ``--resume`` continues from ``checkpoint.pt`` exactly: the next iteration is the one an
uninterrupted run would have made.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import warp as wp

from .cli_args import in_flag_words, non_negative_float, non_negative_int, positive_int
from .rl.config import ConfigError, TrainConfig, add_config_arguments, config_from_args
from .sim.config import EnvConfig, merge_env_settings, parse_env_setting
from .training.checkpoints import load_checkpoint
from .training.loop import STOP_FILE, RunSpec, checkpoint_path, train_run
from .training.presets import PRESETS


def build_parser(learner_defaults: TrainConfig | None = None) -> argparse.ArgumentParser:
    """The ``monopick train`` flags; learner flags (``--ppo-*``) default to ``learner_defaults`` (a preset's)."""
    parser = argparse.ArgumentParser(
        prog="monopick train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    presets = ", ".join(f"{k} ({v['doc']})" for k, v in PRESETS.items()).replace("%", "%%")  # argparse formats help
    parser.add_argument("--preset", default="cpu-smoke", help=f"one of: {presets}")
    parser.add_argument(
        "--iterations", type=positive_int, default=None, help="training iterations (default: the preset's)"
    )
    parser.add_argument("--num-envs", type=positive_int, default=None, help="parallel envs (default: the preset's)")
    parser.add_argument("--image-size", type=int, default=None, help="camera image side [px] (default: the preset's)")
    parser.add_argument("--device", default=None, help="cpu, cuda or cuda:K (default: the preset's, else a GPU if any)")
    parser.add_argument("--renderer", default=None, choices=("warp", "newton"), help="camera back end (default: warp)")
    parser.add_argument(
        "--reward-alpha",
        type=float,
        default=None,
        help="gain alpha of the reward's distance term r_dis [1/m] (default 10: with the five distances summed, "
        "r_dis fades beyond ~5 cm; 2 matches the authors' code, which averages them)",
    )
    parser.add_argument("--out", default=None, help="run folder (default runs/<preset>)")
    parser.add_argument("--checkpoint-every", type=positive_int, default=50, help="iterations between checkpoints")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its checkpoint.pt, with the settings it started with (settings flags "
        "that differ from them are refused; --iterations, --max-minutes, --checkpoint-every, --watch may change)",
    )
    parser.add_argument(
        "--init-policy",
        default=None,
        metavar="FILE",
        help="start a new run from the network weights (and input normalisers) of a policy.pt or checkpoint.pt "
        "trained with the same network, image size and frame stack; optimiser, dataset and envs start afresh "
        "(goes on from a shipped policy, or from one whose checkpoint was lost)",
    )
    parser.add_argument(
        "--init-partial",
        action="store_true",
        help="with --init-policy: load only the tensors whose names and shapes this run's network shares with the "
        "file's, which may be another --ppo-network (a fast policy's first convolutions, CPE branch and head into a "
        "keypoints student); the rest start fresh",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--verbose", action="store_true", help="also print Warp's kernel-module load messages")
    parser.add_argument(
        "--max-minutes",
        type=non_negative_float,
        default=None,
        help="stop after the iteration that passes this much wall-clock time since the command started (set-up and "
        "kernel compilation included), checkpointed, with "
        "policy.pt and plots written as at the end; --resume continues (for runs split across time-limited jobs)",
    )
    parser.add_argument(
        "--gpus",
        type=positive_int,
        default=1,
        help="data-parallel over K GPUs of this host, or with --device cpu over K processes of one core each (gloo); "
        "re-launches under torchrun, --num-envs worlds per process",
    )
    parser.add_argument(
        "--watch",
        type=non_negative_int,
        default=0,
        metavar="EVERY",
        help="write the mosaic of every env's camera every EVERY steps (under OUT/watch)",
    )
    parser.add_argument(
        "--watch-video",
        action="store_true",
        help="with --watch: write a 2-second MP4 from each watch point on (every env's camera beside a third-person "
        "view of the first worlds) instead of a PNG",
    )
    parser.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="set any EnvConfig field, e.g. --env success_bonus=true --env episode_length=150 "
        "--env action_scale=0.03,0.03,0.03,0.2,0.2,0.2 (repeatable; after the preset and the flags above)",
    )
    add_config_arguments(parser, defaults=learner_defaults, prefix="ppo-")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse in two passes so the PPO flags default to the chosen preset's values."""
    first = argparse.ArgumentParser(add_help=False)
    first.add_argument("--preset", default="cpu-smoke")
    preset = first.parse_known_args(argv)[0].preset
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {tuple(PRESETS)}")
    return build_parser(TrainConfig.from_flat(PRESETS[preset]["ppo"])).parse_args(argv)


ENV_FLAGS = ("num_envs", "image_size", "device", "renderer", "reward_alpha")
"""The ``monopick train`` flags that set an :class:`EnvConfig` field of the same name."""


def _configs(args: argparse.Namespace) -> tuple[EnvConfig, TrainConfig, int]:
    preset = PRESETS[args.preset]
    env_settings = dict(preset["env"])
    for name in ENV_FLAGS:
        if getattr(args, name) is not None:
            env_settings[name] = getattr(args, name)
    env_settings = merge_env_settings(env_settings, map(parse_env_setting, args.env))
    env_cfg = EnvConfig(**env_settings)
    env_cfg.validate()
    learner_cfg = config_from_args(args, prefix="ppo-")
    learner_cfg.minibatch_size(env_cfg.num_envs)  # raises when the minibatches do not divide the batch
    iterations = args.iterations if args.iterations is not None else preset["iterations"]
    return env_cfg, learner_cfg, iterations


def _flags_given(argv: list[str]) -> set[str]:
    """The argparse names of the flags written on ``argv``, as argparse reads them (``--ppo-lr=1e-3``,
    ``--no-ppo-x`` and abbreviations included): with every default a marker, the flags not given keep it."""
    parser, unset = build_parser(), object()
    appended = {"env"}  # argparse appends to an append flag's default: keep it a list (these are read directly)
    parser.set_defaults(**dict.fromkeys(set(vars(parser.parse_args([]))) - appended, unset))
    return {name for name, value in vars(parser.parse_args(argv)).items() if value is not unset}


def _settings_against_run(args: argparse.Namespace, argv: list[str], resumed: dict) -> list[str]:
    """The settings on ``argv`` that differ from the run being resumed, as ``"--flag asked (the run: saved)"``; a
    resumed run keeps the settings it started with, so these would be silently dropped."""
    given = _flags_given(argv)

    def flag(name: str) -> str:
        return f"--{name.replace('_', '-')} "

    asked = [(flag(name), name, getattr(args, name), resumed["env_config"].get(name)) for name in ENV_FLAGS
             if name in given]  # fmt: skip
    asked += [(f"--env {field}=", field, value, resumed["env_config"].get(field))
              for field, value in map(parse_env_setting, args.env)]  # fmt: skip
    asked += [
        (flag(f"ppo_{field}"), field, getattr(args, f"ppo_{field}"), saved)
        for field, saved in resumed["ppo_config"].items()
        if f"ppo_{field}" in given
    ]
    if "preset" in given and resumed.get("preset") is not None:  # checkpoints before the preset was saved: unknown
        asked.append((flag("preset"), "preset", args.preset, resumed["preset"]))
    return [
        f"{text}{value} (the run: {saved})"
        for text, name, value, saved in asked
        if _comparable(name, value) != _comparable(name, saved)
    ]


def _comparable(name: str, value: Any) -> Any:
    """``value`` of flag ``name`` in one spelling: devices resolved (``None`` and ``"cuda"`` as ``"cuda:0"``)."""
    if name == "device":
        device = EnvConfig(device=value).resolved_device()
        return "cuda:0" if device == "cuda" else device
    return tuple(value) if isinstance(value, list) else value


def run_folder(args: argparse.Namespace) -> Path:
    """The run's folder: ``--out``, else ``runs/PRESET``."""
    return Path(args.out or f"runs/{args.preset}")


def _launch_ranks(args: argparse.Namespace, argv: list[str]) -> int:
    """Re-run this command under ``torchrun`` with one process per GPU, in a session of its own: a Ctrl-C or a
    SIGTERM reaches this process alone, which asks the ranks to stop through the run folder's stop file (they finish
    the iteration, save and exit; torchrun too); a second one terminates them."""
    import signal
    import subprocess

    rest = [a for i, a in enumerate(argv) if a != "--gpus" and (i == 0 or argv[i - 1] != "--gpus")]
    rest = [a for a in rest if not a.startswith("--gpus=")]
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={args.gpus}"]
    command += ["-m", "monopick.train", *rest]
    env = dict(os.environ, NCCL_NVLS_ENABLE="0")
    env.setdefault("OMP_NUM_THREADS", "1")  # CPU ranks (gloo): one core each, as Warp's CPU kernels use
    stop = run_folder(args) / STOP_FILE
    stop.unlink(missing_ok=True)  # a stale one would stop the new run at once
    process = subprocess.Popen(command, env=env, start_new_session=True)
    asked = False

    def ask_to_stop(signum: int, frame: object) -> None:
        nonlocal asked
        if asked:
            os.killpg(process.pid, signal.SIGTERM)
            return
        asked = True
        stop.parent.mkdir(parents=True, exist_ok=True)
        stop.touch()
        print("\nmonopick train: the ranks finish this iteration and save (Ctrl-C again stops them)", flush=True)

    previous = {s: signal.signal(s, ask_to_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return process.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        stop.unlink(missing_ok=True)


def train(argv: list[str] | None = None) -> Path:
    """Run ``monopick train`` with ``argv``; returns the run folder."""
    argv = sys.argv[1:] if argv is None else argv
    # The time limit counts from here: building the env and compiling its kernels (minutes on a fresh GPU
    # machine) is part of the time a job has.
    started = time.perf_counter()
    args = parse_args(argv)
    wp.config.log_level = wp.LOG_INFO if args.verbose else wp.LOG_WARNING
    out = run_folder(args)
    path = checkpoint_path(out, int(os.environ.get("RANK", "0")))
    if args.resume and args.init_policy:
        raise ValueError("--init-policy starts a new run; --resume continues one: pass one of them")
    if args.init_partial and not args.init_policy:
        raise ValueError("--init-partial says how to load --init-policy: pass the policy file too")
    resumed = load_checkpoint(path) if args.resume else None
    if resumed is not None:
        conflicts = _settings_against_run(args, argv, resumed)
        if conflicts:
            raise ValueError(
                f"--resume continues {out} with the settings it started with, and this command line asks for "
                f"others: {'; '.join(conflicts)}. Drop them, or start a new run from its weights with --init-policy"
            )
        preset = resumed["preset"]
        env_cfg = EnvConfig(**resumed["env_config"])
        learner_cfg = TrainConfig.from_flat(resumed["ppo_config"])
        iterations = args.iterations if args.iterations is not None else resumed["iterations"]
    else:
        preset = args.preset
        env_cfg, learner_cfg, iterations = _configs(args)
        if path.exists():
            raise ValueError(f"{out} already holds a run: pass --resume to continue it or choose another --out")
    spec = RunSpec(
        out=out,
        env=env_cfg,
        learner=learner_cfg,
        iterations=iterations,
        preset=preset,
        checkpoint_every=args.checkpoint_every,
        deadline=None if args.max_minutes is None else started + 60.0 * args.max_minutes,
        watch=args.watch,
        watch_video=args.watch_video,
        quiet=args.quiet,
        init_policy=args.init_policy,
        init_partial=args.init_partial,
    )
    return train_run(spec, resumed)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        try:
            args = parse_args(argv)
        except SystemExit as stop:  # argparse answered --help, or refused a flag and said why
            return int(stop.code or 0)
        if args.gpus > 1 and "RANK" not in os.environ:
            return _launch_ranks(args, argv)
        train(argv)
    except (ValueError, TypeError, FileNotFoundError, ConfigError) as error:
        print(f"monopick train: error: {in_flag_words(str(error), build_parser())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
