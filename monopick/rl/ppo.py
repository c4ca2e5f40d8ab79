"""PPO (clipped surrogate, rl_games flavour) on the device.

Environment contract (N = env.num_envs, everything on env.device)::

    obs = env.reset()                # dict of tensors
    obs["rgb"]    uint8   (N, 3, H, W)   eye-in-hand camera image, H == W == env.image_size
    obs["cpe"]    float32 (N, 3)         grip-site position [m]
    obs["state"]  float32 (N, K)         privileged low-dim state, K == env.state_dim
    obs, reward, terminated, truncated, info = env.step(actions)   # actions (N, 7) in [-1, 1]
    reward float32 (N,); terminated bool (N,) success; truncated bool (N,) time limit

Finished envs auto-reset inside ``step`` (the returned obs is already the first obs of
the new episode; no final obs is given). Time-outs are therefore bootstrapped with the
value of the *pre-step* observation: ``r_t += gamma * V(o_t) * (truncated & ~terminated)``
(rl_games' value bootstrap), and GAE stops at every episode end (see storage.py).

Actions are sampled unclipped from ``N(mu, exp(log_std))``; log-probs refer to the raw
sample and the env receives ``clamp(actions, -1, 1)`` (runner.py).

Loss of one minibatch (B transitions; advantages normalised per minibatch; means over the transitions of
weight 1 only, see ``RolloutStorage.add``)::

    ratio       = exp(log pi(a|o) - log pi_old(a|o))
    actor_loss  = -mean(min(ratio * A, clamp(ratio, 1 - clip, 1 + clip) * A))
    critic_loss = 0.5 * mean(max((v - R)^2, (v_old + clamp(v - v_old, -clip, clip) - R)^2))
                  (v, v_old, R in the value normaliser's space; without clip_value only the first)
    bounds_loss = mean_B sum_A (relu(mu - b)^2 + relu(-b - mu)^2),  b = soft_bound (1.1)
    entropy     = sum_A (0.5 + 0.5 log(2 pi) + log_std)
    loss        = actor_loss + value_coef * critic_loss - entropy_coef * entropy
                  + bounds_loss_coef * bounds_loss

followed by global grad-norm clipping and an Adam step. With ``lr_schedule='adaptive'``
the learning rate follows the KL(old || new) of each minibatch (computed from the
stored mu/sigma and the pre-step network): ``lr /= lr_factor`` if ``kl > 2 thr``,
``lr *= lr_factor`` if ``kl < thr / 2``, clamped to ``[lr_min, lr_max]``. The lr is a
0-d tensor on the device shared with a fused Adam, so the schedule needs no host
sync; metrics are kept as tensors and read back once at the end of :meth:`PPO.update`.

Normalisers: the value normaliser is updated with the rollout's returns at the start of
the update; the input normaliser is frozen during collection and the update (so the
first ratio is exactly 1) and updated with the rollout's observations at the end.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import torch
from torch import nn

from . import distributed
from .config import PPOConfig
from .networks import ActorCritic
from .normalize import RunningMeanStd
from .storage import Minibatch, ObsSpec, RolloutStorage

__all__ = [
    "random_shift",
    "PPO",
    "ActOutput",
    "METRIC_NAMES",
    "gaussian_log_prob",
    "gaussian_entropy",
    "gaussian_kl",
    "surrogate_loss",
    "value_loss",
    "bounds_loss",
    "adaptive_lr",
    "explained_variance",
]

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


# ------------------------------------------------------------------ formulas
def gaussian_log_prob(actions: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """Log density of a diagonal Gaussian, summed over the last dim: (B, A) -> (B,)."""
    z = (actions - mu) * torch.exp(-log_std)
    return (-0.5 * z.square() - log_std - _HALF_LOG_2PI).sum(-1)


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Gaussian: log_std (..., A) -> (...)."""
    return (0.5 + _HALF_LOG_2PI + log_std).sum(-1)


def gaussian_kl(mu_old: torch.Tensor, sigma_old: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """KL(N(mu_old, sigma_old) || N(mu, sigma)) summed over the last dim: (B, A) -> (B,)."""
    return (
        torch.log(sigma / sigma_old) + (sigma_old.square() + (mu_old - mu).square()) / (2.0 * sigma.square()) - 0.5
    ).sum(-1)


def _mean(x: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    """Mean of ``x`` (B,), or its mean over the entries of weight 1 (weights in {0, 1}, same shape)."""
    return x.mean() if weights is None else (x * weights).sum() / weights.sum().clamp_min(1.0)


def surrogate_loss(
    ratio: torch.Tensor, advantages: torch.Tensor, clip: float, weights: torch.Tensor | None = None
) -> torch.Tensor:
    """Clipped PPO surrogate (to minimise): ratio, advantages (B,) -> scalar; ``weights`` (B,) in {0, 1} keeps
    only the transitions of weight 1."""
    unclipped = ratio * advantages
    clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * advantages
    return -_mean(torch.minimum(unclipped, clipped), weights)


def value_loss(
    values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    clip: float,
    clip_value: bool = True,
    weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """0.5 * mean squared error, pessimistically clipped around ``old_values``: (B,) -> scalar; ``weights`` as in
    :func:`surrogate_loss`."""
    err = (values - returns).square()
    if clip_value:
        clipped = old_values + (values - old_values).clamp(-clip, clip)
        err = torch.maximum(err, (clipped - returns).square())
    return 0.5 * _mean(err, weights)


def bounds_loss(mu: torch.Tensor, bound: float = 1.1) -> torch.Tensor:
    """rl_games' soft bound on the action mean: mean_B sum_A of squared excess over +-bound."""
    high = torch.clamp_min(mu - bound, 0.0).square()
    low = torch.clamp_max(mu + bound, 0.0).square()
    return (high + low).sum(-1).mean()


def adaptive_lr(
    lr: torch.Tensor, kl: torch.Tensor, threshold: float, factor: float, lr_min: float, lr_max: float
) -> torch.Tensor:
    """KL-adaptive learning rate (tensor in, tensor out, no host sync)."""
    lr = torch.where(kl > 2.0 * threshold, lr / factor, lr)
    lr = torch.where(kl < 0.5 * threshold, lr * factor, lr)
    return lr.clamp(lr_min, lr_max)


def random_shift(images: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
    """Translate each image of ``images`` (B, C, H, W) by its own random offset in [-shift, shift] pixels along
    each axis, filling with the edge pixels (the random-shift augmentation of DrQ / RAD). Same dtype out."""
    if shift <= 0:
        return images
    b, _, h, w = images.shape
    padded = nn.functional.pad(images.float(), (shift, shift, shift, shift), mode="replicate")
    offsets = torch.randint(0, 2 * shift + 1, (2, b), generator=generator, device=images.device)
    rows = offsets[0, :, None] + torch.arange(h, device=images.device)
    cols = offsets[1, :, None] + torch.arange(w, device=images.device)
    batch = torch.arange(b, device=images.device)[:, None, None]
    shifted = padded.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]]  # (B, H, W, C)
    return shifted.permute(0, 3, 1, 2).to(images.dtype).contiguous()


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """``1 - Var(returns - values) / Var(returns)`` (population variances); NaN if Var(returns) == 0."""
    var_ret = returns.var(unbiased=False)
    ev = 1.0 - (returns - values).var(unbiased=False) / var_ret
    return torch.where(var_ret > 0, ev, torch.full_like(ev, float("nan")))


METRIC_NAMES: tuple[str, ...] = (
    "actor_loss",
    "critic_loss",
    "entropy",
    "kl",
    "clip_fraction",
    "bounds_loss",
    "grad_norm",
    "ratio_mean",
)
"""Per-minibatch metrics averaged by :meth:`PPO.update`; it adds ``lr``,
``explained_variance``, ``value_mean``, ``value_std`` (value normaliser) and ``log_std``."""


class ActOutput(NamedTuple):
    """Result of :meth:`PPO.act` (N = batch)."""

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


class PPO:
    """PPO learner: the actor-critic, its optimizer, the normalisers and the RNGs.

    Args:
        cfg: hyper-parameters.
        num_envs: N (validates ``cfg.num_minibatches`` against ``cfg.horizon * N``).
        action_dim: A (7 for the arm).
        image_size: H == W of obs["rgb"] (pixels mode).
        state_dim: K of obs["state"] (state mode / asymmetric critic).
        cpe_dim: width of obs["cpe"].
        device: torch device of the env.
    """

    def __init__(
        self,
        cfg: PPOConfig,
        num_envs: int,
        action_dim: int = 7,
        image_size: int | None = None,
        state_dim: int | None = None,
        cpe_dim: int = 3,
        device: torch.device | str = "cpu",
    ) -> None:
        self.cfg = cfg
        self.num_envs = int(num_envs)
        self.minibatch_size = cfg.minibatch_size(self.num_envs)
        self.device = torch.device(device)
        self.action_dim = int(action_dim)
        self.model = ActorCritic(cfg, action_dim, image_size=image_size, state_dim=state_dim, cpe_dim=cpe_dim)
        self.model.to(self.device)
        self.value_normalizer: RunningMeanStd | None = (
            RunningMeanStd((), clip=None).to(self.device) if cfg.normalize_value else None
        )
        self._lr = torch.tensor(float(cfg.lr), dtype=torch.float32, device=self.device)
        distributed.broadcast_module(self.model)
        self._params = list(self.model.parameters())
        self.optimizer = _make_adam(self._params, self._lr)
        self.sample_generator = torch.Generator(device=self.device)
        self.sample_generator.manual_seed(int(cfg.seed) * 2 + 1)
        self.minibatch_generator = torch.Generator(device=self.device)
        self.minibatch_generator.manual_seed(int(cfg.seed) * 2 + 2)
        self.iteration = 0

    @classmethod
    def from_env(cls, cfg: PPOConfig, env: Any) -> PPO:
        """Build from an env following the contract (num_envs, device, image_size, state_dim, action_dim)."""
        return cls(
            cfg,
            num_envs=env.num_envs,
            action_dim=env.action_dim,
            image_size=getattr(env, "image_size", None),
            state_dim=getattr(env, "state_dim", None),
            device=env.device,
        )

    # ---------------------------------------------------------------- storage
    def obs_spec(self) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
        """Observation entries the networks read: key -> (shape, dtype)."""
        m = self.model
        spec: dict[str, tuple[tuple[int, ...], torch.dtype]] = {}
        for k in m.obs_keys:
            if k == "rgb":
                assert m.image_size is not None
                spec[k] = ((3 * self.cfg.frame_stack, m.image_size, m.image_size), torch.uint8)
            elif k == "cpe":
                spec[k] = ((m.cpe_dim,), torch.float32)
            else:
                assert m.state_dim is not None
                spec[k] = ((int(m.state_dim),), torch.float32)
        return spec

    def make_storage(self, obs_spec: ObsSpec | None = None) -> RolloutStorage:
        """A :class:`RolloutStorage` of ``cfg.horizon`` x ``num_envs`` on the device."""
        return RolloutStorage(
            self.cfg.horizon, self.num_envs, obs_spec or self.obs_spec(), self.action_dim, self.device
        )

    # ---------------------------------------------------------------- acting
    @property
    def lr(self) -> float:
        """Current learning rate (reads the device tensor: a host sync)."""
        return float(self._lr.item())

    def set_lr(self, lr: float) -> None:
        """Set the learning rate of the next optimiser steps (a device-tensor write, no host sync)."""
        self._lr.fill_(lr)

    def _denormalize_value(self, v: torch.Tensor) -> torch.Tensor:
        return self.value_normalizer.denormalize(v) if self.value_normalizer is not None else v

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor]) -> ActOutput:
        """Sample actions for a batch of raw observations (see the module docstring)."""
        mu, v = self.model(self.model.normalize_obs(obs))
        log_std = self.model.log_std
        sigma = log_std.exp().expand_as(mu)
        noise = torch.randn(mu.shape, generator=self.sample_generator, device=mu.device, dtype=mu.dtype)
        actions = mu + sigma * noise
        return ActOutput(actions, gaussian_log_prob(actions, mu, log_std), self._denormalize_value(v), mu, sigma)

    @torch.no_grad()
    def act_deterministic(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """``clamp(mu, -1, 1)`` (N, A) for evaluation."""
        return self.model.actor_mean(self.model.normalize_obs(obs)).clamp(-1.0, 1.0)

    @torch.no_grad()
    def value(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """De-normalised V(o) (N,)."""
        return self._denormalize_value(self.model.critic_value(self.model.normalize_obs(obs)))

    # ---------------------------------------------------------------- update
    def _minibatch_step(self, mb: Minibatch) -> torch.Tensor:
        cfg = self.cfg
        obs = mb.obs
        if cfg.augment_shift > 0 and "rgb" in obs:
            obs = dict(obs, rgb=random_shift(obs["rgb"], cfg.augment_shift, self.minibatch_generator))
        mu, v = self.model(self.model.normalize_obs(obs))
        log_std = self.model.log_std
        ratio = torch.exp(gaussian_log_prob(mb.actions, mu, log_std) - mb.log_probs)
        adv = mb.advantages
        if cfg.normalize_advantage:
            adv_mean, adv_std = distributed.global_mean_std(adv, mb.weights)
            adv = (adv - adv_mean) / (adv_std + 1e-8)
        a_loss = surrogate_loss(ratio, adv, cfg.clip, mb.weights)
        old_v, ret = mb.values, mb.returns
        if self.value_normalizer is not None:
            old_v = self.value_normalizer.normalize(old_v)
            ret = self.value_normalizer.normalize(ret)
        c_loss = value_loss(v, old_v, ret, cfg.clip, cfg.clip_value, mb.weights)
        entropy = gaussian_entropy(log_std)
        b_loss = bounds_loss(mu, cfg.soft_bound)
        loss = a_loss + cfg.value_coef * c_loss - cfg.entropy_coef * entropy + cfg.bounds_loss_coef * b_loss

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        distributed.average_gradients(self._params)
        max_norm = cfg.max_grad_norm if cfg.max_grad_norm > 0 else float("inf")
        grad_norm = nn.utils.clip_grad_norm_(self._params, max_norm)
        self.optimizer.step()

        with torch.no_grad():
            sigma = log_std.detach().exp().expand_as(mu)
            kl = distributed.all_reduce_mean_(gaussian_kl(mb.mu, mb.sigma, mu.detach(), sigma).mean())
            clip_frac = ((ratio.detach() - 1.0).abs() > cfg.clip).float().mean()
            if cfg.lr_schedule == "adaptive":
                self._lr.copy_(adaptive_lr(self._lr, kl, cfg.kl_threshold, cfg.lr_factor, cfg.lr_min, cfg.lr_max))
            return torch.stack(
                [
                    a_loss.detach(),
                    c_loss.detach(),
                    entropy.detach(),
                    kl,
                    clip_frac,
                    b_loss.detach(),
                    grad_norm.to(kl.dtype),
                    ratio.detach().mean(),
                ]
            )

    def update(self, storage: RolloutStorage) -> dict[str, float]:
        """Run ``mini_epochs`` x ``num_minibatches`` PPO steps on a full storage (returns
        computed) and return the averaged metrics as floats (the only host sync)."""
        metrics = self.update_no_sync(storage)
        values = torch.stack(list(metrics.values())).tolist()
        return dict(zip(metrics.keys(), values, strict=True))

    def update_no_sync(self, storage: RolloutStorage) -> dict[str, torch.Tensor]:
        """:meth:`update` without reading back: metrics as 0-d float32 device tensors."""
        cfg = self.cfg
        if self.value_normalizer is not None:
            self.value_normalizer.update(storage.returns)
        records = []
        for _ in range(cfg.mini_epochs):
            for mb in storage.minibatches(cfg.num_minibatches, self.minibatch_generator):
                records.append(self._minibatch_step(mb))
        if self.model.normalizers:
            self.model.update_normalizers({k: storage.flat(storage.obs[k]) for k in self.model.normalizers})
        self.iteration += 1
        with torch.no_grad():
            vn = self.value_normalizer
            extra = torch.stack(
                [
                    self._lr.to(torch.float32),
                    explained_variance(storage.values, storage.returns).to(torch.float32),
                    vn.mean.to(torch.float32) if vn is not None else torch.zeros((), device=self.device),
                    vn.std.to(torch.float32) if vn is not None else torch.ones((), device=self.device),
                    self.model.log_std.detach().mean().to(torch.float32),
                ]
            )
            values = torch.cat([torch.stack(records).mean(0).to(torch.float32), extra])
        names = METRIC_NAMES + ("lr", "explained_variance", "value_mean", "value_std", "log_std")
        return dict(zip(names, values.unbind(0), strict=True))

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed for an exact resume of the learner (not the env).

        Like ``nn.Module.state_dict`` the tensors alias the live state: ``torch.save`` it
        (or deep-copy it) before training goes on."""
        return {
            "model": self.model.state_dict(),
            "value_normalizer": self.value_normalizer.state_dict() if self.value_normalizer is not None else None,
            "optimizer": self.optimizer.state_dict(),
            "lr": self._lr.detach().clone(),
            "sample_generator": self.sample_generator.get_state(),
            "minibatch_generator": self.minibatch_generator.get_state(),
            "iteration": self.iteration,
            "config": self.cfg.to_dict(),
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
        self.iteration = int(state["iteration"])
