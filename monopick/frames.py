"""Memory for the eye-in-hand policy: k past images stacked on the channel axis.

While carrying the white cube the camera loses sight of the purple one, and in the last centimetres of the approach
the hand hides the white one, so the paper notes that history matters. :class:`FrameStack` gives the policy
``obs["rgb"]`` as uint8 (N, 3k, H, W), oldest image first: the images of steps t - (k-1)s, ..., t - s, t for a
stride s. At an episode's first step every slot holds that first image. Everything stays on the env's device; one
in-place shift per step.
"""

from __future__ import annotations

import torch

from .env import PickPlaceEnv


class FrameHistory:
    """Rolling buffer of N envs' latest images; :meth:`push` returns every ``stride``-th of them, ``k`` in all.

    ``recent`` uint8 (N, 3 * span, H, W) holds the latest span = (k - 1) * stride + 1 images, oldest first;
    ``stacked`` uint8 (N, 3k, H, W) is the policy's view of it, rewritten in place by each push.
    """

    def __init__(self, k: int, like: torch.Tensor, stride: int = 1) -> None:
        for name, value in (("frame stack", k), ("frame stride", stride)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.stride = stride
        n, c, h, w = like.shape
        span = (k - 1) * stride + 1
        self.recent = torch.zeros(n, c * span, h, w, dtype=like.dtype, device=like.device)
        self.stacked = torch.zeros(n, c * k, h, w, dtype=like.dtype, device=like.device)
        self.channels = c

    def push(self, rgb: torch.Tensor, started: torch.Tensor) -> torch.Tensor:
        """Append ``rgb`` (N, 3, H, W); envs flagged in ``started`` (N,) bool forget their history first."""
        c, recent = self.channels, self.recent
        if recent.shape[1] > c:
            recent[:, :-c] = recent[:, c:].clone()
        recent[:, -c:] = rgb
        fill = rgb.repeat(1, recent.shape[1] // c, 1, 1)
        recent.copy_(torch.where(started.view(-1, 1, 1, 1), fill, recent))
        return self._select()

    def restore(self, recent: torch.Tensor) -> torch.Tensor:
        """Set the buffer to ``recent`` (N, 3 * span, H, W), a saved copy of :attr:`recent`; returns the new view."""
        self.recent.copy_(recent)
        return self._select()

    def _select(self) -> torch.Tensor:
        n, _, h, w = self.recent.shape
        every_stride = self.recent.view(n, -1, self.channels, h, w)[:, :: self.stride]
        self.stacked.copy_(every_stride.reshape(self.stacked.shape))
        return self.stacked


class FrameStack:
    """``env`` with ``obs["rgb"]`` replaced by the stack of its latest ``k`` images; everything else passes through."""

    def __init__(self, env: PickPlaceEnv, k: int, stride: int = 1) -> None:
        self.env = env
        self.history = FrameHistory(k, env.obs["rgb"], stride)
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
        state["frames.recent"] = self.history.recent.cpu().numpy().copy()
        return state

    def load_state_dict(self, state: dict) -> dict[str, torch.Tensor]:
        obs = self.env.load_state_dict({k: v for k, v in state.items() if k != "frames.recent"})
        out = dict(obs)
        out["rgb"] = self.history.restore(torch.from_numpy(state["frames.recent"]))
        return out
