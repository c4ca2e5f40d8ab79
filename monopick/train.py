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
import csv
import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from .config import EnvConfig
from .plots import plot_run
from .rl.config import ConfigError, PPOConfig, add_config_arguments, apply_overrides, config_from_args
from .viz import mosaic, save_png

CHECKPOINT_FORMAT = "monopick-checkpoint-1"
POLICY_FORMAT = "monopick-policy-1"
CSV_COLUMNS = (
    "iteration", "env_steps", "wall_s", "steps_per_s", "episodes", "episode_reward", "episode_length",
    "grasp_rate", "lift_align_rate", "stack_rate", "r_dis", "r_lif", "r_ali", "r_sta",
    "actor_loss", "critic_loss", "kl", "clip_fraction", "entropy", "lr", "teacher_share", "val_loss",
)  # fmt: skip
_FROM_RUNNER = {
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
}

PRESETS: dict[str, dict[str, Any]] = {
    "cpu-smoke": {
        "doc": "a few iterations of the pixel policy on 4 CPU envs: checks the whole pipeline in about a minute",
        "env": {"num_envs": 4, "image_size": 32, "episode_length": 64, "device": "cpu"},
        "ppo": {"horizon": 8, "num_minibatches": 2, "mini_epochs": 2},
        "iterations": 3,
    },
    "cpu-state": {
        "doc": "the privileged MLP baseline on 8 CPU envs",
        "env": {"num_envs": 8, "image_size": 8, "device": "cpu"},
        "ppo": {"obs_mode": "state", "horizon": 16, "num_minibatches": 2},
        "iterations": 50,
    },
    "gpu": {
        "doc": "the pixel policy (paper's network) on 4096 GPU envs, 64x64",
        "env": {"num_envs": 4096, "image_size": 64, "validate_actions": False},
        "ppo": {"obs_mode": "pixels", "network": "paper"},
        "iterations": 2000,
    },
    "gpu-fast": {
        "doc": "the pixel policy on 4096 GPU envs, 64x64, made cheap to update: fast network (strided convs, shared "
        "encoder), 2 mini-epochs; 173k env-steps/s on an H100 against 23k for gpu",
        "env": {"num_envs": 4096, "image_size": 64, "validate_actions": False},
        "ppo": {"obs_mode": "pixels", "network": "fast", "horizon": 32, "mini_epochs": 2},
        "iterations": 2000,
    },
    "gpu-state": {
        "doc": "PPO on the privileged state (cube centres) on 4096 GPU envs, with the settings that made PPO grasp "
        "on 128 and 512 CPU envs: r_dis gain alpha 2, initial log-std -1, fixed lr 3e-4",
        "env": {"num_envs": 4096, "image_size": 8, "validate_actions": False, "reward_alpha": 2.0},
        "ppo": {"obs_mode": "state", "init_log_std": -1.0, "lr_schedule": "fixed", "lr": 3e-4},
        "iterations": 1000,
    },
    "paper-pixels": {
        "doc": "the paper's eye-in-hand policy (RGB + CPE), distilled from the scripted expert by DAgger on 2048 GPU "
        "envs, 64x64, 2 stacked frames, fast network; a quarter of the envs stays with the expert, an eighth is held "
        "out",
        "env": {"num_envs": 2048, "image_size": 64, "validate_actions": False},
        "ppo": {
            "obs_mode": "pixels",
            "network": "fast",
            "frame_stack": 2,
            "asymmetric_critic": True,
            "teacher": "expert",
            "teacher_iterations": 10,
            "teacher_buffer": 131072,
            "teacher_floor": 0.25,
            "teacher_holdout": 0.125,
            "horizon": 16,
            "num_minibatches": 8,
            "mini_epochs": 2,
            "lr": 5e-4,
            "lr_schedule": "fixed",
        },
        "iterations": 2000,
    },
    "paper-state": {
        "doc": "the privileged MLP baseline (cube centres), distilled from the scripted expert by DAgger on 1024 "
        "envs; a quarter of them stays with the expert",
        "env": {"num_envs": 1024, "image_size": 8, "validate_actions": False},
        "ppo": {
            "obs_mode": "state",
            "teacher": "expert",
            "teacher_iterations": 10,
            "teacher_buffer": 131072,
            "teacher_floor": 0.25,
            "horizon": 16,
            "num_minibatches": 4,
            "mini_epochs": 4,
            "lr": 1e-3,
            "lr_schedule": "fixed",
        },
        "iterations": 2000,
    },
}


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _env_config_dict(cfg: EnvConfig) -> dict:
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name != "scene"}


def load_checkpoint(path: str | Path, kind: str = CHECKPOINT_FORMAT) -> dict:
    """Read a checkpoint or policy file, with errors that say what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # torch raises many types for a damaged file
        raise ValueError(f"{path} is not a readable checkpoint ({type(error).__name__}: {error})") from error
    formats = (CHECKPOINT_FORMAT, POLICY_FORMAT) if kind == POLICY_FORMAT else (CHECKPOINT_FORMAT,)
    if not isinstance(data, dict) or data.get("format") not in formats:
        raise ValueError(f"{path} is not a monopick {kind} file")
    return data


def network_weights(data: dict) -> dict[str, torch.Tensor]:
    """The network's ``state_dict`` in a loaded ``policy.pt`` (``model``) or ``checkpoint.pt`` (``ppo.model``)."""
    return data["model"] if "model" in data else data["ppo"]["model"]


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


def build_parser(ppo_defaults: PPOConfig | None = None) -> argparse.ArgumentParser:
    """The ``monopick train`` flags; PPO flags (``--ppo-*``) default to ``ppo_defaults`` (a preset's)."""
    parser = argparse.ArgumentParser(
        prog="monopick train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    presets = ", ".join(f"{k} ({v['doc']})" for k, v in PRESETS.items())
    parser.add_argument("--preset", default="cpu-smoke", help=f"one of: {presets}")
    parser.add_argument("--iterations", type=int, default=None, help="PPO iterations (default: the preset's)")
    parser.add_argument("--num-envs", type=int, default=None)
    parser.add_argument("--image-size", type=int, default=None)
    parser.add_argument("--device", default=None)
    parser.add_argument("--renderer", default=None, choices=("warp", "newton"))
    parser.add_argument(
        "--reward-alpha",
        type=float,
        default=None,
        help="gain alpha of the reward's distance term r_dis [1/m] (default 10: with the five distances summed, "
        "r_dis fades beyond ~5 cm; 2 matches the authors' code, which averages them)",
    )
    parser.add_argument("--out", default=None, help="run folder (default runs/<preset>)")
    parser.add_argument("--checkpoint-every", type=int, default=50, help="iterations between checkpoints")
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
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--max-minutes",
        type=float,
        default=None,
        help="stop after the iteration that passes this much wall-clock time in this process, checkpointed, with "
        "policy.pt and plots written as at the end; --resume continues (for runs split across time-limited jobs)",
    )
    parser.add_argument(
        "--gpus", type=int, default=1, help="data-parallel over K GPUs of this host (re-launches under torchrun)"
    )
    parser.add_argument(
        "--watch", type=int, default=0, metavar="EVERY", help="write the mosaic of every env's camera every EVERY steps"
    )
    add_config_arguments(parser, defaults=ppo_defaults, prefix="ppo-")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parse in two passes so the PPO flags default to the chosen preset's values."""
    first = argparse.ArgumentParser(add_help=False)
    first.add_argument("--preset", default="cpu-smoke")
    preset = first.parse_known_args(argv)[0].preset
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {tuple(PRESETS)}")
    return build_parser(apply_overrides(PPOConfig(), PRESETS[preset]["ppo"])).parse_args(argv)


ENV_FLAGS = ("num_envs", "image_size", "device", "renderer", "reward_alpha")
"""The ``monopick train`` flags that set an :class:`EnvConfig` field of the same name."""


def _configs(args: argparse.Namespace) -> tuple[EnvConfig, PPOConfig, int]:
    preset = PRESETS[args.preset]
    env_settings = dict(preset["env"])
    for name in ENV_FLAGS:
        if getattr(args, name) is not None:
            env_settings[name] = getattr(args, name)
    env_cfg = EnvConfig(**env_settings)
    env_cfg.validate()
    ppo_cfg = config_from_args(args, prefix="ppo-")
    ppo_cfg.minibatch_size(env_cfg.num_envs)  # raises when the minibatches do not divide the batch
    iterations = args.iterations if args.iterations is not None else preset["iterations"]
    if iterations < 1 or args.checkpoint_every < 1:
        raise ValueError("--iterations and --checkpoint-every must be >= 1")
    return env_cfg, ppo_cfg, iterations


def _flags_given(argv: list[str]) -> set[str]:
    """The argparse names of the flags written on ``argv``, as argparse reads them (``--ppo-lr=1e-3``,
    ``--no-ppo-x`` and abbreviations included): with every default a marker, the flags not given keep it."""
    parser, unset = build_parser(), object()
    parser.set_defaults(**dict.fromkeys(vars(parser.parse_args([])), unset))
    return {name for name, value in vars(parser.parse_args(argv)).items() if value is not unset}


def _settings_against_run(args: argparse.Namespace, argv: list[str], resumed: dict) -> list[str]:
    """The settings on ``argv`` that differ from the run being resumed, as ``"--flag asked (the run: saved)"``; a
    resumed run keeps the settings it started with, so these would be silently dropped."""
    given = _flags_given(argv)
    asked = [(name, getattr(args, name), resumed["env_config"].get(name)) for name in ENV_FLAGS if name in given]
    asked += [
        (f"ppo_{field}", getattr(args, f"ppo_{field}"), saved)
        for field, saved in resumed["ppo_config"].items()
        if f"ppo_{field}" in given
    ]
    if "preset" in given and resumed.get("preset") is not None:  # checkpoints before the preset was saved: unknown
        asked.append(("preset", args.preset, resumed["preset"]))
    return [
        f"--{name.replace('_', '-')} {value} (the run: {saved})"
        for name, value, saved in asked
        if _comparable(name, value) != _comparable(name, saved)
    ]


def _comparable(name: str, value: Any) -> Any:
    """``value`` of flag ``name`` in one spelling: devices resolved (``None`` and ``"cuda"`` as ``"cuda:0"``)."""
    if name == "device":
        device = EnvConfig(device=value).resolved_device()
        return "cuda:0" if device == "cuda" else device
    return tuple(value) if isinstance(value, list) else value


def init_from_policy(path: str | Path, ppo: Any, env_cfg: EnvConfig) -> dict[str, Any]:
    """Load the network weights of a ``policy.pt`` / ``checkpoint.pt`` into ``ppo.model``; returns where they came
    from (``{"path", "env_steps"}``). ``ValueError`` naming both sides when the file's network does not fit."""
    data = load_checkpoint(path, kind=POLICY_FORMAT)
    trained = PPOConfig(**data["ppo_config"])
    ours = ppo.cfg
    fields = ["obs_mode", "network", "frame_stack", "asymmetric_critic"]
    if ours.frame_stack > 1:  # the same weights would see frames spaced differently
        fields.append("frame_stride")
    mismatched = [f"{f}={getattr(trained, f)!r} (this run: {getattr(ours, f)!r})" for f in fields
                  if getattr(trained, f) != getattr(ours, f)]  # fmt: skip
    size = data["env_config"]["image_size"]
    if ours.obs_mode == "pixels" and size != env_cfg.image_size:
        mismatched.append(f"image_size={size} (this run: {env_cfg.image_size})")
    if mismatched:
        raise ValueError(f"--init-policy {path} was trained with {', '.join(mismatched)}")
    ppo.model.load_state_dict(network_weights(data))
    return {"path": str(path), "env_steps": int(data.get("env_steps", 0))}


def _launch_ranks(args: argparse.Namespace, argv: list[str]) -> int:
    """Re-run this command under ``torchrun`` with one process per GPU."""
    import subprocess

    rest = [a for i, a in enumerate(argv) if a != "--gpus" and (i == 0 or argv[i - 1] != "--gpus")]
    rest = [a for a in rest if not a.startswith("--gpus=")]
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={args.gpus}"]
    command += ["-m", "monopick.train", *rest]
    env = dict(os.environ, NCCL_NVLS_ENABLE="0")
    return subprocess.run(command, env=env).returncode


def train(argv: list[str] | None = None) -> Path:
    """Run ``monopick train`` with ``argv``; returns the run folder. Under ``torchrun`` every rank runs this with its
    own envs (seed + rank) on its own GPU; rank 0 alone logs, plots and writes the learner."""
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    out = Path(args.out or f"runs/{args.preset}")
    rank = int(os.environ.get("RANK", "0"))
    checkpoint_path = out / ("checkpoint.pt" if rank == 0 else f"checkpoint.rank{rank}.pt")
    if args.resume and args.init_policy:
        raise ValueError("--init-policy starts a new run; --resume continues one: pass one of them")
    resumed = load_checkpoint(checkpoint_path) if args.resume else None
    if resumed is not None:
        conflicts = _settings_against_run(args, argv, resumed)
        if conflicts:
            raise ValueError(
                f"--resume continues {out} with the settings it started with, and this command line asks for "
                f"others: {'; '.join(conflicts)}. Drop them, or start a new run from its weights with --init-policy"
            )
        preset_name = resumed.get("preset")  # None: a checkpoint from before the preset was saved
        env_cfg = EnvConfig(**resumed["env_config"])
        ppo_cfg = PPOConfig(**resumed["ppo_config"])
        iterations = args.iterations if args.iterations is not None else resumed["iterations"]
    else:
        preset_name = args.preset
        env_cfg, ppo_cfg, iterations = _configs(args)
        if checkpoint_path.exists():
            raise ValueError(f"{out} already holds a run: pass --resume to continue it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)

    from .rl import distributed

    device_type = "cuda" if env_cfg.resolved_device().startswith("cuda") else "cpu"
    rank, local_rank = distributed.init_from_environment(device_type)
    if distributed.active():
        env_cfg = dataclasses.replace(
            env_cfg, seed=env_cfg.seed + rank, device=f"cuda:{local_rank}" if device_type == "cuda" else "cpu"
        )
    leader = rank == 0

    from .env import PickPlaceEnv
    from .expert import ScriptedExpert
    from .frames import FrameStack
    from .rl.dagger import DaggerRunner
    from .rl.ppo import PPO
    from .rl.runner import Runner

    torch.manual_seed(ppo_cfg.seed)
    env = PickPlaceEnv(env_cfg)
    if ppo_cfg.frame_stack > 1:
        env = FrameStack(env, ppo_cfg.frame_stack, ppo_cfg.frame_stride)
    ppo = PPO.from_env(ppo_cfg, env)
    ppo.sample_generator.manual_seed(ppo_cfg.seed * 2 + 1 + 7919 * rank)  # each rank explores differently
    expert = ScriptedExpert(env) if ppo_cfg.teacher == "expert" or ppo_cfg.expert_starts > 0 else None
    runner = DaggerRunner(env, ppo, expert) if ppo_cfg.teacher == "expert" else Runner(env, ppo, expert)
    runner_key = "dagger" if isinstance(runner, DaggerRunner) else "runner"  # the checkpoint entry of its state
    start_iteration, wall_offset = 0, 0.0
    initialised_from = resumed.get("init_policy") if resumed is not None else None
    if args.init_policy:
        initialised_from = init_from_policy(args.init_policy, ppo, env_cfg)
    if resumed is not None:
        ppo.load_state_dict(resumed["ppo"])
        runner.load_state_dict(resumed.get(runner_key) or {})  # a PPO checkpoint of before expert starts has none
        runner.obs = env.load_state_dict(resumed["env_state"])
        runner.env_steps = resumed["env_steps"]
        start_iteration, wall_offset = resumed["iteration"], resumed["wall_s"]
    log = MetricLog(out, resume=resumed is not None) if leader else None
    started = time.perf_counter() - wall_offset

    def save(iteration: int) -> None:
        _atomic_save(
            {
                "format": CHECKPOINT_FORMAT,
                "preset": preset_name,
                "iteration": iteration,
                "iterations": iterations,
                "env_steps": runner.env_steps,
                "wall_s": time.perf_counter() - started,
                "env_config": _env_config_dict(env_cfg),
                "ppo_config": ppo_cfg.to_dict(),
                "ppo": ppo.state_dict(),
                "env_state": env.state_dict(),
                runner_key: runner.state_dict(),
                "init_policy": initialised_from,
            },
            checkpoint_path,
        )

    progress = tqdm(
        range(start_iteration, iterations), desc=f"train {preset_name or out.name}", disable=args.quiet or not leader
    )
    iteration = start_iteration
    deadline = None if args.max_minutes is None else time.perf_counter() + 60.0 * args.max_minutes
    device = env_cfg.resolved_device()
    try:
        for iteration in progress:
            if deadline is not None and distributed.agree_any(time.perf_counter() > deadline, device):
                break
            metrics = runner.train_iteration()
            if (iteration + 1) % args.checkpoint_every == 0:
                save(iteration + 1)
            if log is None:
                continue
            total_steps = runner.env_steps * distributed.world_size()
            row = {"iteration": iteration + 1, "env_steps": total_steps, "wall_s": time.perf_counter() - started}
            row.update({k: float(metrics.get(_FROM_RUNNER.get(k, k), math.nan)) for k in CSV_COLUMNS[3:]})
            row["steps_per_s"] *= distributed.world_size()
            log.write(row)
            progress.set_postfix(
                sps=f"{row['steps_per_s']:.0f}", reward=f"{row['episode_reward']:.1f}", stack=f"{row['stack_rate']:.2f}"
            )
            steps_done = runner.env_steps // env.num_envs
            if args.watch and steps_done // args.watch > (steps_done - ppo_cfg.horizon) // args.watch:
                save_png(mosaic(runner.obs["rgb"]), out / "watch" / f"mosaic_{steps_done:07d}.png", scale=2)
        else:
            iteration = iterations
    except KeyboardInterrupt:
        save(iteration)
        if log is not None:
            log.close()
        print(f"\ninterrupted: checkpoint saved at iteration {iteration} in {checkpoint_path}; --resume continues")
        raise SystemExit(130) from None
    save(iteration)
    if not leader:
        return out
    _atomic_save(
        {
            "format": POLICY_FORMAT,
            "env_config": _env_config_dict(env_cfg),
            "ppo_config": ppo_cfg.to_dict(),
            "model": {k: v.cpu() for k, v in ppo.model.state_dict().items()},  # loads anywhere, GPU or not
            "iteration": iteration,
            "env_steps": runner.env_steps,
            "init_policy": initialised_from,
        },
        out / "policy.pt",
    )
    log.close()
    plots = plot_run(out)
    steps_total = runner.env_steps * distributed.world_size()
    ended = "done" if iteration == iterations else f"time limit (--resume continues to {iterations})"
    print(f"{ended}: {iteration} iterations, {steps_total} env steps; {out} ({', '.join(p.name for p in plots)})")
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parse_args(argv)
        if args.gpus > 1 and "RANK" not in os.environ:
            return _launch_ranks(args, argv)
        train(argv)
    except (ValueError, TypeError, FileNotFoundError, ConfigError) as error:
        print(f"monopick train: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
