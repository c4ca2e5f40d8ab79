"""Rollout storage, GAE and the running normaliser against float64 references."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from monopick.rl.normalize import RunningMeanStd
from monopick.rl.storage import RolloutStorage, bootstrap_timeouts, compute_gae


# ----------------------------------------------------------------------- GAE
def gae_reference(
    raw_rewards: np.ndarray,
    values: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    last_values: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Scalar float64 loop: terminated ends the episode with no bootstrap; truncated ends
    it too but adds gamma * V(o_t) (value of the pre-step obs) to its reward."""
    T, N = raw_rewards.shape
    adv = np.zeros((T, N), dtype=np.float64)
    for n in range(N):
        running = 0.0
        for t in reversed(range(T)):
            r = float(raw_rewards[t, n])
            if truncated[t, n] and not terminated[t, n]:
                r += gamma * float(values[t, n])
            if terminated[t, n] or truncated[t, n]:
                running = r - float(values[t, n])
            else:
                nxt = float(last_values[n]) if t == T - 1 else float(values[t + 1, n])
                running = r + gamma * nxt - float(values[t, n]) + gamma * lam * running
            adv[t, n] = running
    return adv, adv + values


@pytest.mark.parametrize("gamma,lam", [(0.99, 0.95), (0.9, 1.0), (1.0, 0.0)])
def test_gae_matches_float64_loop(gamma: float, lam: float, rng) -> None:
    T, N = 17, 9
    rewards = rng.normal(size=(T, N))
    values = rng.normal(size=(T, N)) * 3.0
    last = rng.normal(size=N)
    terminated = rng.random((T, N)) < 0.15
    truncated = rng.random((T, N)) < 0.15  # some steps are both: terminated wins
    ref_adv, ref_ret = gae_reference(rewards, values, terminated, truncated, last, gamma, lam)

    f32 = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    term, trunc = torch.tensor(terminated), torch.tensor(truncated)
    storage = RolloutStorage(T, N, {"state": ((2,), torch.float32)}, action_dim=3)
    for t in range(T):
        storage.add(
            {"state": torch.zeros(N, 2)},
            torch.zeros(N, 3),
            torch.zeros(N),
            f32(values[t]),
            torch.zeros(N, 3),
            torch.ones(N, 3),
        )
        r = bootstrap_timeouts(f32(rewards[t]), f32(values[t]), term[t], trunc[t], gamma)
        storage.add_outcome(r, term[t] | trunc[t])
    storage.compute_returns(f32(last), gamma, lam)
    np.testing.assert_allclose(storage.advantages.double().numpy(), ref_adv, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(storage.returns.double().numpy(), ref_ret, rtol=1e-5, atol=1e-4)


def test_gae_handmade() -> None:
    """T=3, one env; episode ends (terminated) at t=1: returns[1] = r1, returns[0] = r0 + g r1."""
    g = 0.5
    rewards = torch.tensor([[1.0], [2.0], [4.0]])
    values = torch.tensor([[0.3], [0.7], [0.2]])
    dones = torch.tensor([[False], [True], [False]])
    last = torch.tensor([8.0])
    adv, ret = compute_gae(rewards, values, dones, last, gamma=g, lam=1.0)
    assert torch.allclose(ret[:, 0], torch.tensor([1.0 + g * 2.0, 2.0, 4.0 + g * 8.0]))
    assert torch.allclose(adv, ret - values)
    # lam = 0: one-step TD errors
    adv0, _ = compute_gae(rewards, values, dones, last, gamma=g, lam=0.0)
    assert torch.allclose(adv0[:, 0], torch.tensor([1.0 + g * 0.7 - 0.3, 2.0 - 0.7, 4.0 + g * 8.0 - 0.2]))


def test_bootstrap_timeouts() -> None:
    r = torch.tensor([1.0, 1.0, 1.0, 1.0])
    v = torch.tensor([10.0, 10.0, 10.0, 10.0])
    term = torch.tensor([False, True, False, True])
    trunc = torch.tensor([False, False, True, True])
    out = bootstrap_timeouts(r, v, term, trunc, gamma=0.5)
    assert out.tolist() == [1.0, 1.0, 6.0, 1.0]


# ------------------------------------------------------------------- storage
def _filled_storage(T: int, N: int, A: int = 2) -> RolloutStorage:
    """Every transition stores its own flat index i = t * N + n in every field."""
    spec = {"rgb": ((3, 4, 4), torch.uint8), "cpe": ((3,), torch.float32)}
    s = RolloutStorage(T, N, spec, action_dim=A)
    for t in range(T):
        idx = torch.arange(N, dtype=torch.float32) + t * N
        rgb = torch.empty(N, 3, 4, 4, dtype=torch.uint8)
        rgb[:, 0] = (idx % 256).to(torch.uint8)[:, None, None]
        rgb[:, 1] = (idx // 256).to(torch.uint8)[:, None, None]
        rgb[:, 2] = 7
        s.add(
            {"rgb": rgb, "cpe": idx[:, None].expand(N, 3), "ignored": torch.zeros(N)},
            idx[:, None].expand(N, A),
            -idx,
            2 * idx,
            3 * idx[:, None].expand(N, A),
            torch.full((N, A), 0.5),
        )
        s.add_outcome(idx + 0.25, torch.zeros(N, dtype=torch.bool))
    s.advantages.copy_(torch.arange(T * N, dtype=torch.float32).reshape(T, N) * 5)
    s.returns.copy_(torch.arange(T * N, dtype=torch.float32).reshape(T, N) * 7)
    return s


def test_minibatches_visit_every_transition_once(rng) -> None:
    T, N, M = 6, 10, 4
    s = _filled_storage(T, N)
    gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
    orders = []
    for _epoch in range(3):
        seen = []
        for mb in s.minibatches(M, gen):
            i = mb.indices
            assert i.shape == (T * N // M,)
            fi = i.float()
            assert torch.equal(mb.actions, fi[:, None].expand(-1, 2))
            assert torch.equal(mb.obs["cpe"], fi[:, None].expand(-1, 3))
            rgb_idx = mb.obs["rgb"][:, 0, 0, 0].long() + 256 * mb.obs["rgb"][:, 1, 0, 0].long()
            assert torch.equal(rgb_idx, i)
            assert set(mb.obs) == {"rgb", "cpe"}
            assert torch.equal(mb.log_probs, -fi)
            assert torch.equal(mb.values, 2 * fi)
            assert torch.equal(mb.mu, 3 * fi[:, None].expand(-1, 2))
            assert torch.equal(mb.advantages, 5 * fi)
            assert torch.equal(mb.returns, 7 * fi)
            seen.append(i)
        order = torch.cat(seen)
        assert torch.equal(torch.sort(order).values, torch.arange(T * N))
        orders.append(order)
    assert not torch.equal(orders[0], orders[1]) and not torch.equal(orders[1], orders[2])
    assert torch.equal(s.flat(s.rewards), torch.arange(T * N, dtype=torch.float32) + 0.25)


def test_minibatch_permutation_follows_generator() -> None:
    s = _filled_storage(4, 8)
    a = [mb.indices for mb in s.minibatches(2, torch.Generator().manual_seed(3))]
    b = [mb.indices for mb in s.minibatches(2, torch.Generator().manual_seed(3))]
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_storage_errors() -> None:
    s = RolloutStorage(2, 3, {"cpe": ((3,), torch.float32)}, action_dim=1)

    def add(obs: dict[str, torch.Tensor]) -> None:
        s.add(obs, torch.zeros(3, 1), torch.zeros(3), torch.zeros(3), torch.zeros(3, 1), torch.ones(3, 1))

    with pytest.raises(ValueError, match=r"2\*3 = 6"):
        next(s.minibatches(4))
    with pytest.raises(KeyError, match="cpe"):
        add({"state": torch.zeros(3, 3)})
    with pytest.raises(RuntimeError):
        s.add_outcome(torch.zeros(3), torch.zeros(3, dtype=torch.bool))
    for _ in range(2):
        add({"cpe": torch.zeros(3, 3)})
        s.add_outcome(torch.zeros(3), torch.zeros(3, dtype=torch.bool))
    assert s.full
    with pytest.raises(IndexError):
        s.add(
            {"cpe": torch.zeros(3, 3)},
            torch.zeros(3, 1),
            torch.zeros(3),
            torch.zeros(3),
            torch.zeros(3, 1),
            torch.ones(3, 1),
        )


# ---------------------------------------------------------------- normaliser
@pytest.mark.parametrize("shape", [(), (3,), (2, 5)])
def test_running_mean_std_matches_numpy(shape: tuple[int, ...], rng) -> None:
    rms = RunningMeanStd(shape)
    batches = []
    for n in [1, 7, 64, 3, 250]:
        x = rng.normal(size=(n, *shape)) * rng.uniform(0.1, 100.0) + rng.uniform(-1e3, 1e3)
        batches.append(x)
        rms.update(torch.tensor(x, dtype=torch.float64))
    allx = np.concatenate(batches)
    np.testing.assert_allclose(rms.mean.numpy(), allx.mean(0), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(rms.var.numpy(), allx.var(0), rtol=1e-10)
    assert rms.count.item() == allx.shape[0]
    assert rms.mean.dtype == torch.float64 and rms.var.dtype == torch.float64

    y = torch.tensor(rng.normal(size=(5, *shape)), dtype=torch.float32)
    x = rms.denormalize(y)
    ref = (x.double().numpy() - allx.mean(0)) / np.sqrt(allx.var(0) + rms.epsilon)
    np.testing.assert_allclose(rms.normalize(x).double().numpy(), np.clip(ref, -5, 5), rtol=1e-4, atol=1e-4)

    other = RunningMeanStd(shape)
    other.load_state_dict(rms.state_dict())
    assert torch.equal(other.mean, rms.mean) and torch.equal(other.var, rms.var)
    assert set(rms.state_dict()) == {"mean", "var", "count"}


def test_running_mean_std_float32_input_and_empty_batch() -> None:
    rms = RunningMeanStd((2,))
    x = torch.randn(100, 2) * 3 + 1
    rms.update(x)
    rms.update(torch.zeros(0, 2))
    np.testing.assert_allclose(rms.mean.numpy(), x.double().mean(0).numpy(), rtol=1e-12)
    assert rms.count.item() == 100
    assert rms.normalize(x).dtype == torch.float32
