"""PPO on a toy point-reaching env: rollout collection, the first update, determinism and resume, a small learning
test, no host sync on a GPU, and expert starts."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import pytest
import torch

from monopick.rl.config import ConfigError, TrainConfig
from monopick.rl.learner import Learner
from monopick.rl.losses import gaussian_log_prob
from monopick.rl.ppo import METRIC_NAMES, PPO
from monopick.rl.runner import EpisodeStats, Runner, collect_rollout
from monopick.sim.buffers import PHASE_FLAGS


def config(**flat) -> TrainConfig:
    return TrainConfig.from_flat(flat)


def t32(a: np.ndarray) -> torch.Tensor:
    return torch.tensor(a, dtype=torch.float32)


def as64(x: torch.Tensor) -> np.ndarray:
    return x.detach().double().numpy()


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


def _fill(learner: Learner, env: PointReachEnv):  # noqa: ANN202
    storage = PPO(learner, env.num_envs).make_storage()
    collect_rollout(env, learner, storage, env.reset())
    return storage


def _update(learner: Learner, storage) -> dict[str, float]:  # noqa: ANN001
    return PPO(learner, storage.num_envs).update(storage)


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
    cfg = config(obs_mode=obs_mode, horizon=12, num_minibatches=2, mini_epochs=1, seed=5)  # type: ignore[arg-type]
    env = PointReachEnv(4, max_steps=5, seed=1, record=True, device=device)
    learner = Learner.from_env(cfg, env)
    storage = PPO(learner, env.num_envs).make_storage()
    assert all(x.device.type == device for x in [storage.actions, *storage.obs.values()])
    stats = EpisodeStats(env.num_envs, device)
    obs = env.reset()
    next_obs = collect_rollout(env, learner, storage, obs, stats)
    assert storage.full
    assert set(storage.obs) == set(learner.model.obs_keys)
    for t in range(cfg.update.horizon):  # storage holds the pre-step obs despite the in-place env buffers
        for k in storage.obs:
            assert torch.equal(storage.obs[k][t], env.history[t][k]), (t, k)
    assert next_obs["state"].data_ptr() == env.buf["state"].data_ptr()
    raw_r = torch.stack([r for r, _, _ in env.raw])
    term = torch.stack([x for _, x, _ in env.raw])
    trunc = torch.stack([x for _, _, x in env.raw])
    assert trunc.any()
    expected = raw_r + cfg.ppo.gamma * storage.values * (trunc & ~term).float()
    torch.testing.assert_close(storage.rewards, expected)
    assert torch.equal(storage.dones, term | trunc)
    # log-probs refer to the raw (unclipped) actions
    lp = gaussian_log_prob(storage.actions, storage.mu, storage.sigma.log())
    torch.testing.assert_close(storage.log_probs, lp)
    assert (storage.actions.abs() > 1).any()  # unclipped samples are stored, env got clamped ones
    # values and last values are consistent with learner.value
    torch.testing.assert_close(storage.values[0], learner.value(env.history[0]), rtol=1e-4, atol=1e-5)
    s = stats.pop()
    assert s["episodes"] == int((term | trunc).sum())
    assert s["reward_mean"] == pytest.approx(raw_r.mean().item(), rel=1e-5)


@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_first_minibatch_sees_the_collection_policy(obs_mode: str, rng) -> None:
    """With one minibatch and one epoch, the update starts from ratio 1 and KL 0 and the
    actor loss is 0. The critic's prediction is the stored value in the *old* normaliser
    space; returns and the clip anchor (stored values) use the stats updated with the
    rollout's returns (rl_games order), so the critic loss must match that reference."""
    cfg = config(
        obs_mode=obs_mode,
        horizon=8,
        num_minibatches=1,
        mini_epochs=1,  # type: ignore[arg-type]
        seed=int(rng.integers(1000)),
    )
    env = PointReachEnv(6, max_steps=5)
    learner = Learner.from_env(cfg, env)
    # give the input normaliser non-trivial statistics first
    _update(learner, _fill(learner, env))
    storage = _fill(learner, env)
    vn = learner.value_normalizer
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
    clipped = anchor + np.clip(v_pred - anchor, -cfg.ppo.clip, cfg.ppo.clip)
    ref_critic = 0.5 * np.mean(np.maximum((v_pred - r_n) ** 2, (clipped - r_n) ** 2))
    m = _update(learner, storage)
    assert m["ratio_mean"] == pytest.approx(1.0, abs=1e-5)
    assert m["kl"] == pytest.approx(0.0, abs=2e-5)
    assert m["clip_fraction"] == 0.0
    assert m["actor_loss"] == pytest.approx(0.0, abs=1e-5)
    assert m["critic_loss"] == pytest.approx(ref_critic, rel=1e-4)
    assert set(METRIC_NAMES) <= set(m) and "explained_variance" in m and "lr" in m


def _params(learner: Learner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in learner.model.parameters()]


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_update_is_deterministic_given_seed(obs_mode: str, device: str) -> None:
    cfg = config(obs_mode=obs_mode, horizon=8, num_minibatches=2, mini_epochs=2, seed=11)  # type: ignore[arg-type]
    env = PointReachEnv(4, max_steps=6, seed=3, device=device)
    a, b = Learner.from_env(cfg, env), Learner.from_env(cfg, env)
    storage = _fill(a, env)
    with deterministic_cuda():
        ma, mb = _update(a, storage), _update(b, storage)
    assert ma == mb
    for pa, pb in zip(_params(a), _params(b), strict=True):
        assert torch.equal(pa, pb)
    other = Learner.from_env(cfg.replace(seed=12), env)
    with deterministic_cuda():
        _update(other, storage)
    assert any(not torch.equal(x, y) for x, y in zip(_params(a), _params(other), strict=True))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_resume_from_state_dict_is_exact(obs_mode: str, device: str) -> None:
    cfg = config(obs_mode=obs_mode, horizon=8, num_minibatches=2, mini_epochs=2, seed=4)  # type: ignore[arg-type]
    env = PointReachEnv(4, max_steps=6, seed=3, device=device)
    a = Learner.from_env(cfg, env)
    with deterministic_cuda():
        s1 = _fill(a, env)
        _update(a, s1)
        s2 = _fill(a, env)
        checkpoint = _roundtrip(a.state_dict())  # serialise now: state_dict tensors alias live state
        obs = {k: v.clone() for k, v in env.reset().items()}
        ma = _update(a, s2)
        act_a = a.act(obs)

        b = Learner.from_env(cfg.replace(seed=99), env)  # different seed: all state from the checkpoint
        b.load_state_dict(torch.load(checkpoint, weights_only=True))
        assert b.updates == 1
        mb = _update(b, s2)
    assert ma == mb
    for pa, pb in zip(_params(a), _params(b), strict=True):
        assert torch.equal(pa, pb)
    act_b = b.act(obs)
    assert torch.equal(act_a.actions, act_b.actions)
    assert b.lr == a.lr and b.optimizer.param_groups[0]["lr"] is b.lr_tensor


class DotEnv(PointReachEnv):
    """PointReachEnv whose images show a bright square at the same place in every step: any motion of it in what the
    policy saw is a warp's."""

    def _obs(self) -> dict[str, torch.Tensor]:
        super()._obs()
        self.buf["rgb"].zero_()
        self.buf["rgb"][:, :, 14:18, 14:18] = 250
        return self.buf


@pytest.mark.parametrize("device", DEVICES)
def test_episode_warps_are_what_the_policy_acts_on_and_the_rollout_stores_held_per_episode(device: str) -> None:
    cfg = config(obs_mode="pixels", horizon=12, num_minibatches=2, mini_epochs=1, network="fast", episode_shift=4.0)
    env = DotEnv(6, max_steps=4, seed=2, device=device)
    runner = Runner(env, Learner.from_env(cfg, env))
    runner.train_iteration()
    images = runner.storage.obs["rgb"].float()  # (T, N, 3, H, W)
    dones = runner.storage.dones  # (T, N): the step after t begins a new episode where dones[t]
    raw = env.buf["rgb"].float()[None]
    differs = (images - raw).abs().flatten(2).sum(2) > 0  # (T, N)
    assert float(differs.float().mean()) > 0.8  # the policy saw the square moved
    steady = ~dones[:-1]
    same = (images[1:] == images[:-1]).flatten(2).all(2)
    assert bool(same[steady].all()) and dones.any()  # one warp per episode
    assert float(same[dones[:-1]].float().mean()) < 0.2  # a new one when the next began
    warps = runner.warp.warps.clone()
    restored = Runner(env, Learner.from_env(cfg, env))
    restored.load_state_dict(torch.load(_roundtrip(runner.state_dict()), weights_only=True))
    restored.restore_obs(env.buf)
    assert torch.equal(restored.warp.warps, warps) and torch.equal(restored.obs["rgb"], runner.obs["rgb"])
    # restoring the observation draws nothing: the next episodes' warps are those the saved run would draw
    assert torch.equal(restored.warp.generator.get_state(), runner.warp.generator.get_state())


def _roundtrip(obj: object):  # noqa: ANN202
    import io

    buf = io.BytesIO()
    torch.save(obj, buf)
    buf.seek(0)
    return buf


def test_update_changes_parameters_and_reports_metrics() -> None:
    cfg = config(obs_mode="pixels", horizon=8, num_minibatches=2, mini_epochs=2, network="fast")
    env = PointReachEnv(4)
    learner = Learner.from_env(cfg, env)
    before = _params(learner)
    m = _update(learner, _fill(learner, env))
    assert all(np.isfinite(v) for k, v in m.items() if k != "explained_variance")
    assert any(not torch.equal(x, y) for x, y in zip(before, _params(learner), strict=True))
    assert cfg.ppo.lr_min <= m["lr"] <= cfg.ppo.lr_max
    assert learner.model.normalizers["cpe"].count.item() == 8 * 4


def test_gripper_std_floor_samples_wide_and_stops_the_gradient_below_it(rng) -> None:
    """The gripper's (last) action samples with at least the floor's std, the log-probs use that std, the other
    dimensions keep the learned one, and an update leaves a learned gripper log-std below the floor where it is (its
    gradient is cut) while the others move."""
    floor, learned = float(rng.uniform(0.4, 1.2)), float(rng.uniform(-3.0, -2.0))
    cfg = config(obs_mode="state", horizon=8, num_minibatches=2, mini_epochs=2, init_log_std=learned,
                 gripper_std_floor=floor, seed=int(rng.integers(1000)))  # fmt: skip
    env = PointReachEnv(4096)
    learner = Learner.from_env(cfg, env)
    out = learner.act(env.reset())
    noise = out.actions - out.mu
    assert noise[:, -1].std().item() == pytest.approx(floor, rel=0.05)
    np.testing.assert_allclose(as64(noise[:, :-1].std(0)), np.exp(learned), rtol=0.06)
    sigma = np.r_[np.full(6, np.exp(learned)), floor]
    z = (as64(out.actions) - as64(out.mu)) / sigma
    ref = (-0.5 * z**2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)).sum(-1)
    np.testing.assert_allclose(as64(out.log_prob), ref, rtol=1e-4, atol=1e-3)
    small = PointReachEnv(4)
    learner = Learner.from_env(cfg, small)
    _update(learner, _fill(learner, small))
    log_std = learner.model.log_std.detach()
    assert log_std[-1].item() == float(np.float32(learned))
    assert torch.all(log_std[:-1] != float(np.float32(learned)))
    with pytest.raises(ConfigError, match="gripper_std_floor"):
        config(gripper_std_floor=-0.1)


def test_fixed_lr_schedule_keeps_lr() -> None:
    cfg = config(obs_mode="state", horizon=8, num_minibatches=2, mini_epochs=3, lr_schedule="fixed", lr=3e-4)
    env = PointReachEnv(4)
    learner = Learner.from_env(cfg, env)
    m = _update(learner, _fill(learner, env))
    assert m["lr"] == pytest.approx(3e-4)


def test_learning_point_reach() -> None:
    """State-mode PPO on the toy env: the mean per-step reward (-distance) must improve
    by at least 0.15 over 40 iterations (64 envs x 16 steps each), seed fixed. (How long it takes is a benchmark's
    business, not a test's.)"""
    cfg = config(obs_mode="state", horizon=16, num_minibatches=4, mini_epochs=5, seed=0, lr=1e-3)
    env = PointReachEnv(64, max_steps=20, seed=0)
    runner = Runner(env, Learner.from_env(cfg, env))
    rewards = []
    for _ in range(40):
        m = runner.train_iteration()
        rewards.append(m["episode/reward_mean"])
    start, end = np.mean(rewards[:3]), np.mean(rewards[-3:])
    print(f"reward {start:.3f} -> {end:.3f}; last metrics {m}")
    assert end - start > 0.15, rewards


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("obs_mode", ["pixels", "state"])
def test_no_host_sync_in_rollout_and_update(obs_mode: str) -> None:
    """collect_rollout and update_no_sync never wait for the GPU (sync debug mode 'error')."""
    cfg = config(obs_mode=obs_mode, horizon=8, num_minibatches=2, mini_epochs=2)  # type: ignore[arg-type]
    env = PointReachEnv(16, max_steps=5, device="cuda")
    learner = Learner.from_env(cfg, env)
    ppo = PPO(learner, env.num_envs)
    storage = ppo.make_storage()
    stats = EpisodeStats(env.num_envs, "cuda")
    obs = env.reset()
    ppo.update(_fill(learner, env))  # warm up (lazy CUDA init may sync)
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        obs = collect_rollout(env, learner, storage, obs, stats)
        metrics = ppo.update_no_sync(storage)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert all(v.device.type == "cuda" and v.dim() == 0 for v in metrics.values())
    assert np.isfinite(metrics["actor_loss"].item())


# ------------------------------------------------------------ expert starts
def test_update_ignores_the_transitions_of_weight_zero() -> None:
    """Garbage in the expert-driven transitions (weight 0) must not change the update at all."""
    cfg = config(obs_mode="state", horizon=8, num_minibatches=2, mini_epochs=2, seed=3)
    env = PointReachEnv(4, max_steps=6, seed=2)
    storage = _fill(Learner.from_env(cfg, env), env)
    gen = torch.Generator().manual_seed(0)
    skipped = torch.rand(storage.weights.shape, generator=gen) < 0.4
    storage.weights.copy_((~skipped).float())
    results = []
    for garbage in (0.0, 1.0e3):
        s = _roundtrip_storage(storage)
        for x in (s.actions, s.log_probs, s.advantages, s.returns, s.values):
            x[skipped] += garbage
        learner = Learner.from_env(cfg, env)
        learner.value_normalizer = None  # its running stats read every return, by design
        _update(learner, s)
        results.append(_params(learner))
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
    again.load_state_dict(torch.load(state, weights_only=True))
    again.advance(done)  # the same draws from the checkpoint, whatever the seed
    assert torch.equal(again.steps_left, starts.steps_left) and torch.equal(again.aided, starts.aided)


def test_runner_with_expert_starts_drives_weights_and_counts_only_unaided_episodes() -> None:
    cfg = config(obs_mode="state", horizon=10, num_minibatches=2, mini_epochs=1, seed=2, expert_starts=0.5,
                    expert_start_steps=4)  # fmt: skip
    env = PointReachEnv(16, max_steps=6, seed=1, record=True)
    with pytest.raises(ConfigError, match="needs an expert"):
        Runner(env, Learner.from_env(cfg, env))
    expert = _ConstantExpert(0.75)
    runner = Runner(env, Learner.from_env(cfg, env), expert)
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
    runner.obs = collect_rollout(env, runner.learner, runner.storage, runner.obs, runner.stats, runner.starts)
    weights = runner.storage.weights
    assert 0 < weights.mean() < 1 and expert.calls == cfg.update.horizon
    assert torch.equal(weights[0], (~drove[0]).float())

    stats = EpisodeStats(2)
    done = torch.tensor([True, True])
    stats.update(torch.tensor([1.0, 5.0]), done, torch.tensor([False, False]), None, torch.tensor([True, False]))
    out = stats.pop()
    assert out["episodes"] == 1 and out["episode_return"] == 1.0 and out["reward_mean"] == 1.0


def test_episode_stats_keep_each_start_kind_apart_from_the_tasks_episodes(rng) -> None:
    """Random episode ends, flags and start kinds over a few steps: the task's rates count only the episodes that
    began at the task's resets, each start kind's rates only its own (a stack start is also ``start_grasped``)."""
    n, steps = 64, 6
    stats = EpisodeStats(n)
    totals = {kind: np.zeros(4) for kind in ("task", "grasped_start", "stack_start")}
    for _ in range(steps):
        ended = rng.random(n) < 0.4
        stacked_start = rng.random(n) < 0.3
        grasped_start = stacked_start | (rng.random(n) < 0.3)
        flags = {k: rng.random(n) < p for k, p in zip(PHASE_FLAGS, (0.7, 0.5, 0.3), strict=True)}
        info = {k: torch.tensor(v) for k, v in flags.items()}
        info.update(start_grasped=torch.tensor(grasped_start), start_stacked=torch.tensor(stacked_start))
        stats.update(torch.zeros(n), torch.tensor(ended), torch.zeros(n, dtype=torch.bool), info)
        kinds = {"task": ~grasped_start, "grasped_start": grasped_start & ~stacked_start, "stack_start": stacked_start}
        for kind, began in kinds.items():
            finished = ended & began
            totals[kind] += [finished.sum(), *(float((flags[k] & finished).sum()) for k in PHASE_FLAGS)]
    out = stats.pop()
    assert out["episodes"] == totals["task"][0]
    for i, flag in enumerate(PHASE_FLAGS, start=1):
        assert out[f"{flag}_rate"] == pytest.approx(totals["task"][i] / totals["task"][0])
        for kind in ("grasped_start", "stack_start"):
            assert out[f"{kind}_{flag}_rate"] == pytest.approx(totals[kind][i] / totals[kind][0])
