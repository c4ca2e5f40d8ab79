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
sync (:class:`monopick.rl.learner.Learner`); metrics are kept as tensors and read back once at the end of
:meth:`PPO.update`.

Normalisers: the value normaliser is updated with the rollout's returns at the start of
the update; the input normaliser is frozen during collection and the update (so the
first ratio is exactly 1) and updated with the rollout's observations at the end.
"""

from __future__ import annotations

import torch
from torch import nn

from . import distributed
from .augment import augment_images
from .learner import Learner
from .losses import (
    adaptive_lr,
    bounds_loss,
    explained_variance,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
    surrogate_loss,
    value_loss,
)
from .storage import Minibatch, RolloutStorage

__all__ = ["PPO", "METRIC_NAMES"]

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


class PPO:
    """The PPO update of a :class:`Learner` (module doc); ``learner.cfg`` gives the settings.

    Args:
        learner: the networks, optimiser, normalisers and generators it updates.
        num_envs: N (validates ``num_minibatches`` against ``horizon * N``).
    """

    def __init__(self, learner: Learner, num_envs: int) -> None:
        self.learner = learner
        self.cfg = learner.cfg
        self.num_envs = int(num_envs)
        self.minibatch_size = self.cfg.minibatch_size(self.num_envs)

    def make_storage(self) -> RolloutStorage:
        """A :class:`RolloutStorage` of ``horizon`` x ``num_envs`` on the learner's device."""
        learner = self.learner
        return RolloutStorage(
            self.cfg.update.horizon, self.num_envs, learner.obs_spec(), learner.action_dim, learner.device
        )

    def _minibatch_step(self, mb: Minibatch) -> torch.Tensor:
        learner, model = self.learner, self.learner.model
        cfg, update = self.cfg.ppo, self.cfg.update
        obs = mb.obs
        if "rgb" in obs:
            rgb = augment_images(obs["rgb"], update.augmentation, learner.minibatch_generator, model.image_size)
            obs = dict(obs, rgb=rgb)
        mu, v = model(model.normalize_obs(obs))
        log_std = model.action_log_std()
        ratio = torch.exp(gaussian_log_prob(mb.actions, mu, log_std) - mb.log_probs)
        adv = mb.advantages
        if cfg.normalize_advantage:
            adv_mean, adv_std = distributed.global_mean_std(adv, mb.weights)
            adv = (adv - adv_mean) / (adv_std + 1e-8)
        a_loss = surrogate_loss(ratio, adv, cfg.clip, mb.weights)
        old_v, ret = mb.values, mb.returns
        if learner.value_normalizer is not None:
            old_v = learner.value_normalizer.normalize(old_v)
            ret = learner.value_normalizer.normalize(ret)
        c_loss = value_loss(v, old_v, ret, cfg.clip, cfg.clip_value, mb.weights)
        entropy = gaussian_entropy(log_std)
        b_loss = bounds_loss(mu, cfg.soft_bound)
        loss = a_loss + cfg.value_coef * c_loss - cfg.entropy_coef * entropy + cfg.bounds_loss_coef * b_loss

        learner.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        distributed.average_gradients(learner.params)
        max_norm = update.max_grad_norm if update.max_grad_norm > 0 else float("inf")
        grad_norm = nn.utils.clip_grad_norm_(learner.params, max_norm)
        learner.optimizer.step()

        with torch.no_grad():
            sigma = log_std.detach().exp().expand_as(mu)
            kl = distributed.all_reduce_mean_(gaussian_kl(mb.mu, mb.sigma, mu.detach(), sigma).mean())
            clip_frac = ((ratio.detach() - 1.0).abs() > cfg.clip).float().mean()
            if cfg.lr_schedule == "adaptive":
                lr = learner.lr_tensor
                lr.copy_(adaptive_lr(lr, kl, cfg.kl_threshold, cfg.lr_factor, cfg.lr_min, cfg.lr_max))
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
        learner, update = self.learner, self.cfg.update
        if learner.value_normalizer is not None:
            learner.value_normalizer.update(storage.returns)
        records = []
        for _ in range(update.mini_epochs):
            for mb in storage.minibatches(update.num_minibatches, learner.minibatch_generator):
                records.append(self._minibatch_step(mb))
        model = learner.model
        if model.normalizers:
            model.update_normalizers({k: storage.flat(storage.obs[k]) for k in model.normalizers})
        learner.updates += 1
        with torch.no_grad():
            vn = learner.value_normalizer
            zero = torch.zeros((), device=learner.device)
            extra = torch.stack(
                [
                    learner.lr_tensor.to(torch.float32),
                    explained_variance(storage.values, storage.returns).to(torch.float32),
                    vn.mean.to(torch.float32) if vn is not None else zero,
                    vn.std.to(torch.float32) if vn is not None else zero + 1.0,
                    model.action_log_std().detach().mean().to(torch.float32),
                ]
            )
            values = torch.cat([torch.stack(records).mean(0).to(torch.float32), extra])
        names = METRIC_NAMES + ("lr", "explained_variance", "value_mean", "value_std", "log_std")
        return dict(zip(names, values.unbind(0), strict=True))
