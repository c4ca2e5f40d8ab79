"""Gymnasium 1.x front ends of :class:`monopick.PickPlaceEnv`; importing this module registers them.

    import gymnasium as gym
    import monopick.gym  # noqa: F401  (registers the ids below)

    envs = gym.make_vec("monopick/PickStack-v0", num_envs=64, device="cuda")   # torch tensors on the GPU
    obs, info = envs.reset(seed=0)
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())

Registered ids (each also works with ``gymnasium.make`` as a single env, see :class:`PickStackEnv`):

============================== ====================================================================================
``monopick/PickStack-v0``      every observation: ``rgb``, ``cpe`` and ``state``
``monopick/PickStack-Pixels-v0`` the paper's policy inputs alone: ``rgb`` (eye-in-hand camera) and ``cpe``
``monopick/PickStack-State-v0`` the privileged ``state`` alone (the paper's MLP baseline; renders 8 x 8 images)
============================== ====================================================================================

Keyword arguments of ``make_vec`` / ``make`` are :class:`monopick.EnvConfig` fields (``image_size=84``,
``device="cpu"``, ``seed=3`` ...), plus ``numpy=True`` for NumPy arrays instead of torch tensors.

:class:`PickStackVectorEnv` returns torch tensors on the env's device, as Isaac Lab and ManiSkill do: the env's own
buffers, no copy, rewritten by the next step (clone what you keep). With ``numpy=True`` every step copies them into
NumPy arrays on the host (the observations too), for CPU users and Gymnasium's NumPy wrappers. Actions may be
torch tensors or anything NumPy can read, shape ``(num_envs, 7)`` in [-1, 1].

Autoreset: ``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP`` (the env resets a finished world inside
``step``, and the returned observation is its next episode's first) unless made with ``autoreset=False``
(``DISABLED``: reset finished worlds with ``reset(options={"reset_mask": mask})``). The finished episode's
``reward``, flags and ``info`` come in the same step; ``info["final_info"]`` is that ``info`` (the same tensors) with
the mask ``info["_final_info"]``. Its final observation is not kept, except for its privileged state,
``info["final_state"]`` (rendering the last image again would cost a second render per step).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .config import EnvConfig
from .env import ACTION_DIM, PickPlaceEnv
from .kernels.observe import STATE_DIM

VARIANTS = {
    "monopick/PickStack-v0": ("rgb", "cpe", "state"),
    "monopick/PickStack-Pixels-v0": ("rgb", "cpe"),
    "monopick/PickStack-State-v0": ("state",),
}
"""Registered id -> the observation entries it returns."""


def observation_space(keys: tuple[str, ...], image_size: int) -> spaces.Dict:
    """One world's observation space for ``keys``."""
    known = {
        "rgb": spaces.Box(0, 255, (3, image_size, image_size), np.uint8),
        "cpe": spaces.Box(-np.inf, np.inf, (3,), np.float32),
        "state": spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32),
    }
    return spaces.Dict({k: known[k] for k in keys})


def _env_config(keys: tuple[str, ...], num_envs: int, settings: dict[str, Any]) -> EnvConfig:
    settings = dict(settings)
    settings.pop("max_episode_steps", None)  # Gymnasium's name; the time limit is EnvConfig.episode_length
    if "rgb" not in keys:
        settings.setdefault("renderer", "none")  # nobody looks: no camera, no render
    elif settings.get("renderer") == "none":
        raise ValueError("these observations include 'rgb', and renderer='none' renders no image: drop one of them")
    unknown = sorted(set(settings) - set(EnvConfig.__dataclass_fields__))
    if unknown:
        raise TypeError(f"unknown monopick env setting(s) {unknown}; valid: {sorted(EnvConfig.__dataclass_fields__)}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    return EnvConfig(num_envs=num_envs, **settings)


class PickStackVectorEnv(VectorEnv):
    """A Gymnasium vector env over one :class:`PickPlaceEnv` of ``num_envs`` worlds (module doc).

    Args:
        num_envs: worlds.
        keys: the observation entries to return.
        numpy: return NumPy arrays (host copies) instead of the env's torch tensors.
        **settings: :class:`EnvConfig` fields.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self, num_envs: int = 16, keys: tuple[str, ...] = VARIANTS["monopick/PickStack-v0"], numpy: bool = False,
        **settings: Any,
    ) -> None:  # fmt: skip
        bad = sorted(set(keys) - {"rgb", "cpe", "state"})
        if bad or not keys:
            raise ValueError(f"observation keys must be some of ('rgb', 'cpe', 'state'), got {keys!r}")
        self.env = PickPlaceEnv(_env_config(tuple(keys), num_envs, settings))
        self.keys, self.numpy = tuple(keys), bool(numpy)
        self.num_envs, self.device = self.env.num_envs, self.env.device
        if not self.env.cfg.autoreset:
            self.metadata = dict(self.metadata, autoreset_mode=AutoresetMode.DISABLED)
        self.single_observation_space = observation_space(self.keys, self.env.image_size)
        self.single_action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset every world (or ``options["reset_mask"]``'s, bool (num_envs,)); ``seed`` restarts the scene draws."""
        super().reset(seed=seed)
        mask = (options or {}).get("reset_mask")
        if mask is not None:
            mask = torch.as_tensor(mask, device=self.device)
        obs = self.env.reset(seed=seed, mask=mask)
        return self._out(self._view(obs)), {}

    def step(self, actions: Any) -> tuple[dict[str, Any], Any, Any, Any, dict[str, Any]]:
        if not isinstance(actions, torch.Tensor):
            actions = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.device)
        obs, reward, terminated, truncated, info = self.env.step(actions)
        info = dict(info)
        info["final_info"], info["_final_info"] = dict(info), terminated | truncated
        return self._out(self._view(obs)), *self._out((reward, terminated, truncated, info))

    def _view(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: obs[k] for k in self.keys}

    def _out(self, value: Any) -> Any:
        """``value`` as the caller asked for it: the tensors themselves, or NumPy copies."""
        if not self.numpy:
            return value
        if isinstance(value, torch.Tensor):
            return value.detach().cpu().numpy().copy()
        if isinstance(value, dict):
            return {k: self._out(v) for k, v in value.items()}
        return type(value)(self._out(v) for v in value)

    def close_extras(self, **kwargs: Any) -> None:
        self.env = None


class PickStackEnv(gymnasium.Env):
    """One world as a plain ``gymnasium.Env`` with NumPy observations (a copy each step): for Gymnasium's env
    checker, single-env tools, and looking at one episode. It does not reset itself: after ``terminated`` or
    ``truncated`` call ``reset()``. For training, use the vector env: one world per Python call is slow.

    Args:
        keys: the observation entries to return.
        **settings: :class:`EnvConfig` fields (``num_envs`` is 1).
    """

    metadata = {"render_modes": []}

    def __init__(self, keys: tuple[str, ...] = VARIANTS["monopick/PickStack-v0"], **settings: Any) -> None:
        settings["autoreset"] = False
        self.vector = PickStackVectorEnv(1, keys=keys, numpy=True, **settings)
        self.observation_space = self.vector.single_observation_space
        self.action_space = self.vector.single_action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, _ = self.vector.reset(seed=seed)
        return {k: v[0] for k, v in obs.items()}, {}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.vector.step(np.asarray(action, dtype=np.float32)[None])
        scalars = {k: v[0] for k, v in info.items() if isinstance(v, np.ndarray)}
        return {k: v[0] for k, v in obs.items()}, float(reward[0]), bool(terminated[0]), bool(truncated[0]), scalars


def _vector_entry(keys: tuple[str, ...]):
    def make(num_envs: int = 16, **settings: Any) -> PickStackVectorEnv:
        return PickStackVectorEnv(num_envs, keys=keys, **settings)

    return make


def _single_entry(keys: tuple[str, ...]):
    def make(**settings: Any) -> PickStackEnv:
        return PickStackEnv(keys=keys, **settings)

    return make


def register() -> None:
    """Register :data:`VARIANTS` with Gymnasium (done on import; again is harmless)."""
    for env_id, keys in VARIANTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point=_single_entry(keys),
                vector_entry_point=_vector_entry(keys),
                disable_env_checker=True,  # its passive checker reads NumPy observations only; see tests/test_gym.py
            )


register()
