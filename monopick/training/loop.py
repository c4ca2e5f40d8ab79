"""The training loop behind ``monopick train``: env, learner and runner built from configs, iterations with a
progress bar, the metrics log, checkpoints, ``policy.pt`` and the plots.

A run lives in one folder (``RunSpec.out``)::

    metrics.csv          one row per iteration (monopick.training.runlog.CSV_COLUMNS)
    tb/                  the same scalars for TensorBoard
    watch/               with ``watch``: a mosaic of every env's camera every ``watch`` steps
    checkpoint.pt        the latest checkpoint (exact resume)
    policy.pt            the final policy alone (networks and configs): small, for ``monopick eval``
    reward.png, losses.png   the paper's Figures 5 and 6 for this run

Checkpoints are written every ``checkpoint_every`` iterations, at the end, and after Ctrl-C has let the iteration
under way finish (:class:`DeferredInterrupt`). Resuming from one continues exactly: the next iteration is the one
an uninterrupted run would have made. Under ``torchrun`` every rank runs the loop with its own envs (seed + rank) on
its own GPU; rank 0 alone logs, plots and writes the policy.
"""

from __future__ import annotations

import dataclasses
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from ..render.viz import mosaic, save_png
from ..rl import distributed
from ..rl.config import TrainConfig
from ..rl.dagger import DaggerRunner
from ..rl.learner import Learner
from ..rl.runner import Runner
from ..sim.config import EnvConfig
from ..sim.env import PickPlaceEnv
from ..sim.frames import FrameStack
from ..sim.video import WatchClips
from .checkpoints import CHECKPOINT_FORMAT, atomic_save, env_config_dict, init_from_policy, write_policy
from .expert import ScriptedExpert
from .plots import plot_run
from .runlog import MetricLog, row_from_metrics


@dataclass(frozen=True)
class RunSpec:
    """One training run: what to train and how to run it."""

    out: Path
    """The run folder."""
    env: EnvConfig
    learner: TrainConfig
    iterations: int
    """Iterations in all (a resumed run counts the ones already made)."""
    preset: str | None = None
    """The preset it started from (recorded in checkpoints)."""
    checkpoint_every: int = 50
    deadline: float | None = None
    """Stop after the iteration that ends past this ``time.perf_counter()`` value, in seconds (checkpointed, policy
    and plots written as at the end); None: run all the iterations."""
    watch: int = 0
    """Write the mosaic of every env's camera every this many env steps (0: never)."""
    watch_video: bool = False
    """With ``watch``: write a 2-second video (eye-in-hand mosaic beside a third-person grid) instead of a PNG."""
    quiet: bool = False
    """No progress bar."""
    init_policy: str | None = None
    """Start from the network weights of this policy file (a new run only)."""
    init_partial: bool = False
    """With ``init_policy``: load only the tensors whose names and shapes this run's network shares with the file's
    (another network preset allowed); the rest start fresh."""


def checkpoint_path(out: Path, rank: int) -> Path:
    """Where rank ``rank`` of a run in ``out`` keeps its checkpoint."""
    return out / ("checkpoint.pt" if rank == 0 else f"checkpoint.rank{rank}.pt")


def train_run(spec: RunSpec, resumed: dict[str, Any] | None = None) -> Path:
    """Train ``spec`` (continuing the loaded checkpoint ``resumed``, if given); returns the run folder."""
    env_cfg, cfg = spec.env, spec.learner
    device_type = "cuda" if env_cfg.resolved_device().startswith("cuda") else "cpu"
    rank, local_rank = distributed.init_from_environment(device_type)
    if distributed.active():
        device = f"cuda:{local_rank}" if device_type == "cuda" else "cpu"
        env_cfg = dataclasses.replace(env_cfg, seed=env_cfg.seed + rank, device=device)
    leader = rank == 0
    spec.out.mkdir(parents=True, exist_ok=True)

    torch.manual_seed(cfg.seed)
    env = PickPlaceEnv(env_cfg)
    if cfg.model.frame_stack > 1:
        env = FrameStack(env, cfg.model.frame_stack, cfg.model.frame_stride)
    if spec.watch and spec.watch_video and leader:
        env = WatchClips(env, spec.watch, spec.out / "watch")
    learner = Learner.from_env(cfg, env)
    learner.sample_generator.manual_seed(cfg.seed * 2 + 1 + 7919 * rank)  # each rank explores differently
    dagger = cfg.dagger.teacher == "expert"
    expert = ScriptedExpert(env) if dagger or cfg.starts.expert_starts > 0 else None
    runner = DaggerRunner(env, learner, expert) if dagger else Runner(env, learner, expert)
    runner_key = "dagger" if dagger else "runner"  # the checkpoint entry of the runner's state
    start_iteration, wall_offset = 0, 0.0
    initialised_from = resumed.get("init_policy") if resumed is not None else None
    if spec.init_policy:
        initialised_from = init_from_policy(spec.init_policy, learner, env_cfg, spec.init_partial)
    if resumed is not None:
        learner.load_state_dict(resumed["learner"])
        runner.load_state_dict(resumed[runner_key])
        runner.restore_obs(env.load_state_dict(resumed["env_state"]))
        runner.env_steps = resumed["env_steps"]
        start_iteration, wall_offset = resumed["iteration"], resumed["wall_s"]
    log = MetricLog(spec.out, resume=resumed is not None) if leader else None
    started = time.perf_counter() - wall_offset
    path = checkpoint_path(spec.out, rank)

    def save(iteration: int) -> None:
        checkpoint = {
            "format": CHECKPOINT_FORMAT,
            "preset": spec.preset,
            "iteration": iteration,
            "iterations": spec.iterations,
            "env_steps": runner.env_steps,
            "wall_s": time.perf_counter() - started,
            # the run's own config, not this rank's (seed + rank, its device): a resume applies the rank again
            "env_config": env_config_dict(spec.env),
            "ppo_config": cfg.to_flat(),
            "learner": learner.state_dict(),
            "env_state": env.state_dict(),
            runner_key: runner.state_dict(),
            "init_policy": initialised_from,
        }
        atomic_save(checkpoint, path)

    progress = tqdm(
        range(start_iteration, spec.iterations),
        desc=f"train {spec.preset or spec.out.name}",
        disable=spec.quiet or not leader,
    )
    iteration = start_iteration
    interrupt = DeferredInterrupt()
    asked_by_file = False
    try:
        with interrupt:
            for iteration in progress:
                over_time = spec.deadline is not None and time.perf_counter() > spec.deadline
                asked_by_file = (spec.out / STOP_FILE).exists()
                if distributed.agree_any(over_time or interrupt.requested or asked_by_file, env_cfg.resolved_device()):
                    break
                metrics = runner.train_iteration()
                if (iteration + 1) % spec.checkpoint_every == 0:
                    save(iteration + 1)
                if log is not None:
                    _log_iteration(log, progress, iteration, runner, metrics, started)
                steps_done = runner.env_steps // env.num_envs
                every = spec.watch
                watched = bool(every) and steps_done // every > (steps_done - cfg.update.horizon) // every
                if watched and not spec.watch_video and leader:
                    picture = mosaic(runner.obs["rgb"][:, -3:])
                    save_png(picture, spec.out / "watch" / f"mosaic_{steps_done:07d}.png", scale=2)
            else:
                iteration = spec.iterations
    except KeyboardInterrupt:  # a second Ctrl-C: stop now, mid-iteration, keeping the last checkpoint written
        if log is not None:
            log.close()
        print(f"\nstopped: nothing saved for the unfinished iteration; {path} holds the last checkpoint")
        raise SystemExit(130) from None
    save(iteration)
    if not leader:
        return spec.out
    write_policy(spec.out / "policy.pt", learner, env_cfg, runner.env_steps, initialised_from)
    log.close()
    plots = plot_run(spec.out)
    steps_total = runner.env_steps * distributed.world_size()
    ended = "done" if iteration == spec.iterations else f"time limit (--resume continues to {spec.iterations})"
    ended = "interrupted (--resume continues)" if interrupt.requested or asked_by_file else ended
    print(f"{ended}: {iteration} iterations, {steps_total} env steps; {spec.out} ({', '.join(p.name for p in plots)})")
    if interrupt.requested:  # asked by the stop file, the ranks exit 0: torchrun takes any other code as a crash
        raise SystemExit(130)
    return spec.out


def _log_iteration(log: MetricLog, progress: tqdm, iteration: int, runner: Any, metrics: dict, started: float) -> None:
    """The CSV / TensorBoard row of a finished iteration and the progress bar's figures (rank 0)."""
    ranks = distributed.world_size()
    row = row_from_metrics(iteration + 1, runner.env_steps * ranks, time.perf_counter() - started, metrics)
    row["steps_per_s"] *= ranks
    log.write(row)
    progress.set_postfix(
        sps=f"{row['steps_per_s']:.0f}", reward=f"{row['episode_reward']:.1f}", stack=f"{row['stack_rate']:.2f}"
    )


STOP_FILE = "STOP"
"""A file of this name in the run folder asks every rank to stop as :class:`DeferredInterrupt` does: the ``--gpus``
launcher writes it on Ctrl-C or SIGTERM, so torchrun and the ranks never see a signal and all exit cleanly."""


class DeferredInterrupt:
    """Inside ``with``: the first Ctrl-C (SIGINT) only sets :attr:`requested`, so the loop finishes the iteration
    under way and saves a checkpoint of whole iterations; a second one raises ``KeyboardInterrupt`` at once.
    SIGTERM asks the same and never stops at once: under ``--gpus`` the terminal's Ctrl-C reaches every rank and
    torchrun then terminates them, which must not count as the second Ctrl-C (torchrun kills what is still running
    30 s later)."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}
        self._interrupts = 0

    def _handle(self, signum: int, frame: Any) -> None:
        if signum == signal.SIGINT:
            self._interrupts += 1
            if self._interrupts > 1:
                raise KeyboardInterrupt
        if not self.requested:
            print("\nStopping: finishing this iteration, then saving (Ctrl-C again stops at once, unsaved)", flush=True)
        self.requested = True

    def __enter__(self) -> DeferredInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
