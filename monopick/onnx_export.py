"""Export a trained policy's actor to ONNX: ``monopick export-onnx --policy runs/gpu/policy.pt --out policy.onnx``.

The graph takes the raw observations the env gives and returns the deterministic action (the Gaussian mean, clipped
to [-1, 1]); input normalisation is inside it:

- pixels mode: inputs ``rgb`` uint8 (N, 3k, H, W) (k = the policy's frame stack, oldest image first) and ``cpe``
  float32 (N, 3);
- state mode: input ``state`` float32 (N, K).

Output ``actions`` float32 (N, 7). N is dynamic.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn


class ActorGraph(nn.Module):
    """The actor of an :class:`monopick.rl.networks.ActorCritic` with positional inputs, for tracing."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model
        self.keys = list(model.actor_keys)  # an asymmetric critic's privileged state is not an input

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        obs = dict(zip(self.keys, inputs, strict=True))
        return self.model.actor_mean(self.model.normalize_obs(obs)).clamp(-1.0, 1.0)


def load_actor(path: str | Path) -> tuple[ActorGraph, dict[str, torch.Tensor]]:
    """The actor of a ``policy.pt`` / ``checkpoint.pt`` on the CPU and example inputs of batch size 2."""
    from .kernels.observe import STATE_DIM
    from .policy import load_actor_critic

    model, cfg, size = load_actor_critic(path)
    graph = ActorGraph(model).eval()
    examples = {
        "rgb": torch.randint(0, 256, (2, 3 * cfg.frame_stack, size, size), dtype=torch.uint8),
        "cpe": torch.randn(2, 3),
        "state": torch.randn(2, STATE_DIM),
    }
    return graph, {k: examples[k] for k in graph.keys}


def export_onnx(policy_path: str | Path, out: str | Path) -> Path:
    """Write the ONNX graph of the policy at ``policy_path`` to ``out``."""
    graph, inputs = load_actor(policy_path)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    batch = torch.export.Dim("batch", min=1)
    torch.onnx.export(
        graph,
        tuple(inputs.values()),
        str(out),
        input_names=list(inputs),
        output_names=["actions"],
        dynamic_shapes=(tuple({0: batch} for _ in inputs),),  # one entry: the *inputs tuple
        dynamo=True,
        external_data=False,  # one self-contained file
    )
    return out
