"""Model soups: one policy file whose networks are the weighted mean of several fine-tunes' networks.

Fine-tunes of one policy that differ only in their seeds end far apart in closed loop on a CPU budget, yet their
weights stay close (a few per cent of their norm), and the mean of such weights is a network that works (Wortsman
et al. 2022, "Model soups"; "WiSE-FT" for a fine-tune and its start). ``monopick soup`` writes it as an ordinary
``policy.pt``: ``monopick eval``, ``--init-policy`` and ``export-onnx`` read it as any other.

Only files that hold the same networks are mixed: the same observation mode, network, frame stacking, critic and
image size, and the same tensor names and shapes; anything else is refused, naming the file and what differs. A
file whose critic reads a shorter privileged state (an older one) is widened first, as ``--init-policy`` does.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from .checkpoints import (
    POLICY_FORMAT,
    atomic_save,
    learner_config,
    load_checkpoint,
    network_weights,
    saved_state_dim,
    widen_state_inputs,
)

# What two files' networks must share to be averaged entry by entry.
SHARED_MODEL_FIELDS = ("obs_mode", "network", "frame_stack", "frame_stride", "asymmetric_critic")


def soup_weights(count: int, weights: Sequence[float] | None) -> list[float]:
    """The mixing weights of ``count`` files, normalised to sum 1 (uniform when ``weights`` is None).
    ``ValueError`` when their number differs from ``count`` or any is negative or not finite, or all are 0."""
    if count < 1:
        raise ValueError("a soup needs at least one policy file")
    if weights is None:
        return [1.0 / count] * count
    if len(weights) != count:
        raise ValueError(f"{len(weights)} weights given for {count} policy files: give one per file")
    values = [float(w) for w in weights]
    if any(not (0.0 <= w < float("inf")) for w in values):
        raise ValueError(f"soup weights must be finite and >= 0, got {values}")
    total = sum(values)
    if total <= 0.0:
        raise ValueError("soup weights are all 0: at least one must be > 0")
    return [w / total for w in values]


def _describe(data: dict[str, Any]) -> dict[str, Any]:
    model = learner_config(data).model
    described = {field: getattr(model, field) for field in SHARED_MODEL_FIELDS}
    return {**described, "image_size": data["env_config"]["image_size"]}


def average_policies(paths: Sequence[str | Path], weights: Sequence[float] | None = None) -> dict[str, Any]:
    """A policy file's contents (``POLICY_FORMAT``) whose networks are ``sum_i w_i * network_i`` over the policy
    files or checkpoints ``paths`` (``weights`` normalised, uniform by default), computed in float64; the configs
    are the first file's, ``init_policy`` records ``{"soup": [{"path", "weight", "env_steps"}, ...]}``."""
    mix = soup_weights(len(paths), weights)
    loaded = [load_checkpoint(path, kind=POLICY_FORMAT) for path in paths]
    width = max(saved_state_dim(network_weights(data)) for data in loaded)
    nets = [widen_state_inputs(network_weights(data), width) for data in loaded]
    first = loaded[0]
    ours = _describe(first)
    for path, data, net in zip(paths[1:], loaded[1:], nets[1:], strict=True):
        theirs = _describe(data)
        differing = [f"{k}={theirs[k]!r} ({paths[0]}: {ours[k]!r})" for k in ours if theirs[k] != ours[k]]
        if differing:
            raise ValueError(f"{path} holds other networks than {paths[0]}: {', '.join(differing)}")
        if set(net) != set(nets[0]):
            extra = sorted(set(net) ^ set(nets[0]))
            raise ValueError(f"{path} and {paths[0]} differ in their tensors: {', '.join(extra[:5])}")
        for name, tensor in net.items():
            if tensor.shape != nets[0][name].shape:
                raise ValueError(f"{path}'s {name} is {tuple(tensor.shape)}, {paths[0]}'s {tuple(nets[0][name].shape)}")
    model = {}
    for name, tensor in nets[0].items():
        if tensor.is_floating_point():
            total = sum(w * net[name].to(torch.float64) for w, net in zip(mix, nets, strict=True))
            model[name] = total.to(tensor.dtype)
        else:  # counters and the like are not mixed
            model[name] = tensor.clone()
    return {
        "format": POLICY_FORMAT,
        "env_config": first["env_config"],
        "ppo_config": first["ppo_config"],
        "model": model,
        "iteration": max(int(d.get("iteration", 0)) for d in loaded),
        "env_steps": max(int(d.get("env_steps", 0)) for d in loaded),
        "init_policy": {
            "soup": [
                {"path": str(path), "weight": w, "env_steps": int(d.get("env_steps", 0))}
                for path, w, d in zip(paths, mix, loaded, strict=True)
            ]
        },
    }


def write_soup(out: str | Path, paths: Sequence[str | Path], weights: Sequence[float] | None = None) -> Path:
    """Write :func:`average_policies` of ``paths`` to ``out`` (atomically; parent folders made). Refuses to write
    over one of its own ingredients, which would lose that file."""
    out = Path(out)
    if any(Path(path).resolve() == out.resolve() for path in paths):
        raise ValueError(f"--out {out} is one of the policies being mixed: write the soup elsewhere")
    data = average_policies(paths, weights)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(data, out)
    return out
