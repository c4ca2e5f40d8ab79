"""The environment API on Warp's CPU device: shapes, determinism, bad input, physics resets."""

import numpy as np
import pytest
import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv
from monopick.env import INFO_KEYS

RENDERER = "newton"


def make_env(**overrides) -> PickPlaceEnv:
    settings = dict(num_envs=2, device="cpu", seed=0, image_size=16, renderer=RENDERER)
    settings.update(overrides)
    return PickPlaceEnv(EnvConfig(**settings))


@pytest.fixture(scope="module")
def env() -> PickPlaceEnv:
    return make_env()


def test_observation_and_step_contract(env):
    obs = env.reset()
    assert obs["rgb"].dtype == torch.uint8 and obs["rgb"].shape == (2, 3, 16, 16)
    assert obs["cpe"].dtype == torch.float32 and obs["cpe"].shape == (2, 3)
    assert obs["state"].dtype == torch.float32 and obs["state"].shape == (2, env.state_dim)
    assert obs["rgb"].float().std() > 5  # the camera sees a scene, not a flat colour
    assert not torch.equal(obs["rgb"][0], obs["rgb"][1])  # each view shows its own world's cubes
    torch.testing.assert_close(obs["cpe"], obs["state"][:, 14:17], atol=1e-3, rtol=0)
    obs, reward, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert reward.shape == (2,) and reward.dtype == torch.float32
    assert terminated.dtype == torch.bool and truncated.dtype == torch.bool
    assert set(INFO_KEYS) <= set(info)
    for key in ("grasped", "lifted_aligned", "stacked"):
        assert info[key].dtype == torch.bool and info[key].shape == (2,)
    for key in ("r_dis", "r_lif", "r_ali", "r_sta"):
        assert info[key].dtype == torch.float32 and info[key].shape == (2,)
    assert (info["episode_steps"] == 1).all()


def test_actions_move_the_grip_site_as_commanded(env):
    obs = env.reset()
    start = obs["cpe"].clone()
    action = torch.zeros(2, 7)
    action[:, 2] = -0.1  # 1 cm down per step
    action[:, 6] = 1.0
    for _ in range(20):
        obs, *_ = env.step(action)
    moved = obs["cpe"] - start
    assert (moved[:, 2] < -0.12).all() and (moved[:, 2] > -0.3).all()
    assert moved[:, :2].abs().max() < 0.01


def test_same_seed_gives_same_observations():
    a, b = make_env(seed=5), make_env(seed=5)
    generator = torch.Generator().manual_seed(0)
    obs_a, obs_b = a.reset(), b.reset()
    for _ in range(5):
        torch.testing.assert_close(obs_a["state"], obs_b["state"], atol=0, rtol=0)
        assert torch.equal(obs_a["rgb"], obs_b["rgb"])
        action = torch.rand(2, 7, generator=generator) * 2 - 1
        obs_a, ra, *_ = a.step(action.clone())
        obs_b, rb, *_ = b.step(action.clone())
        assert torch.equal(ra, rb)
    c = make_env(seed=6)
    assert not torch.equal(c.reset()["state"], make_env(seed=5).reset()["state"])


def test_time_limit_truncates_and_resets():
    env = make_env(episode_length=3)
    first = env.reset()["state"].clone()
    for _ in range(3):
        obs, _, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert truncated.all() and not terminated.any()
    assert (info["episode_steps"] == 3).all()
    assert (env.episode_step == 0).all()
    assert not torch.allclose(obs["state"][:, 0:3], first[:, 0:3])  # new cubes
    torch.testing.assert_close(info["final_state"][:, 0:3], first[:, 0:3], atol=2e-3, rtol=0)  # the old ones


@pytest.mark.parametrize(
    "actions, error, message",
    [
        (torch.zeros(3, 7), ValueError, "shape"),
        (torch.zeros(2, 6), ValueError, "shape"),
        (torch.zeros(2, 7, dtype=torch.float64), TypeError, "float32"),
        (torch.full((2, 7), float("nan")), ValueError, "NaN"),
        (torch.tensor([[0.0] * 6 + [float("inf")], [0.0] * 7]), ValueError, "envs \\[0\\]"),
        ([[0.0] * 7] * 2, TypeError, "torch.Tensor"),
    ],
)
def test_bad_actions_raise_before_simulating(env, actions, error, message):
    env.reset()
    before = env.state.joint_q.numpy().copy()
    with pytest.raises(error, match=message):
        env.step(actions)
    assert (env.state.joint_q.numpy() == before).all()


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(num_envs=0), "num_envs"),
        (dict(num_envs=2.5), "num_envs"),
        (dict(device="tpu"), "device"),
        (dict(device="cuda:7"), "not available"),
        (dict(image_size=4), "image_size"),
        (dict(image_size=100000), "image_size"),
        (dict(renderer="opengl"), "renderer"),
        (dict(fov_deg=180.0), "fov_deg"),
        (dict(cube_xy_range=0.01), "min_cube_separation"),
    ],
)
def test_impossible_configs_raise(overrides, message):
    with pytest.raises((ValueError, TypeError), match=message):
        make_env(**overrides)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        make_env().step(torch.zeros(2, 7))


def test_blown_up_world_is_reset_alone_and_counted(env):
    env.reset()
    env.step(torch.zeros(2, 7))
    env.joint_qd[1, env.index.white_dof + 2] = 1.0e4  # white cube of world 1 shot upward
    _, _, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert truncated.tolist() == [False, True] and not terminated.any()
    assert info["physics_resets"].tolist() == [0, 1]
    assert env.episode_step.tolist() == [2, 0]
    _, _, _, truncated, info = env.step(torch.zeros(2, 7))
    assert not truncated.any() and info["physics_resets"].tolist() == [0, 1]


def test_optional_depth_matches_the_table_plane_at_the_image_centre():
    env = make_env(renderer="warp", depth=True, image_size=33)
    obs = env.reset()
    assert obs["depth"].shape == (2, 33, 33) and obs["depth"].dtype == torch.float32
    pose = env.state.body_q.numpy().reshape(2, -1, 7)[:, env.index.camera].astype(np.float64)
    for world in range(2):
        rotation = np.array(wp.quat_to_matrix(wp.quat(*pose[world, 3:]))).reshape(3, 3)
        forward = -rotation[:, 2]  # the camera looks along its -z
        distance = -pose[world, 2] / forward[2]  # ray from the camera to the table top (z = 0)
        hit = pose[world, :3] + distance * forward
        assert abs(hit[0]) < 0.4 and abs(hit[1] - 0.8) < 0.4  # the centre pixel sees the table
        assert float(obs["depth"][world, 16, 16]) == pytest.approx(distance, abs=2e-3)
    with pytest.raises(ValueError, match="renderer='warp'"):
        make_env(renderer="newton", depth=True)


def test_unvalidated_non_finite_actions_hold_the_arm_still():
    env = make_env(validate_actions=False)
    env.reset()
    env.step(torch.zeros(2, 7))
    before = env.obs["cpe"].clone()
    actions = torch.zeros(2, 7)
    actions[0, :6] = float("nan")
    actions[1, 2] = float("inf")
    for _ in range(3):
        obs, reward, *_ = env.step(actions)
    assert torch.isfinite(obs["state"]).all() and torch.isfinite(reward).all()
    torch.testing.assert_close(obs["cpe"], before, atol=5e-3, rtol=0)
