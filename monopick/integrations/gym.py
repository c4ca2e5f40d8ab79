"""Gymnasium 1.x front ends of :class:`monopick.PickPlaceEnv`; importing this module registers them.

    import gymnasium as gym
    import monopick.integrations.gym  # noqa: F401  (registers the ids below)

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
(``DISABLED``: reset finished worlds with ``reset(options={"reset_mask": mask})``). As Gymnasium's vector envs do
under ``SAME_STEP``, the finished episode's ``reward`` and flags come in the same step, ``info["final_info"]`` is
its ``info`` with a mask ``"_KEY"`` beside every key, ``info["_final_info"]`` marks the finished worlds, and
``info["final_obs"]`` / ``info["_final_obs"]`` give their last observation, so truncations can be bootstrapped from
it: with ``numpy=True`` an object array of per-world observation dicts (``None`` for the others), as Gymnasium's
``SyncVectorEnv`` gives; with tensors a dict of full-batch tensors whose finished rows hold the final values (no
host sync). ``final_obs`` is given for the variants without ``rgb`` (its last image is not rendered: that would be
a second render per step); every variant has the privileged state as ``info["final_state"]``.

``make_vec(..., max_episode_steps=T)`` sets the time limit (``episode_length``, or ``episode_seconds`` with a
``policy_rate``); ``reset(seed=s)`` seeds the scene draws of world ``i`` by ``(s, i)``, so a list of seeds must be
``s, s + 1, ...`` (what Gymnasium makes of one seed).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..kernels.observe import STATE_DIM, STATE_SLICES
from ..sim.config import EnvConfig
from ..sim.env import ACTION_DIM, PickPlaceEnv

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


def _time_limit(settings: dict[str, Any]) -> dict[str, Any]:
    """Gymnasium's ``max_episode_steps`` as the EnvConfig field that sets the time limit."""
    settings = dict(settings)
    steps = settings.pop("max_episode_steps", None)
    if steps is None:
        return settings
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"max_episode_steps must be a positive integer, got {steps!r}")
    rate = settings.get("policy_rate")
    name, value = ("episode_seconds", steps / float(rate)) if rate else ("episode_length", steps)
    if name in settings and settings[name] != value:
        raise ValueError(f"max_episode_steps={steps} and {name}={settings[name]} set two time limits: give one")
    settings[name] = value
    return settings


def _env_config(keys: tuple[str, ...], num_envs: int, settings: dict[str, Any]) -> EnvConfig:
    settings = _time_limit(settings)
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
        self.single_observation_space = observation_space(self.keys, self.env.render_size)
        self.single_action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset every world (or ``options["reset_mask"]``'s, bool (num_envs,)); ``seed`` restarts the scene draws."""
        if isinstance(seed, (list, tuple)):
            seed = self._one_seed(list(seed))
        super().reset(seed=seed)
        mask = (options or {}).get("reset_mask")
        if mask is not None:
            mask = torch.as_tensor(mask, device=self.device)
        obs = self.env.reset(seed=seed, mask=mask)
        return self._out(self._view(obs)), {}

    def _one_seed(self, seeds: list) -> int | None:
        """The scene seed of a per-world list (module doc)."""
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset(seed=list) needs one seed per world ({self.num_envs}), got {len(seeds)}")
        if all(s is None for s in seeds):
            return None
        first = seeds[0]
        if not isinstance(first, int) or seeds != [first + i for i in range(self.num_envs)]:
            raise ValueError(
                f"reset(seed=list): world i draws its scenes from (seed, i), so the list must be seed, seed + 1, "
                f"... (got {seeds[:4]}{'...' if len(seeds) > 4 else ''}); pass one int"
            )
        return first

    def step(self, actions: Any) -> tuple[dict[str, Any], Any, Any, Any, dict[str, Any]]:
        if not isinstance(actions, torch.Tensor):
            actions = torch.as_tensor(np.asarray(actions, dtype=np.float32), device=self.device)
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        info = dict(info)
        info["final_info"] = {**info, **{f"_{key}": done for key in info}}
        info["_final_info"] = done
        final_obs = self._final_obs(info["final_state"])
        if final_obs is not None:
            info["final_obs"], info["_final_obs"] = final_obs, done
        out = self._out((reward, terminated, truncated, info))
        if self.numpy and final_obs is not None:
            out[3]["final_obs"] = self._per_world(out[3]["final_obs"], out[3]["_final_obs"])
        return self._out(self._view(obs)), *out

    def _final_obs(self, final_state: torch.Tensor) -> dict[str, torch.Tensor] | None:
        """The finished episodes' last observation in full-batch tensors, for the variants without an image."""
        if "rgb" in self.keys:
            return None
        known = {"state": final_state, "cpe": final_state[:, STATE_SLICES["grip_pos"]]}
        return {k: known[k] for k in self.keys}

    @staticmethod
    def _per_world(batch: dict[str, np.ndarray], done: np.ndarray) -> np.ndarray:
        """Gymnasium's ``final_obs`` layout: an object array of one observation dict per finished world."""
        per_world = np.full(len(done), None, dtype=object)
        for i in np.flatnonzero(done):
            per_world[i] = {k: v[i] for k, v in batch.items()}
        return per_world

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
        autoreset_keys = ("final_obs", "_final_obs", "_final_info")  # a single env is reset by its caller
        scalars = {k: v[0] for k, v in info.items() if isinstance(v, np.ndarray) and k not in autoreset_keys}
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
