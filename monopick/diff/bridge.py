"""Torch autograd over Warp kernels: the forward records them on a ``wp.Tape``, the backward replays the tape.

A :class:`TapedOp` says which torch inputs it reads (and which of them it can differentiate), what outputs it
writes, and records its kernels in :meth:`TapedOp.record`. :func:`apply` runs it as one
``torch.autograd.Function``:

- inputs and outputs are zero-copy Warp views of torch tensors on the same device (CPU or GPU), batched however
  the op likes (N worlds first, by convention); each view of something to differentiate gets its own zeroed
  torch gradient buffer, which Warp writes and the backward returns without a copy;
- the backward copies the incoming output gradients into the outputs' buffers (Warp zeroes a gradient as it
  consumes it, so it must not alias torch's) and replays the tape once. A second backward through the same graph
  (``retain_graph=True``) raises, because the tape's intermediate arrays hold their last values, not the recorded
  ones (warp issue #1350); so does an input edited in place between forward and backward (torch's own version
  check), and asking for the gradient of an input the op cannot differentiate.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
import warp as wp

from ..sim.warp_stream import on_torch_stream


class TapedOp:
    """One differentiable Warp computation.

    Subclasses set :attr:`inputs` (name -> Warp dtype of the torch input's view), :attr:`differentiable` (the
    input names with gradients) and implement :meth:`outputs` and :meth:`record`.
    """

    name = "warp op"
    inputs: Mapping[str, Any] = {}
    differentiable: frozenset[str] = frozenset()

    def outputs(self, inputs: Mapping[str, torch.Tensor]) -> dict[str, tuple[torch.Tensor, Any]]:
        """Freshly allocated torch outputs by name, each with the Warp dtype of its view."""
        raise NotImplementedError

    def record(self, views: Mapping[str, wp.array], outputs: Mapping[str, wp.array]) -> None:
        """Launch the kernels (they are recorded: this runs inside the tape)."""
        raise NotImplementedError

    def before_backward(self) -> None:
        """Raise if the recorded tape can no longer be replayed (something it read was rewritten since)."""


def _view(tensor: torch.Tensor, dtype: Any, grad: torch.Tensor | None) -> wp.array:
    """Zero-copy Warp view of ``tensor`` (with ``grad`` as its gradient buffer, if given)."""
    if grad is None:
        return wp.from_torch(tensor.detach().contiguous(), dtype=dtype)
    return wp.from_torch(tensor.detach().contiguous(), dtype=dtype, grad=grad)


class _Function(torch.autograd.Function):
    @staticmethod
    def forward(ctx, op: TapedOp, names: tuple[str, ...], *tensors: torch.Tensor):  # noqa: ANN205
        inputs = dict(zip(names, tensors, strict=True))
        grads = {n: torch.zeros_like(t) for n, t in inputs.items() if t.requires_grad}
        views = {n: _view(t, op.inputs[n], grads.get(n)) for n, t in inputs.items()}
        outputs = op.outputs(inputs)
        out_grads = {n: torch.zeros_like(t) for n, (t, _) in outputs.items()}
        out_views = {n: wp.from_torch(t, dtype=dtype, grad=out_grads[n]) for n, (t, dtype) in outputs.items()}
        device = wp.device_from_torch(tensors[0].device)
        tape = wp.Tape()
        with on_torch_stream(device), tape:
            op.record(views, out_views)
        ctx.op, ctx.names, ctx.tape, ctx.device = op, names, tape, device
        ctx.grads, ctx.views, ctx.out_grads, ctx.out_views = grads, views, out_grads, out_views
        ctx.save_for_backward(*tensors)
        ctx.set_materialize_grads(True)
        return tuple(t for t, _ in outputs.values())

    @staticmethod
    def backward(ctx, *grad_outputs: torch.Tensor):  # noqa: ANN205
        ctx.saved_tensors  # noqa: B018  (torch raises here if an input was edited in place since the forward)
        if ctx.tape is None:
            raise RuntimeError(
                f"{ctx.op.name}: backward ran twice through one forward; the Warp tape is replayed once (its "
                "intermediate arrays keep their last values), so run the forward again instead of retain_graph=True"
            )
        ctx.op.before_backward()
        for buffer, grad in zip(ctx.out_grads.values(), grad_outputs, strict=True):
            buffer.copy_(grad)
        with on_torch_stream(ctx.device):
            ctx.tape.backward(grads={view: view.grad for view in ctx.out_views.values()})
        ctx.tape = None
        return (None, None, *(ctx.grads.get(name) for name in ctx.names))


def apply(op: TapedOp, **inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Run ``op`` on torch ``inputs`` (all on one device) as a differentiable function; returns its outputs in
    the order :meth:`TapedOp.outputs` gives them."""
    missing = sorted(set(op.inputs) - set(inputs))
    unknown = sorted(set(inputs) - set(op.inputs))
    if missing or unknown:
        raise TypeError(f"{op.name}: inputs missing {missing}, unknown {unknown}")
    devices = {t.device for t in inputs.values()}
    if len(devices) != 1:
        raise ValueError(f"{op.name}: inputs on several devices {sorted(map(str, devices))}")
    refused = sorted(n for n, t in inputs.items() if t.requires_grad and n not in op.differentiable)
    if refused:
        raise ValueError(
            f"{op.name}: no gradient with respect to {refused}; differentiable inputs: {sorted(op.differentiable)}"
        )
    wp.init()  # idempotent; the torch views below need the runtime
    names = tuple(op.inputs)
    return _Function.apply(op, names, *(inputs[n] for n in names))
