"""The environment API on Warp's CPU device, with both renderers: shapes, determinism, bad input, physics resets."""

import numpy as np
import pytest
import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv
from monopick.sim.action_check import ActionCheck
from monopick.sim.env import INFO_KEYS
from monopick.sim.kinematics import quat_to_matrix, rotation_error


def make_env(renderer: str = "warp", **overrides) -> PickPlaceEnv:
    settings = dict(num_envs=2, device="cpu", seed=0, image_size=16, renderer=renderer)
    settings.update(overrides)
    return PickPlaceEnv(EnvConfig(**settings))


@pytest.fixture(scope="module", params=["warp", "newton"])
def env(request) -> PickPlaceEnv:
    """One env per renderer, shared by the tests of this module: each test begins with ``reset()`` and asserts
    nothing about what earlier tests left behind."""
    return make_env(request.param)


def test_observation_and_step_contract(env):
    obs = env.reset()
    assert obs["rgb"].dtype == torch.uint8 and obs["rgb"].shape == (2, 3, 16, 16)
    assert obs["cpe"].dtype == torch.float32 and obs["cpe"].shape == (2, 3)
    assert obs["state"].dtype == torch.float32 and obs["state"].shape == (2, env.state_dim)
    assert obs["first"].dtype == torch.bool and obs["first"].all()
    assert obs["rgb"].float().std() > 5  # the camera sees a scene, not a flat colour
    assert not torch.equal(obs["rgb"][0], obs["rgb"][1])  # each view shows its own world's cubes
    # the two sources of the grip-site position (module doc of monopick.sim.env) agree
    torch.testing.assert_close(obs["cpe"], obs["state"][:, 14:17], atol=1e-3, rtol=0)
    obs, reward, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert reward.shape == (2,) and reward.dtype == torch.float32
    assert terminated.dtype == torch.bool and truncated.dtype == torch.bool
    assert set(INFO_KEYS) <= set(info)
    for key in ("grasped", "lifted_aligned", "stacked"):
        assert info[key].dtype == torch.bool and info[key].shape == (2,)
    for key in ("r_dis", "r_lif", "r_ali", "r_sta"):
        assert info[key].dtype == torch.float32 and info[key].shape == (2,)
    assert (info["episode_steps"] == 1).all() and not obs["first"].any()
    torch.testing.assert_close(info["final_state"], obs["state"], atol=0, rtol=0)  # no world was reset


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


def test_rotation_actions_turn_the_grip_site_about_the_commanded_axis(env):
    """``actions[:, 3:6] = a`` turns the grip site by ``action_scale[3:] * a`` per step about the base axes."""
    obs = env.reset()
    generator = torch.Generator().manual_seed(int(torch.randint(0, 2**31, ())))
    axis = torch.nn.functional.normalize(torch.randn(2, 3, generator=generator), dim=1)
    action = torch.zeros(2, 7)
    action[:, 3:6] = 0.1 * axis
    action[:, 6] = 1.0
    start_rotation, start = quat_to_matrix(obs["state"][:, 17:21]).clone(), obs["cpe"].clone()
    steps = 12
    for _ in range(steps):
        obs, *_ = env.step(action)
    turned = rotation_error(quat_to_matrix(obs["state"][:, 17:21]), start_rotation)  # axis-angle, base frame
    commanded = steps * env.cfg.action_scale[3] * 0.1
    along = (turned * axis).sum(1)
    assert ((along > 0.8 * commanded) & (along < 1.5 * commanded)).all(), (along, commanded)
    assert (turned - along[:, None] * axis).norm(dim=1).max() < 0.15 * commanded
    assert (obs["cpe"] - start).norm(dim=1).max() < 0.04  # it turns about the grip site (drift <= 2.2 cm seen)


def test_forward_after_editing_joints_updates_the_observation_and_the_ik_jacobian(env):
    env.reset()
    env.joint_q[:, :6] += torch.tensor([0.1, -0.2, 0.15, 0.0, 0.1, -0.3])
    obs = env.forward()
    position, _, jacobian = env.kinematics.pose_and_jacobian(env.joint_q[:, :6])
    torch.testing.assert_close(obs["cpe"], position, atol=0, rtol=0)
    torch.testing.assert_close(env.jacobian, jacobian, atol=0, rtol=0)
    torch.testing.assert_close(obs["state"][:, 14:17], position, atol=1e-3, rtol=0)  # Newton's bodies moved too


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


def test_time_limit_truncates_resets_and_flags_the_first_observation():
    env = make_env(episode_length=3)
    first = env.reset()["state"].clone()
    for _ in range(3):
        obs, _, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert truncated.all() and not terminated.any()
    assert (info["episode_steps"] == 3).all()
    assert (env.episode_step == 0).all() and obs["first"].all()
    assert not torch.allclose(obs["state"][:, 0:3], first[:, 0:3])  # new cubes
    torch.testing.assert_close(info["final_state"][:, 0:3], first[:, 0:3], atol=2e-3, rtol=0)  # the old ones
    obs, *_ = env.step(torch.zeros(2, 7))
    assert not obs["first"].any()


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


def test_deferred_check_raises_a_few_steps_later_naming_the_worlds():
    """The GPU's check (reading the control kernel's counts behind the step) run on the CPU: the bad step is
    simulated with its non-finite entries as 0, and the next step raises before simulating."""
    env = make_env(num_envs=3)
    env.check_actions = ActionCheck(3, 7, env.device, True, env.info["nonfinite_actions"], deferred=True)
    env.reset()
    actions = torch.zeros(3, 7)
    actions[2, 1] = float("nan")
    env.step(actions)
    assert env.info["nonfinite_actions"].tolist() == [0, 0, 1]
    with pytest.raises(ValueError, match=r"recent step.*envs \[2\]"):
        env.step(torch.zeros(3, 7))
    env.step(torch.zeros(3, 7))  # reported once; good actions pass again
    assert env.info["nonfinite_actions"].tolist() == [0, 0, 1]
    saved = env.state_dict()
    resumed = make_env(num_envs=3)  # a resumed run: its worlds' life-long counts come back with the state
    resumed.check_actions = ActionCheck(3, 7, resumed.device, True, resumed.info["nonfinite_actions"], deferred=True)
    resumed.load_state_dict(saved)
    for _ in range(3):  # the predecessor's fault is not reported again
        resumed.step(torch.zeros(3, 7))
    actions[:] = 0.0
    actions[0, 3] = float("inf")
    resumed.step(actions)
    with pytest.raises(ValueError, match=r"recent step.*envs \[0\]"):  # a new one is, naming its world alone
        resumed.step(torch.zeros(3, 7))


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
    before = env.info["physics_resets"].clone()  # counted over the env's life: compare with what it was
    env.joint_qd[1, env.index.white_dof + 2] = 1.0e4  # white cube of world 1 shot upward
    _, _, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert truncated.tolist() == [False, True] and not terminated.any()
    assert (info["physics_resets"] - before).tolist() == [0, 1]
    assert env.episode_step.tolist() == [2, 0]
    _, _, _, truncated, info = env.step(torch.zeros(2, 7))
    assert not truncated.any() and (info["physics_resets"] - before).tolist() == [0, 1]


@pytest.mark.parametrize("reward, worst", [("paper", 0.0), ("staged", -1.0)])
def test_a_world_whose_state_is_not_finite_pays_the_least_a_step_can_and_no_nan(reward, worst):
    env = make_env("none", reward=reward)
    env.reset()
    env.joint_q[1, env.index.white_coord] = float("nan")  # what MuJoCo C's unstable worlds come back as
    _, rewards, terminated, truncated, info = env.step(torch.zeros(2, 7))
    assert truncated.tolist() == [False, True] and not terminated.any()
    assert rewards[1].item() == worst and torch.isfinite(rewards).all()
    assert torch.isfinite(info["episode_return"]).all()


def test_optional_depth_matches_the_table_plane_at_the_image_centre():
    env = make_env(depth=True, image_size=33)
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
        make_env("newton", depth=True)


def test_unvalidated_non_finite_actions_hold_the_arm_still_and_are_counted():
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
    assert env.info["nonfinite_actions"].tolist() == [3, 3]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a GPU (benchmarks/gpu_checklist.sh runs it)")
def test_a_step_inside_a_torch_stream_reads_what_torch_wrote_on_it():
    """Warp's launches join torch's current stream (monopick.sim.warp_stream): actions a slow torch op is still writing
    on a side stream are read finished, so the step equals the same step on the default stream. Both envs replay
    their physics as a CUDA graph, captured while torch's current stream is the legacy default one, on which CUDA
    cannot capture (building a CUDA env raised "unknown stream" until the capture moved to a stream of its own)."""
    cfg = EnvConfig(num_envs=64, device="cuda", renderer="none", seed=3)
    default, side = PickPlaceEnv(cfg), PickPlaceEnv(cfg)
    assert default.physics._graph is not None and side.physics._graph is not None
    default.reset(), side.reset()
    actions = torch.rand(64, 7, device="cuda", generator=torch.Generator("cuda").manual_seed(0)) * 2 - 1
    want = default.step(actions.clone())[0]["state"].clone()
    big = torch.randn(4096, 4096, device="cuda")
    stream = torch.cuda.Stream()
    stream.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(stream):
        busy = (big @ big @ big)[0, 0] * 0.0  # queues ~0.1 s of work before the actions exist
        got = side.step(actions + busy)[0]["state"].clone()
    torch.cuda.synchronize()
    torch.testing.assert_close(got, want)
