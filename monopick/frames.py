"""Memory for the eye-in-hand policy: the latest k images stacked on the channel axis.

While carrying the white cube the camera loses sight of the purple one, so the paper notes that history matters.
:class:`FrameStack` gives the policy ``obs["rgb"]`` as uint8 (N, 3k, H, W), oldest image first; at an episode's
first step every slot holds that first image. Everything stays on the env's device; one in-place shift per step.
"""

from __future__ import annotations

import torch

from .env import PickPlaceEnv


class FrameHistory:
    """Rolling buffer of the latest ``k`` images of N envs, uint8 (N, 3k, H, W)."""

    def __init__(self, k: int, like: torch.Tensor) -> None:
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"frame stack must be a positive integer, got {k!r}")
        self.k = k
        n, c, h, w = like.shape
        self.stacked = torch.zeros(n, c * k, h, w, dtype=like.dtype, device=like.device)
        self.channels = c

    def push(self, rgb: torch.Tensor, started: torch.Tensor) -> torch.Tensor:
        """Append ``rgb`` (N, 3, H, W); envs flagged in ``started`` (N,) bool forget their history first."""
        c = self.channels
        if self.k > 1:
            self.stacked[:, :-c] = self.stacked[:, c:].clone()
        self.stacked[:, -c:] = rgb
        fill = rgb.repeat(1, self.k, 1, 1)
        self.stacked.copy_(torch.where(started.view(-1, 1, 1, 1), fill, self.stacked))
        return self.stacked


class FrameStack:
    """``env`` with ``obs["rgb"]`` replaced by the stack of its latest ``k`` images; everything else passes through."""

    def __init__(self, env: PickPlaceEnv, k: int) -> None:
        self.env = env
        self.history = FrameHistory(k, env.obs["rgb"])
        self.all_started = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def _stacked(self, obs: dict[str, torch.Tensor], started: torch.Tensor) -> dict[str, torch.Tensor]:
        out = dict(obs)
        out["rgb"] = self.history.push(obs["rgb"], started)
        return out

    def reset(self) -> dict[str, torch.Tensor]:
        return self._stacked(self.env.reset(), self.all_started)

    def step(self, actions: torch.Tensor):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return self._stacked(obs, self.env.episode_step == 0), reward, terminated, truncated, info

    def state_dict(self) -> dict:
        state = self.env.state_dict()
        state["frames.stacked"] = self.history.stacked.cpu().numpy().copy()
        return state

    def load_state_dict(self, state: dict) -> dict[str, torch.Tensor]:
        obs = self.env.load_state_dict({k: v for k, v in state.items() if k != "frames.stacked"})
        self.history.stacked.copy_(torch.from_numpy(state["frames.stacked"]))
        out = dict(obs)
        out["rgb"] = self.history.stacked
        return out
