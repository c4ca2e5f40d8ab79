"""The paper's evaluation (Table 1): a fixed number of fresh episodes, all envs in parallel, no episode counted twice.

Episode accounting: episode ``k`` (0 <= k < E) runs in the env that frees up when it is its turn. At the start env
``i`` runs episode ``i``; whenever envs finish, the next unassigned episode numbers go to them in env order. An env
left without an episode keeps stepping but is not counted, and the evaluation runs until every one of the E
episodes has ended by itself (stack, time limit or physics reset): none is cut short by the batch. With the same
policy, seed and E the same episodes get the same numbers, so the table is reproducible.

Failure causes, judged at an episode's last step from its phase flags, the env's held test (``info["held"]``) and
the privileged state (``info["final_state"]``):

- ``never_grasped``: the white cube was never held;
- ``purple_knocked_off``: the purple cube left the table top;
- ``dropped``: grasped, never over the purple cube, and not held at the end;
- ``rolled_off``: it was over the purple cube (lift & align) but is not on it at the end;
- ``timed_out``: anything else that ran out of time (e.g. still holding the cube).

:class:`FailureRecorder` keeps the first few failures of each cause as GIFs (eye-in-hand beside a third-person view).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from PIL import Image
from tqdm import tqdm

from .kernels.observe import STATE_SLICES
from .policy import Policy
from .render.camera import ThirdPersonView
from .sim.buffers import PHASE_FLAGS
from .sim.env import PickPlaceEnv

FAILURE_CAUSES = ("never_grasped", "purple_knocked_off", "dropped", "rolled_off", "timed_out")
PAPER_ROWS = (
    {"policy": "paper: pixels + CPE (reported)", "grasp": 149, "lift_align": 149, "stack": 147, "episodes": 150,
     "mean_steps": 125.7, "mean_reward": 541.8},
    {"policy": "paper: MLP on cube centres (reported)", "grasp": 150, "lift_align": 149, "stack": 148, "episodes": 150,
     "mean_steps": 51.3, "mean_reward": 577.5},
)  # fmt: skip


@dataclass
class EpisodeRecords:
    """Per-episode outcomes, each a tensor of shape (E,), indexed by episode number."""

    grasped: torch.Tensor
    lifted_aligned: torch.Tensor
    stacked: torch.Tensor
    steps: torch.Tensor
    reward: torch.Tensor
    cause: torch.Tensor
    """Index into :data:`FAILURE_CAUSES`, -1 for a stack."""
    env_index: torch.Tensor
    """Which env ran the episode."""
    seen: torch.Tensor = field(repr=False)
    """How many times each episode was recorded (1 for every episode once the evaluation is done)."""

    def row(self, name: str, policy_dt: float = 1.0 / 60.0) -> dict:
        """The Table 1 row of these episodes, plus failure counts; ``policy_dt`` [s] converts the mean steps of
        stacks into seconds (``mean_seconds``), which compares policies acting at different rates."""
        episodes = int(self.stacked.numel())
        stacked = self.stacked
        causes = {c: int((self.cause == i).sum()) for i, c in enumerate(FAILURE_CAUSES)}
        return {
            "policy": name,
            "episodes": episodes,
            "grasp": int(self.grasped.sum()),
            "lift_align": int(self.lifted_aligned.sum()),
            "stack": int(stacked.sum()),
            "mean_steps": round(float(self.steps[stacked].float().mean()), 1) if bool(stacked.any()) else None,
            "mean_seconds": (
                round(float(self.steps[stacked].float().mean()) * policy_dt, 2) if bool(stacked.any()) else None
            ),
            "mean_reward": round(float(self.reward.mean()), 1),
            "failures": causes,
        }


def classify_failures(info: dict[str, torch.Tensor], env: PickPlaceEnv) -> torch.Tensor:
    """Cause index (N,) of each ending episode from a step's ``info``: its phase flags, ``held`` (the env's own
    test, :mod:`monopick.kernels.episode`) and the final privileged state (N, K); -1 where it stacked."""
    spec = env.cfg.scene
    purple = info["final_state"][:, STATE_SLICES["purple_pos"]]
    table_z = spec.table_center[2]
    offset = (purple[:, :2] - torch.tensor(spec.table_center[:2], device=purple.device)).abs().amax(dim=1)
    purple_off = (purple[:, 2] < table_z) | (offset > 0.5 * spec.table_size)
    held, grasped, lifted_aligned, stacked = (info[k] for k in ("held", *PHASE_FLAGS))
    cause = torch.full_like(stacked, FAILURE_CAUSES.index("timed_out"), dtype=torch.long)
    cause = torch.where(lifted_aligned & ~held, FAILURE_CAUSES.index("rolled_off"), cause)
    cause = torch.where(grasped & ~lifted_aligned & ~held, FAILURE_CAUSES.index("dropped"), cause)
    cause = torch.where(purple_off, FAILURE_CAUSES.index("purple_knocked_off"), cause)
    cause = torch.where(~grasped, FAILURE_CAUSES.index("never_grasped"), cause)
    return torch.where(stacked, -1, cause)


def run_episodes(
    env: PickPlaceEnv,
    policy: Policy,
    episodes: int,
    on_step: Callable[[dict, torch.Tensor, torch.Tensor, torch.Tensor], None] | None = None,
    progress: bool = True,
) -> EpisodeRecords:
    """Run exactly ``episodes`` fresh episodes (see module doc) and return their outcomes.

    ``on_step(obs, episode_of_env, ended, info)`` is called after every step with the episode number each env ran
    during that step (-1 if none) and which of them ended, e.g. to record videos.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    n, dev = env.num_envs, env.device
    records = EpisodeRecords(
        grasped=torch.zeros(episodes, dtype=torch.bool, device=dev),
        lifted_aligned=torch.zeros(episodes, dtype=torch.bool, device=dev),
        stacked=torch.zeros(episodes, dtype=torch.bool, device=dev),
        steps=torch.zeros(episodes, dtype=torch.int32, device=dev),
        reward=torch.zeros(episodes, device=dev),
        cause=torch.zeros(episodes, dtype=torch.long, device=dev),
        env_index=torch.full((episodes,), -1, dtype=torch.long, device=dev),
        seen=torch.zeros(episodes, dtype=torch.int32, device=dev),
    )
    env_ids = torch.arange(n, device=dev)
    episode_of_env = torch.where(env_ids < episodes, env_ids, -1)
    next_episode = torch.tensor(min(n, episodes), device=dev)
    obs = env.reset()
    bar = tqdm(total=episodes, desc="episodes", unit="ep", disable=not progress)
    counted = 0
    while counted < episodes:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        ended = terminated | truncated
        counted_now = ended & (episode_of_env >= 0)
        if bool(counted_now.any()):  # most steps end no counted episode: skip the bookkeeping
            slots = episode_of_env[counted_now]
            cause = classify_failures(info, env)
            for name in PHASE_FLAGS:
                getattr(records, name)[slots] = info[name][counted_now]
            records.steps[slots] = info["episode_steps"][counted_now]
            records.reward[slots] = info["episode_return"][counted_now]
            records.cause[slots] = cause[counted_now]
            records.env_index[slots] = env_ids[counted_now]
            records.seen[slots] += 1
            now = int((records.seen > 0).sum())
            bar.update(now - counted)
            counted = now
        if on_step is not None:
            on_step(obs, episode_of_env, ended, info)
        # The next episode numbers go to the envs that just ended, in env order.
        candidates = next_episode + torch.cumsum(ended.long(), 0) - 1
        assigned = torch.where(candidates < episodes, candidates, -1)
        episode_of_env = torch.where(ended, assigned, episode_of_env)
        next_episode = next_episode + ended.long().sum()
    bar.close()
    if not bool((records.seen == 1).all()):
        raise RuntimeError("episode accounting: an episode was recorded more than once")
    return records


class FailureRecorder:
    """Saves the first ``per_cause`` failed episodes of each cause as GIFs: the eye-in-hand view beside a fixed
    third-person view of the same world.

    Use ``policy = recorder.wrap(policy)`` and ``on_step=recorder.on_step`` with :func:`run_episodes`. Frames stay
    on the env's device (``(T, N, 3, H, W)`` twice) until an episode worth saving ends.
    """

    def __init__(self, env: PickPlaceEnv, folder: str | Path, per_cause: int = 3, fps: int = 30) -> None:
        self.env, self.folder, self.per_cause, self.fps = env, Path(folder), per_cause, fps
        n, s, t = env.num_envs, env.render_size, env.cfg.episode_length
        self.eye = torch.zeros(t, n, 3, s, s, dtype=torch.uint8, device=env.device)
        self.side = torch.zeros_like(self.eye)
        self.side_view = ThirdPersonView(env.model, env.cfg.scene.table_center, n, s, renderer=env.cfg.renderer)
        self.saved = {cause: 0 for cause in FAILURE_CAUSES}
        self.written: list[Path] = []

    def wrap(self, policy: Policy) -> Policy:
        def recorded(obs: dict[str, torch.Tensor]) -> torch.Tensor:
            step = self.env.episode_step.long().clamp(max=self.eye.shape[0] - 1)
            envs = torch.arange(self.env.num_envs, device=self.env.device)
            self.eye[step, envs] = obs["rgb"]
            self.side[step, envs] = self.side_view.render(self.env.state)
            return policy(obs)

        return recorded

    def on_step(self, obs, episode_of_env, ended, info) -> None:
        if all(count >= self.per_cause for count in self.saved.values()) or not bool(ended.any()):
            return
        cause = classify_failures(info, self.env)
        for env in (ended & (episode_of_env >= 0) & (cause >= 0)).nonzero().flatten().tolist():
            name = FAILURE_CAUSES[int(cause[env])]
            if self.saved[name] >= self.per_cause:
                continue
            self.saved[name] += 1
            length = int(info["episode_steps"][env])
            frames = torch.cat((self.eye[:length, env], self.side[:length, env]), dim=3)  # side by side
            self._write_gif(frames, self.folder / f"{name}_episode{int(episode_of_env[env]):04d}.gif")

    def _write_gif(self, frames: torch.Tensor, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        stride = max(1, round(1.0 / (self.env.cfg.policy_dt * self.fps)))
        images = [Image.fromarray(f) for f in frames[::stride].permute(0, 2, 3, 1).cpu().numpy()]
        scale = max(1, math.ceil(128 / images[0].height))
        images = [im.resize((im.width * scale, im.height * scale), Image.NEAREST) for im in images]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / self.fps), loop=0)
        self.written.append(path)


def markdown_table(rows: list[dict]) -> str:
    """Table 1 as markdown: successes / episodes, mean steps (and seconds) of successful episodes, mean episode
    reward (of the reward each policy's env pays)."""
    lines = [
        "| policy | Grasp | Lift & Align | Stack | mean steps (stacks) | mean seconds (stacks) | mean reward |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        e = r["episodes"]
        seconds = r.get("mean_seconds")
        if seconds is None and r["mean_steps"] is not None:
            seconds = round(r["mean_steps"] / 60.0, 2)  # the paper's rows: 60 Hz
        lines.append(
            f"| {r['policy']} | {r['grasp']}/{e} | {r['lift_align']}/{e} | {r['stack']}/{e} | "
            f"{r['mean_steps'] if r['mean_steps'] is not None else '-'} | {seconds if seconds is not None else '-'} "
            f"| {r['mean_reward']} |"
        )
    return "\n".join(lines)
