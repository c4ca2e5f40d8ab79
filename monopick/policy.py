"""Policies for evaluation and recording: the built-in ones and trained ones loaded from a checkpoint.

A policy is a callable ``actions = policy(obs)`` with ``obs`` the env's observation dict and ``actions`` float32
(N, 7) in [-1, 1]. Trained policies act deterministically (the Gaussian's mean).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from .rl.config import ModelConfig
from .rl.networks import ActorCritic
from .sim.config import EnvConfig
from .sim.env import ACTION_DIM, PickPlaceEnv
from .sim.frames import FrameHistory
from .training.checkpoints import POLICY_FORMAT, learner_config, load_checkpoint, network_weights, saved_state_dim
from .training.expert import ScriptedExpert

Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]
BUILT_IN = ("expert", "random", "zero")
PRETRAINED_DIR = Path(__file__).parent / "pretrained"
PRETRAINED = (
    "paper-state.pt",
    "paper-pixels.pt",
    "ppo-state.pt",
    "paper-pixels-robust.pt",
    "paper-pixels-camera.pt",
    "paper-pixels-look.pt",
)
"""The policies shipped in ``monopick/pretrained`` (``monopick eval --pretrained``): the privileged state baseline
and the eye-in-hand pixel policy, both distilled by DAgger (``monopick train --preset paper-state`` /
``paper-pixels``), PPO from scratch on the state (``--preset ppo-state``; every PPO file's name begins ``ppo-``),
and the pixel policy fine-tuned with photometric augmentation (``--preset paper-pixels-robust-cpu --init-policy
monopick/pretrained/paper-pixels.pt``), for scenes lit or coloured otherwise, and that one fine-tuned further under
the renderer's zooms and camera-mount offsets, for a camera a few millimetres off its mount: on the CPU
(``--preset paper-pixels-camera-cpu``, twice: a quarter, then half of the training offsets, the second step three
seeds averaged by ``monopick soup``), then on a GPU (``--preset paper-pixels-camera --env appearance_strength=1``,
twice: the full training offsets); and the mean of the weights of two GPU fine-tunes, for other light and tints and a
camera further off its mount too: one under the whole training look (``--env appearance=train --env
appearance_strength=1``, from the earlier mean of that camera policy and its own fine-tune under that look), one under
the camera's offsets with learner-side shifts, rotations and zooms of the images (``--env appearance_strength=1
--ppo-augment-shift 3 --ppo-augment-rotate-deg 3 --ppo-augment-zoom 0.12``, from the camera policy)."""


def pretrained_paths() -> list[Path]:
    """The shipped policy files; ``FileNotFoundError`` naming any that is missing from this install."""
    paths = [PRETRAINED_DIR / name for name in PRETRAINED]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"pretrained policies missing from this install: {', '.join(missing)}")
    return paths


def trained_image_size(name: str | None) -> int | None:
    """The image side a checkpoint file was trained on; ``None`` for no policy, the built-in policies and names that
    are no file (:func:`make_policy` says what is wrong with those)."""
    if name is None or name in BUILT_IN or not Path(name).is_file():
        return None
    return load_actor_critic(name)[2]


RUN_FIELDS = (
    "num_envs", "device", "seed", "image_size", "image_margin", "renderer", "appearance", "appearance_strength",
    "appearance_share", "grasped_starts", "stack_starts",
    "start_hand_offset", "validate_actions", "autoreset", "depth", "shadows", "physics_backend", "physics_threads",
)  # fmt: skip
"""Env settings of a training run that are not the task a policy learned: an evaluation chooses its own."""


def trained_env_settings(name: str | None) -> dict:
    """The task a checkpoint file's policy was trained on (policy rate, action scale, episode length, reward,
    success test ...: its saved env config without :data:`RUN_FIELDS`); ``{}`` for the built-in policies and names
    that are no file. An evaluation builds its env from these, so a policy acts as it learned to."""
    if name is None or name in BUILT_IN or not Path(name).is_file():
        return {}
    saved = load_checkpoint(name, kind=POLICY_FORMAT).get("env_config", {})
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in saved.items() if k not in RUN_FIELDS}


DEFAULT_IMAGE_SIZE = 64
"""Camera image side [px] for policies that do not bring their own (built-in ones, state policies)."""


def policy_env_config(name: str | None, image_size: int | None = None, **settings) -> EnvConfig:
    """The env config to run policy ``name`` in: the task it learned (:func:`trained_env_settings`) with ``settings``
    (the run's: ``num_envs``, ``device``, ``seed``, ``renderer``, ``appearance`` ...) over it, at ``image_size``, else
    the size it was trained on, else :data:`DEFAULT_IMAGE_SIZE`."""
    size = image_size or trained_image_size(name) or DEFAULT_IMAGE_SIZE
    return EnvConfig(**{**trained_env_settings(name), **settings, "image_size": size})


def load_actor_critic(path: str | Path) -> tuple[ActorCritic, ModelConfig, int]:
    """The networks of a ``policy.pt`` or ``checkpoint.pt`` written by ``monopick train``, on the CPU in eval mode,
    with their model config and the image size they were trained on."""
    data = load_checkpoint(path, kind=POLICY_FORMAT)
    cfg = learner_config(data).model
    image_size = data["env_config"]["image_size"]
    weights = network_weights(data)
    model = ActorCritic(
        cfg, ACTION_DIM, image_size=image_size if cfg.obs_mode == "pixels" else None, state_dim=saved_state_dim(weights)
    )
    try:
        model.load_state_dict(weights)
    except RuntimeError as error:
        raise ValueError(f"{path} does not fit a {cfg.obs_mode} policy of this env: {error}") from error
    return model.eval(), cfg, image_size


def load_trained(path: str | Path, env: PickPlaceEnv) -> Policy:
    """The deterministic policy of a ``policy.pt`` or ``checkpoint.pt`` written by ``monopick train``.

    Raises ``ValueError`` naming both sides when the checkpoint was trained for another observation mode or image
    size than ``env`` provides.
    """
    model, cfg, trained_size = load_actor_critic(path)
    if cfg.obs_mode == "pixels" and trained_size != env.image_size:
        raise ValueError(
            f"{path} was trained on {trained_size}x{trained_size} images ({cfg.obs_mode} mode); "
            f"this env renders {env.image_size}x{env.image_size}: pass --image-size {trained_size}"
        )
    if cfg.obs_mode == "pixels" and "rgb" not in env.obs:
        raise ValueError(f"{path} is a pixel policy, and this env renders no image (renderer='none')")
    model = model.to(env.device)
    history = FrameHistory(cfg.frame_stack, env.obs["rgb"], cfg.frame_stride) if cfg.frame_stack > 1 else None

    @torch.no_grad()
    def act(obs: dict[str, torch.Tensor]) -> torch.Tensor:
        if history is not None:
            obs = history.stack(obs)
        return model.actor_mean(model.normalize_obs(obs)).clamp(-1.0, 1.0)

    return act


def make_policy(name: str, env: PickPlaceEnv, seed: int = 0) -> Policy:
    """``expert``, ``random`` (uniform, seeded), ``zero``, or the path of a trained checkpoint."""
    if name == "expert":
        return ScriptedExpert(env)
    if name == "random":
        generator = torch.Generator(device=env.device).manual_seed(seed)
        return lambda obs: torch.rand(env.num_envs, 7, generator=generator, device=env.device) * 2.0 - 1.0
    if name == "zero":
        return lambda obs: torch.zeros(env.num_envs, 7, device=env.device)
    if not Path(name).is_file():
        raise ValueError(f"policy {name!r} is neither one of {BUILT_IN} nor an existing checkpoint file")
    return load_trained(name, env)
