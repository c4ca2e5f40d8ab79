"""Data-parallel PPO over ``torch.distributed`` (the paper's "DPPO"): one process per GPU, one synchronous update.

Every rank simulates its own envs with its own seed and keeps an identical copy of the networks. What makes the
copies stay identical, and equal to one process learning on all ranks' data at once:

- parameters are broadcast from rank 0 at start;
- gradients are averaged across ranks after every backward pass (equal shard sizes make that the gradient of the
  mean loss over the concatenated minibatch);
- advantage normalisation uses the mean and std of the concatenated minibatch;
- running normalisers (inputs, values) merge the statistics of every rank's batch;
- the KL that drives the adaptive learning rate is averaged, so every rank takes the same learning rate.

Without an initialised process group every function here is a no-op, so single-process code pays nothing.
Launch with ``torchrun --nproc-per-node K -m monopick.train ...`` (or ``monopick train --gpus K``); NCCL on GPUs,
gloo on CPUs.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
from torch import nn


def active() -> bool:
    """True inside an initialised process group of more than one rank."""
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def rank() -> int:
    return dist.get_rank() if active() else 0


def world_size() -> int:
    return dist.get_world_size() if active() else 1


def init_from_environment(device_type: str) -> tuple[int, int]:
    """Join the process group ``torchrun`` describes (``WORLD_SIZE`` > 1); returns ``(rank, local_rank)``."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return 0, 0
    os.environ.setdefault("NCCL_NVLS_ENABLE", "0")  # never NVLink multicast on shared hosts
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device_type == "cuda" else "gloo")
    return dist.get_rank(), int(os.environ.get("LOCAL_RANK", "0"))


def all_reduce_mean_(tensor: torch.Tensor) -> torch.Tensor:
    """Average ``tensor`` over ranks, in place."""
    if active():
        dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
        tensor.div_(dist.get_world_size())
    return tensor


def all_reduce_sum_(tensor: torch.Tensor) -> torch.Tensor:
    """Sum ``tensor`` over ranks, in place."""
    if active():
        dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor


def agree_any(flag: bool, device: str) -> bool:
    """True on every rank when ``flag`` is True on any rank (so all ranks stop at the same iteration); ``device`` is
    this rank's torch device (NCCL reduces CUDA tensors)."""
    if not active():
        return flag
    vote = torch.tensor([float(flag)], device=device)
    return bool(all_reduce_sum_(vote).item() > 0)


def average_gradients(parameters: list[nn.Parameter]) -> None:
    """Average the gradients of ``parameters`` over ranks, in one flat all-reduce."""
    if not active():
        return
    grads = [p.grad for p in parameters if p.grad is not None]
    flat = torch.cat([g.reshape(-1) for g in grads])
    all_reduce_mean_(flat)
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def global_mean_std(x: torch.Tensor, weights: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and (unbiased) std of ``x`` as if all ranks' ``x`` were concatenated; with ``weights`` (same shape,
    in {0, 1}) only the entries of weight 1 count."""
    # One pass over float64 moments: a single all-reduce, without float32 cancellation.
    x64 = x.to(torch.float64)
    w64 = torch.ones_like(x64) if weights is None else weights.to(torch.float64)
    moments = torch.stack(((w64 * x64).sum(), (w64 * x64.square()).sum(), w64.sum()))
    if active():
        moments = all_reduce_sum_(moments)
    total, total_sq, n = moments.unbind()
    mean = total / n.clamp_min(1.0)
    var = (total_sq - n * mean * mean) / (n - 1.0).clamp_min(1.0)
    return mean.to(x.dtype), var.clamp_min(0.0).sqrt().to(x.dtype)


def broadcast_module(module: nn.Module) -> None:
    """Copy rank 0's parameters and buffers to every rank."""
    if active():
        for tensor in list(module.parameters()) + list(module.buffers()):
            dist.broadcast(tensor.data, src=0)
