"""Warp's launches on torch's current CUDA stream.

Torch queues its work on its *current* stream (the default one, or the one a ``torch.cuda.stream(s)`` block makes
current); Warp on its own, its device's stream. The two agree only while both are the legacy default stream: inside
a torch stream block, a kernel could read an action tensor torch has not finished writing. Every Warp launch of the
env and of the gradient bridge (which the differentiable rollout and soft camera go through) runs inside
:func:`on_torch_stream`, so it is queued behind torch's work on that stream and torch's next op behind it, with no
synchronisation."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
import warp as wp


@contextmanager
def on_torch_stream(device: wp.context.Device | str) -> Iterator[None]:
    """Warp's ``device`` (a Warp device or its name) for the block and, on CUDA, torch's current stream of it as
    Warp's stream (entered waiting for Warp's previous stream, so work queued there before still comes first)."""
    device = wp.get_device(device)
    with wp.ScopedDevice(device):
        if not device.is_cuda:
            yield
            return
        with wp.ScopedStream(wp.stream_from_torch(torch.cuda.current_stream(device.ordinal))):
            yield
