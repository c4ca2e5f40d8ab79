"""PPO: loss formulas vs float64 references, config, determinism/resume, rollout
collection and a small learning test on a toy point-reaching env."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import time
from collections.abc import Iterator

import numpy as np
import pytest
import torch

from monopick.rl.config import (
    ConfigError,
    PPOConfig,
    add_config_arguments,
    apply_overrides,
    config_from_args,
    config_to_argv,
    field_help,
)
from monopick.rl.ppo import (
    METRIC_NAMES,
    PPO,
    adaptive_lr,
    bounds_loss,
    explained_variance,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
    surrogate_loss,
    value_loss,
)
from monopick.rl.runner import EpisodeStats, Runner, collect_rollout


def t32(a: np.ndarray) -> torch.Tensor:
    return torch.tensor(a, dtype=torch.float32)


def as64(x: torch.Tensor) -> np.ndarray:
    return x.detach().double().numpy()


# ------------------------------------------------------------ loss formulas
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


# -------------------------------------------------------------------- config
def test_every_field_has_help() -> None:
    helps = field_help()
    missing = [name for name, text in helps.items() if not text]
    assert not missing, f"fields without docstring: {missing}"
    assert "discount" in helps["gamma"]


def test_config_defaults() -> None:
    c = PPOConfig()
    assert (c.gamma, c.gae_lambda, c.lr, c.kl_threshold, c.clip) == (0.99, 0.95, 5e-4, 0.008, 0.2)
    assert (c.entropy_coef, c.value_coef, c.max_grad_norm, c.horizon, c.mini_epochs) == (0.0, 4.0, 1.0, 32, 5)
    assert c.clip_value and c.normalize_input and c.normalize_value and c.normalize_advantage
    assert (c.bounds_loss_coef, c.init_log_std, c.obs_mode, c.network) == (1e-4, 0.0, "pixels", "paper")


def test_unknown_override_raises() -> None:
    with pytest.raises(ConfigError, match="learning_rate"):
        apply_overrides(PPOConfig(), {"learning_rate": 1e-3})
    with pytest.raises(ValueError, match="valid fields"):
        apply_overrides(PPOConfig(), ["lr=1e-3", "nope=1"])


def test_overrides_parse_strings_and_validate() -> None:
    c = apply_overrides(PPOConfig(), {"lr": "1e-3", "clip_value": "false", "horizon": "16", "obs_mode": "state"})
    assert c.lr == 1e-3 and c.clip_value is False and c.horizon == 16 and c.obs_mode == "state"
    c2 = apply_overrides(c, ["gamma=0.9", "network=fast"])
    assert c2.gamma == 0.9 and c2.network == "fast" and c2.lr == 1e-3
    with pytest.raises(ConfigError, match="obs_mode"):
        apply_overrides(PPOConfig(), {"obs_mode": "depth"})
    with pytest.raises(ConfigError, match="horizon"):
        apply_overrides(PPOConfig(), {"horizon": "abc"})
    with pytest.raises(ConfigError, match="gamma"):
        PPOConfig(gamma=1.5)


def test_num_minibatches_must_divide_batch() -> None:
    cfg = PPOConfig(horizon=32, num_minibatches=3)
    with pytest.raises(ValueError, match=r"num_minibatches=3 .* 32\*5 = 160"):
        cfg.minibatch_size(5)
    with pytest.raises(ValueError, match="num_minibatches=3"):
        PPO(dataclasses.replace(cfg, obs_mode="state"), num_envs=5, state_dim=4)
    assert PPOConfig(horizon=32, num_minibatches=4).minibatch_size(6) == 48


def test_argparse_round_trip(rng) -> None:
    cfg = PPOConfig(
        seed=int(rng.integers(1000)),
        obs_mode="state",
        network="fast",
        clip_value=False,
        lr=float(rng.uniform(1e-5, 1e-3)),
        gamma=float(rng.uniform(0.9, 0.999)),
        horizon=int(rng.integers(1, 64)),
        normalize_value=False,
        init_log_std=-0.7,
    )
    parser = add_config_arguments(argparse.ArgumentParser())
    assert config_from_args(parser.parse_args(config_to_argv(cfg))) == cfg
    assert config_from_args(parser.parse_args([])) == PPOConfig()
    args = parser.parse_args(["--lr", "0.001", "--no-normalize-input", "--obs-mode", "state"])
    got = config_from_args(args)
    assert got.lr == 0.001 and got.normalize_input is False and got.obs_mode == "state"
    text = parser.format_help()
    assert "lambda of generalised advantage estimation" in text and "--no-clip-value" in text
    with pytest.raises(SystemExit):
        parser.parse_args(["--obs-mode", "depth"])
    # prefix
    p2 = add_config_arguments(argparse.ArgumentParser(), prefix="ppo-")
    assert config_from_args(p2.parse_args(["--ppo-lr", "0.002"]), prefix="ppo-").lr == 0.002


# ------------------------------------------------------------- the toy env
class PointReachEnv:
    """N points in [-1, 1]^3 move by 0.1 * action[:, :3] towards a goal; reward = -distance.

    terminated (success) when the distance is < 0.1, truncated after ``max_steps``;
    finished envs reset inside ``step``. Observations live in buffers that every step
    overwrites in place (as a GPU simulator may do); rgb encodes goal - position.
    Written without host syncs, so it runs on CUDA under ``set_sync_debug_mode``."""

    action_dim = 7

    def __init__(
        self,
        num_envs: int,
        max_steps: int = 20,
        image_size: int = 32,
        seed: int = 0,
        record: bool = False,
        device: str | torch.device = "cpu",
    ) -> None:
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.image_size = image_size
        self.state_dim = 6
        self.max_steps = max_steps
        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(seed)
        z = {"device": self.device}
        self.pos = torch.zeros(num_envs, 3, **z)
        self.goal = torch.zeros(num_envs, 3, **z)
        self.t = torch.zeros(num_envs, dtype=torch.long, **z)
        self.buf = {
            "rgb": torch.zeros(num_envs, 3, image_size, image_size, dtype=torch.uint8, **z),
            "cpe": torch.zeros(num_envs, 3, **z),
            "state": torch.zeros(num_envs, 6, **z),
        }
        self.record = record
        self.history: list[dict[str, torch.Tensor]] = []
        self.raw: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []

    def _sample(self, mask: torch.Tensor) -> None:
        shape = (self.num_envs, 3)
        new_pos = torch.rand(shape, generator=self.gen, device=self.device) * 2 - 1
        new_goal = torch.rand(shape, generator=self.gen, device=self.device) * 2 - 1
        self.pos = torch.where(mask[:, None], new_pos, self.pos)
        self.goal = torch.where(mask[:, None], new_goal, self.goal)
        self.t.masked_fill_(mask, 0)

    def _obs(self) -> dict[str, torch.Tensor]:
        self.buf["cpe"].copy_(self.pos)
        self.buf["state"].copy_(torch.cat([self.pos, self.goal - self.pos], dim=1))
        pix = ((self.goal - self.pos + 2) * 63).to(torch.uint8)[:, :, None, None]
        self.buf["rgb"].copy_(pix.expand_as(self.buf["rgb"]))
        if self.record:
            self.history.append({k: v.clone() for k, v in self.buf.items()})
        return self.buf

    def reset(self) -> dict[str, torch.Tensor]:
        self._sample(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self._obs()

    def step(self, actions: torch.Tensor):  # noqa: ANN201
        assert actions.shape == (self.num_envs, 7)
        self.pos = (self.pos + 0.1 * actions[:, :3]).clamp(-1, 1)
        self.t += 1
        dist = (self.goal - self.pos).norm(dim=1)
        reward = -dist
        terminated = dist < 0.1
        truncated = (self.t >= self.max_steps) & ~terminated
        if self.record:
            self.raw.append((reward.clone(), terminated.clone(), truncated.clone()))
            assert actions.abs().max() <= 1.0
        self._sample(terminated | truncated)
        return self._obs(), reward, terminated, truncated, {}


def _fill(ppo: PPO, env: PointReachEnv, storage=None):  # noqa: ANN001, ANN202
    storage = storage or ppo.make_storage()
    obs = env.reset()
    collect_rollout(env, ppo, storage, obs)
    return storage


# ------------------------------------------------------------- PPO behaviour
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@contextlib.contextmanager
def deterministic_cuda() -> Iterator[None]:
    """cuDNN picks non-deterministic conv kernels unless told otherwise."""
    old = torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark
    torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = True, False
    try:
        yield
    finally:
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = old


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("obs_mode", ["pixels", "state"])
def test_collect_rollout_follows_contract(obs_mode: str, device: str) -> None:
    cfg = PPOConfig(obs_mode=obs_mode, horizon=12, num_minibatches=2, mini_epochs=1, seed=5)  # type: ignore[arg-type]
    env = PointReachEnv(4, max_steps=5, seed=1, record=True, device=device)
    ppo = PPO.from_env(cfg, env)
    storage = ppo.make_storage()
    assert all(x.device.type == device for x in [storage.actions, *storage.obs.values()])
    stats = EpisodeStats(env.num_envs, device)
    obs = env.reset()
    next_obs = collect_rollout(env, ppo, storage, obs, stats)
    assert storage.full
    assert set(storage.obs) == set(ppo.model.obs_keys)
    for t in range(cfg.horizon):  # storage holds the pre-step obs despite the in-place env buffers
        for k in storage.obs:
            assert torch.equal(storage.obs[k][t], env.history[t][k]), (t, k)
    assert next_obs["state"].data_ptr() == env.buf["state"].data_ptr()
    raw_r = torch.stack([r for r, _, _ in env.raw])
    term = torch.stack([x for _, x, _ in env.raw])
    trunc = torch.stack([x for _, _, x in env.raw])
    assert trunc.any()
    expected = raw_r + cfg.gamma * storage.values * (trunc & ~term).float()
    torch.testing.assert_close(storage.rewards, expected)
    assert torch.equal(storage.dones, term | trunc)
    # log-probs refer to the raw (unclipped) actions
    lp = gaussian_log_prob(storage.actions, storage.mu, storage.sigma.log())
    torch.testing.assert_close(storage.log_probs, lp)
    assert (storage.actions.abs() > 1).any()  # unclipped samples are stored, env got clamped ones
    # values and last values are consistent with ppo.value
    torch.testing.assert_close(storage.values[0], ppo.value(env.history[0]), rtol=1e-4, atol=1e-5)
    s = stats.pop()
    assert s["episodes"] == int((term | trunc).sum())
    assert s["reward_mean"] == pytest.approx(raw_r.mean().item(), rel=1e-5)


@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_first_minibatch_sees_the_collection_policy(obs_mode: str, rng) -> None:
    """With one minibatch and one epoch, the update starts from ratio 1 and KL 0 and the
    actor loss is 0. The critic's prediction is the stored value in the *old* normaliser
    space; returns and the clip anchor (stored values) use the stats updated with the
    rollout's returns (rl_games order), so the critic loss must match that reference."""
    cfg = PPOConfig(
        obs_mode=obs_mode,
        horizon=8,
        num_minibatches=1,
        mini_epochs=1,  # type: ignore[arg-type]
        seed=int(rng.integers(1000)),
    )
    env = PointReachEnv(6, max_steps=5)
    ppo = PPO.from_env(cfg, env)
    # give the input normaliser non-trivial statistics first
    ppo.update(_fill(ppo, env))
    storage = _fill(ppo, env)
    vn = ppo.value_normalizer
    assert vn is not None
    count = vn.count.item()
    mean_old, var_old = vn.mean.item(), vn.var.item()
    ret = storage.returns.double().flatten().numpy()
    tot = count + ret.size
    delta = ret.mean() - mean_old
    mean_new = mean_old + delta * ret.size / tot
    var_new = (var_old * count + ret.var() * ret.size + delta**2 * count * ret.size / tot) / tot
    std_new = np.sqrt(var_new + vn.epsilon)
    values = storage.values.double().flatten().numpy()
    v_pred = (values - mean_old) / np.sqrt(var_old + vn.epsilon)
    anchor = (values - mean_new) / std_new
    r_n = (ret - mean_new) / std_new
    clipped = anchor + np.clip(v_pred - anchor, -cfg.clip, cfg.clip)
    ref_critic = 0.5 * np.mean(np.maximum((v_pred - r_n) ** 2, (clipped - r_n) ** 2))
    m = ppo.update(storage)
    assert m["ratio_mean"] == pytest.approx(1.0, abs=1e-5)
    assert m["kl"] == pytest.approx(0.0, abs=2e-5)
    assert m["clip_fraction"] == 0.0
    assert m["actor_loss"] == pytest.approx(0.0, abs=1e-5)
    assert m["critic_loss"] == pytest.approx(ref_critic, rel=1e-4)
    assert set(METRIC_NAMES) <= set(m) and "explained_variance" in m and "lr" in m


def _params(ppo: PPO) -> list[torch.Tensor]:
    return [p.detach().clone() for p in ppo.model.parameters()]


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_update_is_deterministic_given_seed(obs_mode: str, device: str) -> None:
    cfg = PPOConfig(obs_mode=obs_mode, horizon=8, num_minibatches=2, mini_epochs=2, seed=11)  # type: ignore[arg-type]
    env = PointReachEnv(4, max_steps=6, seed=3, device=device)
    a, b = PPO.from_env(cfg, env), PPO.from_env(cfg, env)
    storage = _fill(a, env)
    with deterministic_cuda():
        ma, mb = a.update(storage), b.update(storage)
    assert ma == mb
    for pa, pb in zip(_params(a), _params(b), strict=True):
        assert torch.equal(pa, pb)
    other = PPO.from_env(dataclasses.replace(cfg, seed=12), env)
    with deterministic_cuda():
        other.update(storage)
    assert any(not torch.equal(x, y) for x, y in zip(_params(a), _params(other), strict=True))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_resume_from_state_dict_is_exact(obs_mode: str, device: str) -> None:
    cfg = PPOConfig(obs_mode=obs_mode, horizon=8, num_minibatches=2, mini_epochs=2, seed=4)  # type: ignore[arg-type]
    env = PointReachEnv(4, max_steps=6, seed=3, device=device)
    a = PPO.from_env(cfg, env)
    with deterministic_cuda():
        s1 = _fill(a, env)
        a.update(s1)
        s2 = _fill(a, env)
        checkpoint = _roundtrip(a.state_dict())  # serialise now: state_dict tensors alias live state
        obs = {k: v.clone() for k, v in env.reset().items()}
        ma = a.update(s2)
        act_a = a.act(obs)

        b = PPO.from_env(dataclasses.replace(cfg, seed=99), env)  # different seed: all state from the checkpoint
        b.load_state_dict(torch.load(checkpoint, weights_only=False))
        assert b.iteration == 1
        mb = b.update(s2)
    assert ma == mb
    for pa, pb in zip(_params(a), _params(b), strict=True):
        assert torch.equal(pa, pb)
    act_b = b.act(obs)
    assert torch.equal(act_a.actions, act_b.actions)
    assert b.lr == a.lr and b.optimizer.param_groups[0]["lr"] is b._lr


def _roundtrip(obj: object):  # noqa: ANN202
    import io

    buf = io.BytesIO()
    torch.save(obj, buf)
    buf.seek(0)
    return buf


def test_update_changes_parameters_and_reports_metrics() -> None:
    cfg = PPOConfig(obs_mode="pixels", horizon=8, num_minibatches=2, mini_epochs=2, network="fast")
    env = PointReachEnv(4)
    ppo = PPO.from_env(cfg, env)
    before = _params(ppo)
    m = ppo.update(_fill(ppo, env))
    assert all(np.isfinite(v) for k, v in m.items() if k != "explained_variance")
    assert any(not torch.equal(x, y) for x, y in zip(before, _params(ppo), strict=True))
    assert cfg.lr_min <= m["lr"] <= cfg.lr_max
    assert ppo.model.normalizers["cpe"].count.item() == 8 * 4


def test_fixed_lr_schedule_keeps_lr() -> None:
    cfg = PPOConfig(obs_mode="state", horizon=8, num_minibatches=2, mini_epochs=3, lr_schedule="fixed", lr=3e-4)
    env = PointReachEnv(4)
    ppo = PPO.from_env(cfg, env)
    m = ppo.update(_fill(ppo, env))
    assert m["lr"] == pytest.approx(3e-4)


def test_learning_point_reach() -> None:
    """State-mode PPO on the toy env: the mean per-step reward (-distance) must improve
    by at least 0.15 over 40 iterations (64 envs x 16 steps each), seed fixed."""
    cfg = PPOConfig(obs_mode="state", horizon=16, num_minibatches=4, mini_epochs=5, seed=0, lr=1e-3)
    env = PointReachEnv(64, max_steps=20, seed=0)
    ppo = PPO.from_env(cfg, env)
    runner = Runner(env, ppo)
    t0 = time.perf_counter()
    rewards = []
    for _ in range(40):
        m = runner.train_iteration()
        rewards.append(m["episode/reward_mean"])
    elapsed = time.perf_counter() - t0
    start, end = np.mean(rewards[:3]), np.mean(rewards[-3:])
    print(f"reward {start:.3f} -> {end:.3f} in {elapsed:.1f} s; last metrics {m}")
    assert end - start > 0.15, rewards
    assert elapsed < 30.0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("obs_mode", ["pixels", "state"])
def test_no_host_sync_in_rollout_and_update(obs_mode: str) -> None:
    """collect_rollout and update_no_sync never wait for the GPU (sync debug mode 'error')."""
    cfg = PPOConfig(obs_mode=obs_mode, horizon=8, num_minibatches=2, mini_epochs=2)  # type: ignore[arg-type]
    env = PointReachEnv(16, max_steps=5, device="cuda")
    ppo = PPO.from_env(cfg, env)
    storage = ppo.make_storage()
    stats = EpisodeStats(env.num_envs, "cuda")
    obs = env.reset()
    ppo.update(_fill(ppo, env))  # warm up (lazy CUDA init may sync)
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        obs = collect_rollout(env, ppo, storage, obs, stats)
        metrics = ppo.update_no_sync(storage)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert all(v.device.type == "cuda" and v.dim() == 0 for v in metrics.values())
    assert np.isfinite(metrics["actor_loss"].item())


def test_random_shift_crops_a_replicate_padded_image_per_sample(rng):
    from monopick.rl.ppo import random_shift

    images = torch.from_numpy(rng.integers(0, 256, (6, 3, 9, 11), dtype=np.uint8))
    generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
    assert random_shift(images, 0, generator) is images
    state = generator.get_state()
    shifted = random_shift(images, 2, generator)
    generator.set_state(state)
    offsets = torch.randint(0, 5, (2, 6), generator=generator)
    padded = torch.nn.functional.pad(images.float(), (2, 2, 2, 2), mode="replicate")
    assert shifted.dtype == torch.uint8 and shifted.shape == images.shape
    for b in range(6):
        dy, dx = int(offsets[0, b]), int(offsets[1, b])
        assert torch.equal(shifted[b], padded[b, :, dy : dy + 9, dx : dx + 11].to(torch.uint8)), b
    assert not torch.equal(shifted, images)  # 25 offsets per image: identity for all 6 would be a bug


# ------------------------------------------------------------ expert starts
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
    from monopick.rl.distributed import global_mean_std

    mean, std = global_mean_std(t32(adv), w)
    assert float(mean) == pytest.approx(adv[keep].mean(), abs=1e-6)
    assert float(std) == pytest.approx(adv[keep].std(ddof=1), rel=1e-5)


def test_update_ignores_the_transitions_of_weight_zero() -> None:
    """Garbage in the expert-driven transitions (weight 0) must not change the update at all."""
    cfg = PPOConfig(obs_mode="state", horizon=8, num_minibatches=2, mini_epochs=2, seed=3)
    env = PointReachEnv(4, max_steps=6, seed=2)
    storage = _fill(PPO.from_env(cfg, env), env)
    gen = torch.Generator().manual_seed(0)
    skipped = torch.rand(storage.weights.shape, generator=gen) < 0.4
    storage.weights.copy_((~skipped).float())
    results = []
    for garbage in (0.0, 1.0e3):
        s = _roundtrip_storage(storage)
        for x in (s.actions, s.log_probs, s.advantages, s.returns, s.values):
            x[skipped] += garbage
        ppo = PPO.from_env(cfg, env)
        ppo.value_normalizer = None  # its running stats read every return, by design
        ppo.update(s)
        results.append(_params(ppo))
    for a, b in zip(*results, strict=True):
        assert torch.equal(a, b)


def _roundtrip_storage(storage):  # noqa: ANN001, ANN202
    import copy

    return copy.deepcopy(storage)


class _ConstantExpert:
    def __init__(self, value: float) -> None:
        self.value = value
        self.calls = 0

    def __call__(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        self.calls += 1
        return torch.full((obs["state"].shape[0], 7), self.value)


def test_expert_starts_draw_share_and_lengths_and_count_down() -> None:
    from monopick.rl.starts import ExpertStarts

    n = 20000
    starts = ExpertStarts(_ConstantExpert(0.5), n, share=0.3, max_steps=5, seed=1, device="cpu")
    starts.begin(torch.ones(n, dtype=torch.bool))
    assert abs(starts.aided.float().mean().item() - 0.3) < 0.02
    assert torch.equal(starts.aided, starts.steps_left > 0)
    lengths = starts.steps_left[starts.aided]
    assert lengths.min() == 1 and lengths.max() == 5
    assert torch.bincount(lengths, minlength=6)[1:].float().div(len(lengths)).sub(0.2).abs().max() < 0.02

    policy = torch.full((n, 7), -0.25)
    actions, weights = starts.choose({"state": torch.zeros(n, 3)}, policy)
    driving = starts.steps_left > 0
    assert torch.all(actions[driving] == 0.5) and torch.all(actions[~driving] == -0.25)
    assert torch.equal(weights, (~driving).float())

    before, aided = starts.steps_left.clone(), starts.aided.clone()
    done = torch.zeros(n, dtype=torch.bool)
    done[:100] = True
    state = _roundtrip(starts.state_dict())
    starts.advance(done)
    assert torch.equal(starts.steps_left[100:], (before[100:] - 1).clamp_min(0))
    assert torch.equal(starts.aided[100:], aided[100:])
    again = ExpertStarts(_ConstantExpert(0.5), n, share=0.3, max_steps=5, seed=7, device="cpu")
    again.load_state_dict(torch.load(state, weights_only=False))
    again.advance(done)  # the same draws from the checkpoint, whatever the seed
    assert torch.equal(again.steps_left, starts.steps_left) and torch.equal(again.aided, starts.aided)


def test_runner_with_expert_starts_drives_weights_and_counts_only_unaided_episodes() -> None:
    cfg = PPOConfig(obs_mode="state", horizon=10, num_minibatches=2, mini_epochs=1, seed=2, expert_starts=0.5,
                    expert_start_steps=4)  # fmt: skip
    env = PointReachEnv(16, max_steps=6, seed=1, record=True)
    with pytest.raises(ConfigError, match="needs an expert"):
        Runner(env, PPO.from_env(cfg, env))
    expert = _ConstantExpert(0.75)
    runner = Runner(env, PPO.from_env(cfg, env), expert)
    runner.reset()
    assert runner.starts is not None
    drove = [runner.starts.steps_left > 0]
    original_step = env.step

    def step(actions):  # noqa: ANN001, ANN202
        sent = actions.clone()
        assert torch.all(sent[drove[-1]] == 0.75)
        out = original_step(actions)
        # advance() has not run yet: the expert drives the next step where it had > 1 step left, unless the
        # episode ended (then a fresh draw decides)
        drove.append((runner.starts.steps_left > 1) & ~(out[2] | out[3]))
        return out

    env.step = step
    runner.obs = collect_rollout(env, runner.ppo, runner.storage, runner.obs, runner.stats, runner.starts)
    weights = runner.storage.weights
    assert 0 < weights.mean() < 1 and expert.calls == cfg.horizon
    assert torch.equal(weights[0], (~drove[0]).float())

    stats = EpisodeStats(2)
    done = torch.tensor([True, True])
    stats.update(torch.tensor([1.0, 5.0]), done, torch.tensor([False, False]), None, torch.tensor([True, False]))
    out = stats.pop()
    assert out["episodes"] == 1 and out["episode_return"] == 1.0 and out["reward_mean"] == 1.0


def test_expert_starts_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="expert_starts"):
        PPOConfig(expert_starts=1.0)
    with pytest.raises(ConfigError, match="DAgger"):
        PPOConfig(expert_starts=0.5, teacher="expert")
    with pytest.raises(ConfigError, match="expert_start_steps"):
        PPOConfig(expert_start_steps=0)
