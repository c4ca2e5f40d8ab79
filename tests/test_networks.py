"""Actor-critic networks: shapes, parameter separation, gradient flow, init."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from monopick.rl.config import ModelConfig
from monopick.rl.networks import PRESETS, ActorCritic, SpatialSoftmax

A = 7
K = 12


def fresh_gen(rng: np.random.Generator) -> torch.Generator:
    """A torch generator seeded from the test's ``rng`` (fresh each run; MONOPICK_TEST_SEED replays it)."""
    return torch.Generator().manual_seed(int(rng.integers(2**31)))


def make_obs(B: int, image_size: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
    return {
        "rgb": torch.randint(0, 256, (B, 3, image_size, image_size), generator=gen, dtype=torch.uint8),
        "cpe": torch.randn(B, 3, generator=gen),
        "state": torch.randn(B, K, generator=gen),
    }


def ids(params: object) -> set[int]:
    return {id(p) for p in params}  # type: ignore[attr-defined]


@pytest.mark.parametrize("image_size", [64, 84, 32])
@pytest.mark.parametrize("network", ["paper", "fast", "keypoints", "relkeypoints", "reloffsets"])
def test_pixel_output_shapes(network: str, image_size: int, rng) -> None:
    cfg = ModelConfig(network=network)  # type: ignore[arg-type]
    m = ActorCritic(cfg, A, image_size=image_size, state_dim=K)
    obs = m.normalize_obs(make_obs(5, image_size, fresh_gen(rng)))
    assert set(obs) == {"rgb", "cpe"}
    mu, v = m(obs)
    assert mu.shape == (5, A) and v.shape == (5,)
    assert m.actor_mean(obs).shape == (5, A) and m.critic_value(obs).shape == (5,)
    assert torch.allclose(m.actor_mean(obs), mu) and torch.allclose(m.critic_value(obs), v)
    assert m.log_std.shape == (A,)
    assert torch.isfinite(mu).all() and torch.isfinite(v).all()


def test_paper_architecture() -> None:
    m = ActorCritic(ModelConfig(), A, image_size=64, state_dim=K)
    enc = m.actor_encoder
    assert enc is not None
    convs = [layer for layer in enc.convs if isinstance(layer, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [8, 16, 32, 64]
    assert all(c.kernel_size == (3, 3) for c in convs)
    assert sum(isinstance(layer, torch.nn.MaxPool2d) for layer in enc.convs) == 4
    assert enc.flat_dim == 64 * 4 * 4 and enc.out_dim == 768
    linears = [layer.out_features for layer in m.actor_trunk.head if isinstance(layer, torch.nn.Linear)]
    assert linears == [512, 256, 128, 64]
    assert PRESETS["paper"].lowdim_fc == 256


def test_state_mode_shapes_and_keys(rng) -> None:
    cfg = ModelConfig(obs_mode="state")
    m = ActorCritic(cfg, A, state_dim=K)
    assert m.obs_keys == ("state",)
    obs = m.normalize_obs(make_obs(4, 32, fresh_gen(rng)))
    mu, v = m(obs)
    assert mu.shape == (4, A) and v.shape == (4,)


def test_asymmetric_critic_reads_state(rng) -> None:
    m = ActorCritic(ModelConfig(asymmetric_critic=True), A, image_size=32, state_dim=K)
    assert m.actor_keys == ("rgb", "cpe") and m.critic_keys == ("state",)
    obs = make_obs(3, 32, fresh_gen(rng))
    v1 = m.critic_value(m.normalize_obs(obs))
    obs2 = dict(obs, rgb=torch.zeros_like(obs["rgb"]))
    assert torch.equal(v1, m.critic_value(m.normalize_obs(obs2)))


@pytest.mark.parametrize("cfg", [ModelConfig(), ModelConfig(obs_mode="state"), ModelConfig(asymmetric_critic=True)])
def test_actor_and_critic_parameters_are_disjoint(cfg: ModelConfig) -> None:
    m = ActorCritic(cfg, A, image_size=32, state_dim=K)
    actor, critic = ids(m.actor_parameters()), ids(m.critic_parameters())
    assert not actor & critic
    assert actor | critic == ids(m.parameters())


def test_fast_preset_shares_only_the_encoder() -> None:
    m = ActorCritic(ModelConfig(network="fast"), A, image_size=32, state_dim=K)
    assert m.shared_encoder and m.actor_encoder is not None
    shared = ids(m.actor_parameters()) & ids(m.critic_parameters())
    assert shared == ids(m.actor_encoder.parameters())


@pytest.mark.parametrize("network", ["paper", "fast", "keypoints", "relkeypoints", "reloffsets"])
def test_gradients_reach_both_branches(network: str, rng) -> None:
    m = ActorCritic(ModelConfig(network=network), A, image_size=32, state_dim=K)  # type: ignore[arg-type]
    obs = m.normalize_obs(make_obs(6, 32, fresh_gen(rng)))
    mu, v = m(obs)
    mu.square().sum().backward(retain_graph=True)
    enc = m.actor_encoder
    assert enc is not None
    first_conv = enc.convs[0]
    assert first_conv.weight.grad is not None and first_conv.weight.grad.abs().sum() > 0  # image branch
    lowdim = m.actor_trunk.lowdim[0]
    assert lowdim.weight.grad is not None and lowdim.weight.grad.abs().sum() > 0  # cpe branch
    assert m.value.weight.grad is None  # the actor loss does not touch the critic head
    if not m.shared_encoder:
        assert all(p.grad is None for p in m.critic_parameters())
    m.zero_grad(set_to_none=True)
    v.sum().backward()
    cenc = m.critic_encoder if m.critic_encoder is not None else enc
    assert cenc.convs[0].weight.grad.abs().sum() > 0
    assert m.critic_trunk.lowdim[0].weight.grad.abs().sum() > 0
    if not m.shared_encoder:
        assert all(p.grad is None for p in m.actor_parameters())


def test_channels_last_matches_contiguous(rng) -> None:
    gen = fresh_gen(rng)
    obs = make_obs(4, 48, gen)
    a = ActorCritic(ModelConfig(), A, image_size=48, state_dim=K, seed=3)
    b = ActorCritic(ModelConfig(channels_last=True), A, image_size=48, state_dim=K, seed=3)
    assert b.actor_encoder is not None
    assert b.actor_encoder.convs[0].weight.is_contiguous(memory_format=torch.channels_last)
    mu_a, v_a = a(a.normalize_obs(obs))
    mu_b, v_b = b(b.normalize_obs(obs))
    torch.testing.assert_close(mu_a, mu_b, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(v_a, v_b, rtol=1e-4, atol=1e-5)


def test_init_is_seeded_and_does_not_touch_global_rng() -> None:
    state = torch.random.get_rng_state()
    a = ActorCritic(ModelConfig(), A, image_size=32, state_dim=K, seed=1)
    assert torch.equal(state, torch.random.get_rng_state())
    b = ActorCritic(ModelConfig(), A, image_size=32, state_dim=K, seed=1)
    c = ActorCritic(ModelConfig(), A, image_size=32, state_dim=K, seed=2)
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(pa, pb)
    pairs = zip(a.parameters(), c.parameters(), strict=True)
    assert any(not torch.equal(pa, pc) for pa, pc in pairs if pa.abs().sum() > 0)
    assert torch.all(a.log_std == 0.0)
    d = ActorCritic(ModelConfig(init_log_std=-1.5), A, image_size=32, state_dim=K)
    assert torch.all(d.log_std == -1.5)


def test_input_normalisation_and_image_scaling(rng) -> None:
    gen = fresh_gen(rng)
    m = ActorCritic(ModelConfig(), A, image_size=32, state_dim=K)
    obs = make_obs(50, 32, gen)
    obs["cpe"] = obs["cpe"] * 0.1 + torch.tensor([0.5, -0.2, 0.3])
    m.update_normalizers(obs)
    n = m.normalize_obs(obs)
    assert n["rgb"].dtype == torch.uint8  # scaled inside the encoder
    torch.testing.assert_close(n["cpe"].mean(0), torch.zeros(3), atol=1e-5, rtol=0)
    torch.testing.assert_close(n["cpe"].std(0, unbiased=False), torch.ones(3), atol=1e-3, rtol=0)
    off = ActorCritic(ModelConfig(normalize_input=False), A, image_size=32, state_dim=K)
    assert len(off.normalizers) == 0 and torch.equal(off.normalize_obs(obs)["cpe"], obs["cpe"])


def test_small_image_rejected() -> None:
    with pytest.raises(ValueError, match="image_size"):
        ActorCritic(ModelConfig(), A, image_size=16, state_dim=K)
    with pytest.raises(ValueError, match="image_size"):
        ActorCritic(ModelConfig(), A, state_dim=K)


def test_spatial_softmax_finds_a_peak_where_it_is(rng) -> None:
    gen = fresh_gen(rng)
    h, w = 9, 13
    maps = torch.randn(3, 4, h, w, generator=gen)
    rows, cols = torch.randint(0, h, (3, 4), generator=gen), torch.randint(0, w, (3, 4), generator=gen)
    peaks = maps.clone()
    peaks.view(3, 4, -1).scatter_(2, (rows * w + cols).unsqueeze(-1), 60.0)  # softmax ~ one-hot at the peak
    out = SpatialSoftmax()(peaks)
    assert out.shape == (3, 12)
    torch.testing.assert_close(out[:, :4], -1 + 2 * cols / (w - 1), atol=1e-6, rtol=0)
    torch.testing.assert_close(out[:, 4:8], -1 + 2 * rows / (h - 1), atol=1e-6, rtol=0)
    # the general case against a float64 reference
    weights = torch.softmax(maps.double().flatten(2), -1).view(3, 4, h, w)
    xs, ys = torch.linspace(-1, 1, w, dtype=torch.float64), torch.linspace(-1, 1, h, dtype=torch.float64)
    mean_x, mean_y = (weights * xs).sum((2, 3)), (weights * ys[:, None]).sum((2, 3))
    expected = torch.cat([mean_x, mean_y, maps.double().mean((2, 3))], 1)
    torch.testing.assert_close(SpatialSoftmax()(maps).double(), expected, atol=1e-6, rtol=1e-6)


def test_relative_keypoints_are_every_pair_of_offsets_and_stay_put_when_the_map_moves(rng) -> None:
    gen = fresh_gen(rng)
    c, h, w = 5, 12, 12
    maps = torch.randn(2, c, h, w, generator=gen)
    absolute, relative = SpatialSoftmax()(maps), SpatialSoftmax(relative=True)(maps)
    pairs = [(i, j) for i in range(c) for j in range(i + 1, c)]
    assert relative.shape == (2, 2 * len(pairs) + c)
    expected_x = torch.stack([absolute[:, j] - absolute[:, i] for i, j in pairs], 1)
    expected_y = torch.stack([absolute[:, c + j] - absolute[:, c + i] for i, j in pairs], 1)
    torch.testing.assert_close(relative[:, : len(pairs)], expected_x)
    torch.testing.assert_close(relative[:, len(pairs) : 2 * len(pairs)], expected_y)
    torch.testing.assert_close(relative[:, 2 * len(pairs) :], maps.mean((2, 3)))
    torch.testing.assert_close(SpatialSoftmax(True, activations=False)(maps), relative[:, : 2 * len(pairs)])
    # one-hot peaks inside the map, then the whole map moved by (dy, dx): the offsets are unchanged, the absolute
    # positions are not
    rows, cols = torch.randint(2, h - 4, (2, c), generator=gen), torch.randint(2, w - 4, (2, c), generator=gen)
    peaks = torch.zeros(2, c, h, w).view(2, c, -1).scatter_(2, (rows * w + cols).unsqueeze(-1), 60.0).view(2, c, h, w)
    dy, dx = (int(v) for v in torch.randint(1, 3, (2,), generator=gen))
    moved = torch.roll(peaks, (dy, dx), (2, 3))
    torch.testing.assert_close(SpatialSoftmax(True)(moved), SpatialSoftmax(True)(peaks), atol=1e-5, rtol=0)
    assert not torch.allclose(SpatialSoftmax()(moved)[:, : 2 * c], SpatialSoftmax()(peaks)[:, : 2 * c], atol=1e-3)
