"""PPO's loss formulas and the image shift against float64 numpy references."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from monopick.rl.distributed import global_mean_std
from monopick.rl.losses import (
    adaptive_lr,
    bounds_loss,
    explained_variance,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
    surrogate_loss,
    value_loss,
)


def t32(a: np.ndarray) -> torch.Tensor:
    return torch.tensor(a, dtype=torch.float32)


def as64(x: torch.Tensor) -> np.ndarray:
    return x.detach().double().numpy()


def test_surrogate_loss_matches_reference(rng) -> None:
    B, clip = 257, 0.2
    ratio = np.exp(rng.normal(scale=0.3, size=B))
    adv = rng.normal(size=B)
    ref = -np.mean(np.minimum(ratio * adv, np.clip(ratio, 1 - clip, 1 + clip) * adv))
    np.testing.assert_allclose(as64(surrogate_loss(t32(ratio), t32(adv), clip)), ref, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("clip_value", [True, False])
def test_value_loss_matches_reference(clip_value: bool, rng) -> None:
    B, clip = 300, 0.2
    old = rng.normal(size=B)
    values = old + rng.normal(scale=0.4, size=B)
    returns = rng.normal(size=B)
    sq = (values - returns) ** 2
    if clip_value:
        sq = np.maximum(sq, (old + np.clip(values - old, -clip, clip) - returns) ** 2)
    ref = 0.5 * sq.mean()
    got = value_loss(t32(values), t32(old), t32(returns), clip, clip_value)
    np.testing.assert_allclose(as64(got), ref, rtol=1e-5)


def test_bounds_loss_matches_reference(rng) -> None:
    mu = rng.uniform(-3, 3, size=(64, 7))
    excess = np.where(mu > 1.1, mu - 1.1, 0.0) ** 2 + np.where(mu < -1.1, -1.1 - mu, 0.0) ** 2
    ref = excess.sum(-1).mean()
    np.testing.assert_allclose(as64(bounds_loss(t32(mu), 1.1)), ref, rtol=1e-5)
    assert bounds_loss(t32(rng.uniform(-1.09, 1.09, size=(8, 7)))).item() == 0.0


def test_gaussian_formulas_match_reference(rng) -> None:
    B, A = 50, 7
    mu, mu0 = rng.normal(size=(B, A)), rng.normal(size=(B, A))
    log_std = rng.normal(scale=0.5, size=A)
    sigma = np.exp(log_std)
    sigma0 = np.exp(rng.normal(scale=0.5, size=(B, A)))
    act = mu + sigma * rng.normal(size=(B, A))
    ref_lp = np.sum(-0.5 * ((act - mu) / sigma) ** 2 - np.log(sigma * np.sqrt(2 * np.pi)), axis=-1)
    np.testing.assert_allclose(as64(gaussian_log_prob(t32(act), t32(mu), t32(log_std))), ref_lp, rtol=1e-5, atol=1e-5)
    ref_ent = np.sum(0.5 * np.log(2 * np.pi * np.e * sigma**2))
    np.testing.assert_allclose(as64(gaussian_entropy(t32(log_std))), ref_ent, rtol=1e-5, atol=1e-6)
    sig = np.broadcast_to(sigma, (B, A))
    ref_kl = 0.5 * np.sum((sigma0 / sig) ** 2 + ((mu - mu0) / sig) ** 2 - 1.0 + 2.0 * np.log(sig / sigma0), axis=-1)
    got_kl = gaussian_kl(t32(mu0), t32(sigma0), t32(mu), t32(sig.copy()))
    np.testing.assert_allclose(as64(got_kl), ref_kl, rtol=1e-4, atol=1e-5)
    # KL of a distribution with itself is 0
    assert gaussian_kl(t32(mu), t32(sig.copy()), t32(mu), t32(sig.copy())).abs().max() < 1e-5


def test_adaptive_lr() -> None:
    lr = torch.tensor(1e-3)
    thr = 0.008
    assert torch.isclose(adaptive_lr(lr, torch.tensor(0.02), thr, 1.5, 1e-6, 1e-2), torch.tensor(1e-3 / 1.5))
    assert torch.isclose(adaptive_lr(lr, torch.tensor(0.001), thr, 1.5, 1e-6, 1e-2), torch.tensor(1.5e-3))
    assert torch.isclose(adaptive_lr(lr, torch.tensor(0.008), thr, 1.5, 1e-6, 1e-2), lr)
    assert adaptive_lr(torch.tensor(9e-3), torch.tensor(0.0), thr, 1.5, 1e-6, 1e-2).item() == pytest.approx(1e-2)
    assert adaptive_lr(torch.tensor(1.2e-6), torch.tensor(1.0), thr, 1.5, 1e-6, 1e-2).item() == pytest.approx(1e-6)


def test_explained_variance(rng) -> None:
    ret = rng.normal(size=100)
    val = ret + rng.normal(scale=0.5, size=100)
    ref = 1 - np.var(ret - val) / np.var(ret)
    np.testing.assert_allclose(as64(explained_variance(t32(val), t32(ret))), ref, rtol=1e-4)
    assert torch.isnan(explained_variance(torch.zeros(4), torch.ones(4)))


def test_weighted_losses_and_moments_match_reference_over_the_kept_entries(rng) -> None:
    ratio, adv = rng.uniform(0.6, 1.4, 64), rng.normal(size=64)
    v, old_v, ret = rng.normal(size=64), rng.normal(size=64), rng.normal(size=64)
    keep = rng.random(64) < 0.6
    w = t32(keep.astype(np.float64))
    kept = [t32(x[keep]) for x in (ratio, adv, v, old_v, ret)]
    for full, part in (
        (surrogate_loss(t32(ratio), t32(adv), 0.2, w), surrogate_loss(kept[0], kept[1], 0.2)),
        (value_loss(t32(v), t32(old_v), t32(ret), 0.2, True, w), value_loss(*kept[2:], 0.2)),
    ):
        assert float(full) == pytest.approx(float(part), rel=1e-5, abs=1e-6)
    mean, std = global_mean_std(t32(adv), w)
    assert float(mean) == pytest.approx(adv[keep].mean(), abs=1e-6)
    assert float(std) == pytest.approx(adv[keep].std(ddof=1), rel=1e-5)
