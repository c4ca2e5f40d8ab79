"""What PPO and DAgger both train: the actor-critic, its optimiser, its normalisers and its random streams.

:class:`Learner` owns them and offers the few things both algorithms do with them: act (sample, or take the mean),
evaluate the critic, set the learning rate, count updates, and checkpoint it all. The algorithms
(:class:`monopick.rl.ppo.PPO`, :class:`monopick.rl.dagger.DaggerRunner`) hold a learner; neither owns the other's
parts.

The learning rate is a 0-d tensor on the device shared with a fused Adam, so a schedule that changes it (PPO's
KL-adaptive one) needs no host sync. Values: with ``normalize_value`` the critic predicts returns normalised by a
running mean / std (:attr:`Learner.value_normalizer`); :meth:`Learner.act` and :meth:`Learner.value` return them
de-normalised, in return scale.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import torch
from torch import nn

from . import distributed
from .config import ConfigError, TrainConfig
from .losses import gaussian_log_prob
from .networks import ActorCritic
from .normalize import RunningMeanStd
from .storage import ObsSpec

__all__ = ["ActOutput", "Learner"]


class ActOutput(NamedTuple):
    """Result of :meth:`Learner.act` (N = batch)."""

    actions: torch.Tensor  # (N, A) raw Gaussian sample (clamp before env.step)
    log_prob: torch.Tensor  # (N,)
    value: torch.Tensor  # (N,) de-normalised
    mu: torch.Tensor  # (N, A)
    sigma: torch.Tensor  # (N, A)


def _make_adam(params: list[nn.Parameter], lr: torch.Tensor) -> torch.optim.Adam:
    """Adam with a tensor learning rate (needs the fused or the single-tensor kernel)."""
    try:
        return torch.optim.Adam(params, lr=lr, eps=1e-8, fused=True)
    except (RuntimeError, ValueError, TypeError):
        return torch.optim.Adam(params, lr=lr, eps=1e-8, foreach=False)


class Learner:
    """The networks being trained and what updates them.

    Args:
        cfg: the learner's settings (``cfg.model`` shapes the networks).
        action_dim: A (7 for the arm).
        image_size: H == W of the image the networks read (pixels mode).
        image_margin: pixels of obs["rgb"] beyond each edge of that image (``EnvConfig.image_margin``): what the
            rollouts store, and the update's augmentation cuts its views from.
        state_dim: K of obs["state"] (state mode / asymmetric critic).
        cpe_dim: width of obs["cpe"].
        device: torch device of the env.
    """

    def __init__(
        self,
        cfg: TrainConfig,
        action_dim: int = 7,
        image_size: int | None = None,
        state_dim: int | None = None,
        cpe_dim: int = 3,
        device: torch.device | str = "cpu",
        image_margin: int = 0,
    ) -> None:
        self.cfg = cfg
        self.image_margin = int(image_margin)
        self.device = torch.device(device)
        self.action_dim = int(action_dim)
        self.model = ActorCritic(
            cfg.model, action_dim, image_size=image_size, state_dim=state_dim, cpe_dim=cpe_dim, seed=cfg.seed
        ).to(self.device)
        self.value_normalizer: RunningMeanStd | None = (
            RunningMeanStd((), clip=None).to(self.device) if cfg.ppo.normalize_value else None
        )
        self._lr = torch.tensor(float(cfg.update.lr), dtype=torch.float32, device=self.device)
        distributed.broadcast_module(self.model)
        self.params = list(self.model.parameters())
        self.optimizer = _make_adam(self.params, self._lr)
        self.sample_generator = torch.Generator(device=self.device).manual_seed(int(cfg.seed) * 2 + 1)
        self.minibatch_generator = torch.Generator(device=self.device).manual_seed(int(cfg.seed) * 2 + 2)
        self.updates = 0
        """Updates made so far (one per training iteration, whichever algorithm made it)."""

    @classmethod
    def from_env(cls, cfg: TrainConfig, env: Any) -> Learner:
        """Build for an env following the contract (``action_dim``, ``image_size``, ``state_dim``, ``device``).
        ``ConfigError`` when the networks read an image and the env renders none (``renderer="none"``)."""
        obs = getattr(env, "obs", None)
        reads_image = cfg.model.obs_mode == "pixels"
        if reads_image and isinstance(obs, Mapping) and "rgb" not in obs:
            raise ConfigError(
                "obs_mode='pixels' reads the eye-in-hand image, and this env renders none (renderer='none'): "
                "use renderer 'warp' (or 'newton'), or obs_mode='state'"
            )
        return cls(
            cfg,
            action_dim=env.action_dim,
            image_size=getattr(env, "image_size", None),
            state_dim=getattr(env, "state_dim", None),
            device=env.device,
            image_margin=getattr(env, "image_margin", 0),
        )

    def obs_spec(self) -> ObsSpec:
        """The observation entries the networks read, as the env gives them (the image with its margin): key ->
        (shape of one sample, dtype)."""
        m = self.model
        spec: dict[str, tuple[tuple[int, ...], torch.dtype]] = {}
        for k in m.obs_keys:
            if k == "rgb":
                assert m.image_size is not None
                side = m.image_size + 2 * self.image_margin
                spec[k] = ((3 * self.cfg.model.frame_stack, side, side), torch.uint8)
            elif k == "cpe":
                spec[k] = ((m.cpe_dim,), torch.float32)
            else:
                assert m.state_dim is not None
                spec[k] = ((int(m.state_dim),), torch.float32)
        return spec

    # ---------------------------------------------------------------- learning rate
    @property
    def lr(self) -> float:
        """Current learning rate (reads the device tensor: a host sync)."""
        return float(self._lr.item())

    @property
    def lr_tensor(self) -> torch.Tensor:
        """The 0-d device tensor Adam reads its learning rate from; a schedule may write it in place."""
        return self._lr

    def set_lr(self, lr: float) -> None:
        """Set the learning rate of the next optimiser steps (a device-tensor write, no host sync)."""
        self._lr.fill_(lr)

    # ---------------------------------------------------------------- acting
    def denormalize_value(self, v: torch.Tensor) -> torch.Tensor:
        """Critic output -> return scale."""
        return self.value_normalizer.denormalize(v) if self.value_normalizer is not None else v

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor]) -> ActOutput:
        """Sample actions ``N(mu, exp(log_std))`` (unclipped: clamp before ``env.step``) for raw observations."""
        mu, v = self.model(self.model.normalize_obs(obs))
        log_std = self.model.action_log_std()
        sigma = log_std.exp().expand_as(mu)
        noise = torch.randn(mu.shape, generator=self.sample_generator, device=mu.device, dtype=mu.dtype)
        actions = mu + sigma * noise
        return ActOutput(actions, gaussian_log_prob(actions, mu, log_std), self.denormalize_value(v), mu, sigma)

    @torch.no_grad()
    def act_deterministic(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """``clamp(mu, -1, 1)`` (N, A) for evaluation."""
        return self.model.actor_mean(self.model.normalize_obs(obs)).clamp(-1.0, 1.0)

    @torch.no_grad()
    def value(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """De-normalised V(o) (N,)."""
        return self.denormalize_value(self.model.critic_value(self.model.normalize_obs(obs)))

    # ---------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed for an exact resume (aliases the live tensors, like ``nn.Module.state_dict``)."""
        return {
            "model": self.model.state_dict(),
            "value_normalizer": self.value_normalizer.state_dict() if self.value_normalizer is not None else None,
            "optimizer": self.optimizer.state_dict(),
            "lr": self._lr.detach().clone(),
            "sample_generator": self.sample_generator.get_state(),
            "minibatch_generator": self.minibatch_generator.get_state(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output (tensors may be on any device)."""
        self.model.load_state_dict(state["model"])
        if self.value_normalizer is not None:
            if state["value_normalizer"] is None:
                raise ValueError("checkpoint has no value normaliser but normalize_value is on")
            self.value_normalizer.load_state_dict(state["value_normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
        self._lr.copy_(torch.as_tensor(state["lr"]).to(self._lr.device))
        for group in self.optimizer.param_groups:  # keep the schedule's tensor inside Adam
            group["lr"] = self._lr
        self.sample_generator.set_state(torch.as_tensor(state["sample_generator"]).cpu())
        self.minibatch_generator.set_state(torch.as_tensor(state["minibatch_generator"]).cpu())
        self.updates = int(state["updates"])
