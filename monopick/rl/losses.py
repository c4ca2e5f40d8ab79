"""The formulas of PPO's losses and learning-rate schedule, on torch tensors (see :mod:`monopick.rl.ppo`).

Shapes: B transitions, A action dimensions. ``weights`` (B,) in {0, 1} keep only the transitions of weight 1 (the
policy's own steps; expert starts carry weight 0).
"""

from __future__ import annotations

import math

import torch

__all__ = [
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


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
    """``1 - Var(returns - values) / Var(returns)`` (population variances); NaN if Var(returns) == 0."""
    var_ret = returns.var(unbiased=False)
    ev = 1.0 - (returns - values).var(unbiased=False) / var_ret
    return torch.where(var_ret > 0, ev, torch.full_like(ev, float("nan")))
