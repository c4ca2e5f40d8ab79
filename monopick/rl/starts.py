"""Expert starts: a start-state curriculum for PPO.

PPO from the task's resets must find the cube, close the fingers around it and lift before the lift, align and
stack terms pay anything: 96M env steps of the privileged baseline never got there (``benchmarks/RESULTS.md``). With
expert starts, a share ``expert_starts`` of the episodes begins with the scripted expert driving for a random number
of steps (uniform in 1 .. ``expert_start_steps``); the policy then takes over wherever the expert left the arm: above
the cube, around it, carrying it, over the stack. It meets the states that pay from its first iteration on, and
learns from there backwards. The policy still sees only its own observation; the expert reads the privileged state
and is not deployed.

The expert's steps are not the policy's: their actions were not sampled from it, so they carry weight 0 in the PPO
losses and the advantage normalisation (``RolloutStorage.add``); the KL that steers an adaptive lr still reads
them, as a measure of how far the policy moved on the states it was shown. GAE needs no change: the expert drives
only the first steps of an episode, so no policy step's return reaches back into them. The episode statistics
count only the episodes the policy drove from the reset, so the success rates stay those of the task.

Per-env state, all on the env's device: steps the expert still drives int32 (N,), whether the episode began with the
expert bool (N,), and one generator.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch

Teacher = Callable[[dict[str, torch.Tensor]], torch.Tensor]


class ExpertStarts:
    """Which envs the expert drives now, drawn again at every episode start.

    Args:
        expert: ``actions = expert(obs)`` float32 (N, A) in [-1, 1].
        num_envs: N.
        share: probability that an episode begins with the expert, in [0, 1).
        max_steps: the longest expert start [policy steps], >= 1.
        seed: seeds the draws.
        device: the env's device.
    """

    def __init__(
        self, expert: Teacher, num_envs: int, share: float, max_steps: int, seed: int, device: torch.device | str
    ) -> None:
        self.expert = expert
        self.share = float(share)
        self.max_steps = int(max_steps)
        self.device = torch.device(device)
        self.steps_left = torch.zeros(num_envs, dtype=torch.int32, device=self.device)
        self.aided = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(int(seed) * 2 + 5)

    def begin(self, starting: torch.Tensor) -> None:
        """Draw the expert's share of the episodes that start now: ``starting`` bool (N,)."""
        n = self.steps_left.shape[0]
        aided = torch.rand(n, generator=self.generator, device=self.device) < self.share
        steps = torch.randint(1, self.max_steps + 1, (n,), generator=self.generator, device=self.device)
        steps = torch.where(aided, steps.to(torch.int32), torch.zeros_like(self.steps_left))
        self.steps_left = torch.where(starting, steps, self.steps_left)
        self.aided = torch.where(starting, aided, self.aided)

    def choose(self, obs: Mapping[str, torch.Tensor], actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The actions to send, (N, A): the expert's where it drives, ``actions`` elsewhere; and each env's loss
        weight float32 (N,): 0 where the expert drives."""
        driving = self.steps_left > 0
        expert = self.expert(dict(obs)).clamp(-1.0, 1.0)
        return torch.where(driving[:, None], expert, actions), (~driving).to(torch.float32)

    def advance(self, done: torch.Tensor) -> None:
        """After ``env.step``: count the step off, and draw again for the envs whose episode ended (``done`` (N,))."""
        self.steps_left = (self.steps_left - 1).clamp_min(0)
        self.begin(done)

    def state_dict(self) -> dict[str, Any]:
        """The per-env draws, the generator and the expert's own state (for an exact resume)."""
        expert = self.expert.state_dict() if hasattr(self.expert, "state_dict") else None
        return {
            "steps_left": self.steps_left,
            "aided": self.aided,
            "generator": self.generator.get_state(),
            "expert": expert,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.steps_left = state["steps_left"].to(self.device)
        self.aided = state["aided"].to(self.device)
        self.generator.set_state(torch.as_tensor(state["generator"]).cpu())
        if state["expert"] is not None:
            self.expert.load_state_dict(state["expert"])
