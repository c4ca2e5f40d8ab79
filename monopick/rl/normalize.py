"""Running mean / variance normalisers (on the device, float64 accumulators).

:class:`RunningMeanStd` keeps ``mean``, ``var`` (population variance) and ``count`` as
float64 buffers of an ``nn.Module``, so they move with ``.to(device)`` and appear in
``state_dict()`` for checkpoints. Batches are merged with the parallel form of
Welford's algorithm (Chan et al.), which is exact for any split of the data:

    delta = mean_b - mean;  n = count + count_b
    mean' = mean + delta * count_b / n
    M2'   = var * count + var_b * count_b + delta^2 * count * count_b / n;  var' = M2' / n

No update reads a value back to the host (the batch size is known from the shape).

Used for low-dim inputs (``cpe`` (N, 3), ``state`` (N, K)) and for values (shape ``()``):
the critic predicts normalised values, :meth:`denormalize` maps them back to returns
for GAE.
"""

from __future__ import annotations

import torch
from torch import nn

from . import distributed

__all__ = ["RunningMeanStd"]


class RunningMeanStd(nn.Module):
    """Running mean/std of samples of shape ``shape``.

    Args:
        shape: shape of one sample, e.g. ``(3,)`` for cpe or ``()`` for values.
        epsilon: added to the variance before the square root.
        clip: normalised outputs are clamped to ``[-clip, clip]`` (``None``: no clamp).
    """

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-5, clip: float | None = 5.0) -> None:
        super().__init__()
        self.shape = tuple(shape)
        self.epsilon = float(epsilon)
        self.clip = clip
        self.register_buffer("mean", torch.zeros(self.shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(self.shape, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge a batch ``x`` of shape ``(*batch, *shape)`` into the statistics."""
        x = x.detach().reshape(-1, *self.shape).to(torch.float64)
        n = x.shape[0]
        if n == 0:
            return
        batch_mean = x.mean(dim=0)
        batch_var = x.var(dim=0, unbiased=False)
        if distributed.active():  # merge every rank's batch (equal sizes): the statistics of their concatenation
            batch_sq = distributed.all_reduce_mean_(batch_var + batch_mean.square())
            batch_mean = distributed.all_reduce_mean_(batch_mean)
            batch_var = batch_sq - batch_mean.square()
            n = n * distributed.world_size()
        delta = batch_mean - self.mean
        total = self.count + n
        new_mean = self.mean + delta * (n / total)
        m2 = self.var * self.count + batch_var * n + delta.square() * (self.count * n / total)
        self.mean.copy_(new_mean)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    @property
    def std(self) -> torch.Tensor:
        """``sqrt(var + epsilon)`` (float64)."""
        return torch.sqrt(self.var + self.epsilon)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """``(x - mean) / std`` (clamped), returned in ``x.dtype``; ``x`` is ``(*batch, *shape)``."""
        mean = self.mean.to(x.dtype)
        inv_std = (1.0 / self.std).to(x.dtype)
        y = (x - mean) * inv_std
        if self.clip is not None:
            y = y.clamp(-self.clip, self.clip)
        return y

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`normalize` (without the clamp): ``y * std + mean``."""
        return y * self.std.to(y.dtype) + self.mean.to(y.dtype)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # noqa: D102 - alias
        return self.normalize(x)

    def extra_repr(self) -> str:
        return f"shape={self.shape}, epsilon={self.epsilon}, clip={self.clip}"
