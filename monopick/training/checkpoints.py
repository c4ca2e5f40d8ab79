"""Checkpoint and policy files: what they hold, how they are written, and how they are read without running code.

A run folder holds two kinds of file, both ``torch.save`` dicts of tensors and plain values only (str, int, float,
bool, None, lists, tuples, dicts):

- ``checkpoint.pt`` (:data:`CHECKPOINT_FORMAT`): everything an exact resume needs: the learner (networks,
  optimiser, normalisers, RNG states), the env's device arrays, the runner's state, the configs as plain dicts;
- ``policy.pt`` (:data:`POLICY_FORMAT`): the networks' weights on the CPU and the configs, for ``monopick eval``,
  ``export-onnx``, ``export-usd`` and ``--init-policy``.

Every file is read with ``torch.load(weights_only=True)``: a pickle that asks for any other Python object (which
is how a crafted file runs code while it is read) is refused before anything in it is built. Files are written
atomically (a temporary file, then a rename), so an interrupted write leaves the previous file whole.
"""

from __future__ import annotations

import os
import pickle
import re
from pathlib import Path
from typing import Any

import torch

from ..kernels.observe import STATE_DIM
from ..rl.config import TrainConfig
from ..rl.learner import Learner
from ..sim.config import EnvConfig, scene_overrides

CHECKPOINT_FORMAT = "monopick-checkpoint-2"
POLICY_FORMAT = "monopick-policy-1"


def atomic_save(obj: dict[str, Any], path: Path) -> None:
    """``torch.save`` to a temporary file beside ``path``, then rename it over ``path``."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def env_config_dict(cfg: EnvConfig) -> dict[str, Any]:
    """The fields of an env config as plain values: the scene as its fields that differ from the default scene."""
    plain = {name: value for name, value in vars(cfg).items() if name != "scene"}
    return {**plain, "scene": scene_overrides(cfg.scene)}


def load_checkpoint(path: str | Path, kind: str = CHECKPOINT_FORMAT) -> dict[str, Any]:
    """Read a checkpoint (``kind=CHECKPOINT_FORMAT``) or a policy file (``kind=POLICY_FORMAT``: either kind of
    file serves, a checkpoint holds the networks too). Errors say what is wrong with the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        wanted = re.search(r"GLOBAL (\S+)", str(error))
        if wanted is None:
            raise ValueError(f"{path} is not a readable checkpoint (a damaged or foreign file)") from error
        raise ValueError(
            f"{path} was refused: it asks to build the Python object {wanted.group(1)}, and unpickling objects "
            "other than tensors and plain values can run code; monopick files hold none"
        ) from error
    except Exception as error:  # torch raises many types for a damaged file
        raise ValueError(f"{path} is not a readable checkpoint ({type(error).__name__}: {error})") from error
    formats = (CHECKPOINT_FORMAT, POLICY_FORMAT) if kind == POLICY_FORMAT else (CHECKPOINT_FORMAT,)
    if not isinstance(data, dict) or data.get("format") not in formats:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{path} is not a monopick {kind} file (found {found!r})")
    return data


def network_weights(data: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The networks' ``state_dict`` in a loaded policy file (``model``) or checkpoint (``learner.model``)."""
    return data["model"] if "model" in data else data["learner"]["model"]


def saved_state_dim(weights: dict[str, torch.Tensor]) -> int:
    """How many privileged-state entries a network's weights read (the layout grows at its end: older policies
    read fewer, :mod:`monopick.kernels.observe`); :data:`STATE_DIM` when no part reads the state."""
    # a state MLP's first layer (actor in state mode, critic in state mode or asymmetric) is (hidden, K)
    for name in ("actor_trunk.0.weight", "critic_trunk.0.weight"):
        if name in weights:
            return int(weights[name].shape[1])
    return STATE_DIM


def learner_config(data: dict[str, Any]) -> TrainConfig:
    """The learner settings a loaded file was trained with."""
    return TrainConfig.from_flat(data["ppo_config"])


def write_policy(
    path: Path, learner: Learner, env_cfg: EnvConfig, env_steps: int, init_policy: dict[str, Any] | None
) -> None:
    """Write ``policy.pt``: the learner's networks on the CPU (it loads anywhere) and the configs."""
    atomic_save(
        {
            "format": POLICY_FORMAT,
            "env_config": env_config_dict(env_cfg),
            "ppo_config": learner.cfg.to_flat(),
            "model": {k: v.cpu() for k, v in learner.model.state_dict().items()},
            "iteration": learner.updates,
            "env_steps": env_steps,
            "init_policy": init_policy,
        },
        path,
    )


def init_from_policy(path: str | Path, learner: Learner, env_cfg: EnvConfig, partial: bool = False) -> dict[str, Any]:
    """Load the network weights of a policy file or checkpoint into ``learner.model``; returns where they came
    from (``{"path", "env_steps"}``, with ``partial``: also ``"fresh"``, the names of this network's tensors left at
    their initialisation). ``ValueError`` naming both sides when the file's networks do not fit. A file trained on a
    shorter privileged state is widened (:func:`widen_state_inputs`); one trained by DAgger keeps this run's
    ``init_log_std`` (DAgger fits the mean alone). With ``partial`` the file's network preset may differ: every
    tensor whose name and shape this run's network shares is loaded (a ``fast`` policy's first two convolutions,
    CPE branch, head and normalisers into a ``keypoints`` student), the rest keep their fresh initialisation."""
    data = load_checkpoint(path, kind=POLICY_FORMAT)
    trained, ours = learner_config(data).model, learner.cfg.model
    fields = ["obs_mode", "frame_stack", "asymmetric_critic"] + ([] if partial else ["network"])
    if ours.frame_stack > 1:  # the same weights would see frames spaced differently
        fields.append("frame_stride")
    mismatched = [f"{f}={getattr(trained, f)!r} (this run: {getattr(ours, f)!r})" for f in fields
                  if getattr(trained, f) != getattr(ours, f)]  # fmt: skip
    size = data["env_config"]["image_size"]
    if ours.obs_mode == "pixels" and size != env_cfg.image_size:
        mismatched.append(f"image_size={size} (this run: {env_cfg.image_size})")
    if mismatched:
        hint = "" if partial or trained.network == ours.network else " (--init-partial loads what the networks share)"
        raise ValueError(f"--init-policy {path} was trained with {', '.join(mismatched)}{hint}")
    weights = widen_state_inputs(network_weights(data), learner.model.state_dim)
    if learner_config(data).dagger.teacher == "expert":  # DAgger never trains the std: keep this run's initial one
        weights["log_std"] = learner.model.log_std.detach().clone()
    origin = {"path": str(path), "env_steps": int(data.get("env_steps", 0))}
    if partial:
        own = learner.model.state_dict()
        shared = {k: v for k, v in weights.items() if k in own and own[k].shape == v.shape}
        origin["fresh"] = sorted(set(own) - set(shared))
        weights = own | shared
    learner.model.load_state_dict(weights)
    return origin


def widen_state_inputs(weights: dict[str, torch.Tensor], state_dim: int | None) -> dict[str, torch.Tensor]:
    """``weights`` of a network trained on fewer privileged-state entries (the layout grows at its end) made to read
    ``state_dim``: zero weights for the new entries and a unit normaliser, so the network computes what it did."""
    widened = dict(weights)
    for name in ("actor_trunk.0.weight", "critic_trunk.0.weight"):
        w = weights.get(name)
        if w is not None and state_dim is not None and w.shape[1] < state_dim:
            widened[name] = torch.cat([w, w.new_zeros(w.shape[0], state_dim - w.shape[1])], dim=1)
    mean, var = weights.get("normalizers.state.mean"), weights.get("normalizers.state.var")
    if mean is not None and var is not None and state_dim is not None and mean.shape[0] < state_dim:
        extra = state_dim - mean.shape[0]
        widened["normalizers.state.mean"] = torch.cat([mean, mean.new_zeros(extra)])
        widened["normalizers.state.var"] = torch.cat([var, var.new_ones(extra)])
    return widened
