"""Memory for the eye-in-hand policy: k past images stacked on the channel axis.

While carrying the white cube the camera loses sight of the purple one, and in the last centimetres of the approach
the hand hides the white one, so the paper notes that history matters. :meth:`FrameHistory.stack` gives the policy
``obs["rgb"]`` as uint8 (N, 3k, H, W), oldest image first: the images of steps t - (k-1)s, ..., t - s, t for a
stride s, none from before the episode's first step (``obs["first"]``): those slots repeat the first image. It is the
one place frames are stacked: :class:`FrameStack` applies it to an env for training, and a trained policy
(:func:`monopick.policy.load_trained`) applies it to the observations it is given.

Everything stays on the env's device. Each step writes one image into a ring of the latest ``(k-1) s + 1`` images
and gathers the k the policy sees into the output buffer: two image copies, whatever k.
"""

from __future__ import annotations

import torch

from .env import PickPlaceEnv


class FrameHistory:
    """The latest images of N envs in a ring; :meth:`stack` returns every ``stride``-th of them, ``k`` in all.

    ``ring`` uint8 (N, span, 3, H, W), span = (k - 1) * stride + 1, holds the latest span images (slot ``head`` the
    newest); ``age`` int64 (N,) counts each env's images since its episode began (at most span - 1); ``stacked``
    uint8 (N, 3k, H, W) is the policy's view, rewritten in place by each :meth:`stack`.
    """

    def __init__(self, k: int, like: torch.Tensor, stride: int = 1) -> None:
        for name, value in (("frame stack", k), ("frame stride", stride)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        n, c, h, w = like.shape
        self.span = (k - 1) * stride + 1
        self.ring = torch.zeros(n, self.span, c, h, w, dtype=like.dtype, device=like.device)
        self.age = torch.zeros(n, dtype=torch.int64, device=like.device)
        self.head = 0
        self.stacked = torch.zeros(n, c * k, h, w, dtype=like.dtype, device=like.device)
        # Steps back from the newest image of each output slot, oldest slot first.
        self._back = torch.arange(k - 1, -1, -1, device=like.device) * stride

    def stack(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``obs`` with ``rgb`` (N, 3, H, W) replaced by the stack of the latest images; envs flagged in
        ``obs["first"]`` (N,) bool begin a new history with this image."""
        self.head = (self.head + 1) % self.span
        self.ring[:, self.head] = obs["rgb"]
        self.age = torch.where(obs["first"], 0, (self.age + 1).clamp(max=self.span - 1))
        self._gather()
        return dict(obs, rgb=self.stacked)

    def _gather(self) -> None:
        """Write the k images the policy sees into :attr:`stacked`."""
        slots = (self.head - torch.minimum(self._back[None, :], self.age[:, None])) % self.span  # (N, k)
        n, k = slots.shape
        index = slots.view(n, k, 1, 1, 1).expand(-1, -1, *self.ring.shape[2:])
        torch.gather(self.ring, 1, index, out=self.stacked.view(n, k, *self.ring.shape[2:]))

    def state_dict(self) -> dict[str, torch.Tensor]:
        """CPU copies of the ring, the ages and the head (for an exact resume)."""
        return {"ring": self.ring.cpu().clone(), "age": self.age.cpu().clone(), "head": torch.tensor(self.head)}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_dict` output, :attr:`stacked` included."""
        self.ring.copy_(state["ring"])
        self.age.copy_(state["age"])
        self.head = int(state["head"])
        self._gather()


class FrameStack:
    """``env`` with ``obs["rgb"]`` replaced by the stack of its latest ``k`` images; everything else passes through."""

    def __init__(self, env: PickPlaceEnv, k: int, stride: int = 1) -> None:
        self.env = env
        self.history = FrameHistory(k, env.obs["rgb"], stride)

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def reset(self) -> dict[str, torch.Tensor]:
        return self.history.stack(self.env.reset())

    def step(self, actions: torch.Tensor):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return self.history.stack(obs), reward, terminated, truncated, info

    def state_dict(self) -> dict[str, torch.Tensor]:
        state = self.env.state_dict()
        state.update({f"frames.{k}": v for k, v in self.history.state_dict().items()})
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        obs = self.env.load_state_dict({k: v for k, v in state.items() if not k.startswith("frames.")})
        self.history.load_state_dict({k[len("frames.") :]: v for k, v in state.items() if k.startswith("frames.")})
        return dict(obs, rgb=self.history.stacked)
