"""The task settings of issue #29 on Warp's CPU device: no camera, the policy rate, the grasp test, grasped starts,
the staged reward and the settled stack, each against an independent reference."""

import numpy as np
import pytest
import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv
from monopick.kernels.layout import WorldLayout
from monopick.kernels.observe import STATE_SLICES
from monopick.kernels.reward import RewardTerms, compute_reward
from monopick.rl.config import ConfigError, TrainConfig
from monopick.rl.learner import Learner
from monopick.rl.runner import EpisodeStats
from monopick.sim.config import parse_env_setting
from monopick.sim.kernel_params import reward_params
from monopick.sim.kinematics import quat_to_matrix
from monopick.training.expert import ScriptedExpert

WHITE, PURPLE, TIP_L, TIP_R, GRIP = range(5)
BODIES = 6  # one unused body per world checks the world stride
FINGERS = (0, 1)  # finger joint coordinates of each world in the kernel test
COORDS = 3


def staged_reference(p, fingers, speed, cfg):
    """The staged reward (kernels/reward.py) and the grasp test in float64; ``p`` (N, BODIES, 3), ``fingers``
    (N, 2) [m], ``speed`` (N,) white-cube speed [m/s]."""
    s_a, s_b, z_t = cfg.scene.white_size, cfg.scene.purple_size, cfg.scene.table_center[2]
    a, b, c, d, e = (p[:, i] for i in range(5))
    dist = lambda u, v: np.linalg.norm(u - v, axis=-1)  # noqa: E731
    gap = fingers.sum(1)
    grasping = (dist(a, e) < cfg.hold_distance) & (gap < s_a + 0.004) & (gap > s_a - 0.02)
    goal = b + np.array([0.0, 0.0, (s_a + s_b) / 2])
    xy = np.linalg.norm(a[:, :2] - b[:, :2], axis=-1)
    placed = (xy < cfg.stack_xy_tol) & (np.abs(a[:, 2] - z_t - s_b - s_a / 2) < cfg.stack_z_tol)
    released = np.clip((gap - s_a) / (2 * cfg.scene.finger_open - s_a), 0, 1)
    s = 1 - np.tanh(0.5 * (dist(a, c) + dist(a, d) + 3 * dist(a, e)))
    s = np.where(grasping, 3 - (np.tanh(3 * dist(a, goal)) + np.tanh(10 * dist(a, goal))) / 2, s)
    backed_off = np.clip(dist(a, e) / cfg.release_distance, 0, 1)
    s = np.where(placed, 5 + (released + backed_off) / 2 - np.tanh(10 * speed), s)
    return (s - 6) / 6, grasping, placed


def random_scenes(rng, n, cfg):
    """Worlds spread over the stages: far, grasped (near the grip site, fingers on the cube), placed, and
    near-misses of each test (fingers a little too wide or closed on nothing)."""
    s_a, s_b, z_t = cfg.scene.white_size, cfg.scene.purple_size, cfg.scene.table_center[2]
    p = rng.uniform(-0.4, 0.4, size=(n, BODIES, 3))
    fingers = rng.uniform(0.0, cfg.scene.finger_open, size=(n, 2))
    speed = rng.exponential(0.05, size=n)
    kind = np.arange(n) % 4
    held = kind >= 1
    p[held, GRIP] = p[held, WHITE] + rng.normal(0, 0.01, size=(held.sum(), 3))
    fingers[held] = s_a / 2 + rng.uniform(-0.012, 0.004, size=(held.sum(), 2))
    placed = kind == 3
    p[placed, WHITE, :2] = p[placed, PURPLE, :2] + rng.uniform(-0.025, 0.025, size=(placed.sum(), 2))
    p[placed, WHITE, 2] = z_t + s_b + s_a / 2 + rng.uniform(-0.015, 0.015, size=placed.sum())
    return p, fingers, speed


def test_staged_reward_and_grasp_test_match_a_float64_reference(rng):
    cfg = EnvConfig(
        reward="staged", hold_distance=0.015 + 0.01 * rng.random(), release_distance=0.03 + 0.02 * rng.random()
    )
    n = 1024
    p, fingers, speed = random_scenes(rng, n, cfg)
    body_q = np.zeros((n, BODIES, 7), dtype=np.float32)
    body_q[..., :3], body_q[..., 6] = p, 1.0
    body_qd = np.zeros((n, BODIES, 6), dtype=np.float32)
    direction = rng.normal(size=(n, 3))
    body_qd[:, WHITE, :3] = speed[:, None] * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    body_qd[:, WHITE, 3:] = rng.normal(size=(n, 3))  # angular velocity: not part of the speed
    joint_q = np.zeros((n, COORDS), dtype=np.float32)
    joint_q[:, FINGERS] = fingers
    layout = WorldLayout()
    layout.bodies_per_world, layout.coords_per_world = BODIES, COORDS
    layout.white_body, layout.purple_body, layout.left_tip_body, layout.right_tip_body = WHITE, PURPLE, TIP_L, TIP_R
    layout.grip_body, layout.finger_left, layout.finger_right = GRIP, *FINGERS
    terms = RewardTerms()
    for name in ("reward", "r_dis", "r_lif", "r_ali", "r_sta"):
        setattr(terms, name, wp.full(n, np.nan, dtype=float, device="cpu"))  # poisoned
    terms.grasping = wp.array(rng.random(n) < 0.5, dtype=wp.bool, device="cpu")
    wp.launch(
        compute_reward,
        dim=n,
        inputs=[
            wp.array(body_q.reshape(-1, 7), dtype=wp.transform, device="cpu"),
            wp.array(body_qd.reshape(-1, 6), dtype=wp.spatial_vector, device="cpu"),
            wp.array(joint_q.reshape(-1), dtype=float, device="cpu"),
            layout,
            reward_params(cfg),
        ],
        outputs=[terms],
        device="cpu",
    )
    want, grasping, placed = staged_reference(
        p.astype(np.float32).astype(np.float64), fingers.astype(np.float32).astype(np.float64), speed, cfg
    )
    np.testing.assert_array_equal(terms.grasping.numpy(), grasping)
    np.testing.assert_allclose(terms.reward.numpy(), want, atol=2e-5)
    # every stage and both sides of the grasp test were exercised
    assert grasping.sum() > 100 and (~grasping[np.arange(n) % 4 >= 1]).sum() > 50 and placed.sum() > 50


def test_each_stage_pays_more_than_every_state_of_the_stage_before_and_never_more_than_zero(rng):
    """Any reach state < any carry state < any place state, and every step costs (reward <= 0), so the stack that
    ends the episode is the only way to stop paying."""
    cfg = EnvConfig(reward="staged")
    p, fingers, speed = random_scenes(rng, 4096, cfg)
    reward, grasping, placed = staged_reference(p, fingers, speed, cfg)
    reach, carry, place = reward[~grasping & ~placed], reward[grasping & ~placed], reward[placed]
    assert reach.max() < carry.min() and carry.max() < place.min()
    assert reward.min() >= -1.0 and reward.max() <= 0.0


def test_the_policy_rate_derives_steps_substeps_length_and_action_scale_and_60_hz_is_the_paper():
    paper, at60 = EnvConfig(), EnvConfig(policy_rate=60.0)
    for name in ("policy_dt", "physics_substeps", "episode_length"):
        assert getattr(at60, name) == pytest.approx(getattr(paper, name))
    np.testing.assert_allclose(at60.action_scale, paper.action_scale)
    at20 = EnvConfig(policy_rate=20.0, episode_seconds=4.0, action_speed=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    assert (at20.physics_substeps, at20.episode_length) == (6, 80) and at20.policy_dt == pytest.approx(0.05)
    np.testing.assert_allclose(at20.action_scale, np.arange(1, 7) / 20.0)
    with pytest.raises(ValueError, match="whole multiple"):
        EnvConfig(policy_rate=50.0)
    assert parse_env_setting("policy_rate=30") == ("policy_rate", 30.0)
    assert parse_env_setting("reward=staged") == ("reward", "staged")
    assert parse_env_setting("scene.friction=3") == ("scene", {"friction": 3.0})
    with pytest.raises(ValueError, match="reward must be one of"):
        EnvConfig(reward="sparse").validate()
    with pytest.raises(ValueError, match="grasped_starts"):
        EnvConfig(grasped_starts=1.0).validate()


def test_no_camera_gives_the_same_state_rewards_and_flags_without_an_image(rng):
    settings = dict(num_envs=3, device="cpu", seed=int(rng.integers(1000)), image_size=16, reward="staged")
    seen, blind = PickPlaceEnv(EnvConfig(**settings)), PickPlaceEnv(EnvConfig(**settings, renderer="none"))
    obs_seen, obs_blind = seen.reset(), blind.reset()
    assert "rgb" not in obs_blind and obs_blind.keys() == {"cpe", "state", "first"}
    for _ in range(12):
        actions = torch.tensor(rng.uniform(-1, 1, size=(3, 7)), dtype=torch.float32)
        obs_seen, r_seen, *_, info_seen = seen.step(actions)
        obs_blind, r_blind, *_, info_blind = blind.step(actions)
        torch.testing.assert_close(obs_blind["state"], obs_seen["state"], rtol=0, atol=0)
        torch.testing.assert_close(r_blind, r_seen, rtol=0, atol=0)
        assert torch.equal(info_blind["grasping"], info_seen["grasping"])
    with pytest.raises(ConfigError, match="renderer='none'"):
        Learner.from_env(TrainConfig.from_flat({"obs_mode": "pixels"}), blind)
    Learner.from_env(TrainConfig.from_flat({"obs_mode": "state"}), blind)  # a state learner needs no image


def test_grasping_follows_the_expert_and_is_the_state_entry():
    """Under the expert the grasp test is on while the cube is carried off the table (fingers on it), never with the
    fingers open, and the privileged state's entry equals ``info["grasping"]`` where no reset intervened."""
    env = PickPlaceEnv(EnvConfig(num_envs=8, device="cpu", seed=3, renderer="none"))
    obs, expert = env.reset(), ScriptedExpert(env)
    held_steps = grasp_when_held = open_grasps = 0
    for _ in range(120):
        obs, _, terminated, truncated, info = expert_step(env, expert, obs)
        state = info["final_state"]
        d_ae = (state[:, 0:3] - state[:, 14:17]).norm(dim=1)
        off_table = state[:, 2] - env.reward_params.table_z - 0.5 * env.cfg.scene.white_size > 0.01
        over_purple = (state[:, 0:2] - state[:, 7:9]).norm(dim=1) < 0.03  # where the expert lets go
        held = (d_ae < env.cfg.hold_distance) & off_table & ~over_purple
        held_steps += int(held.sum())
        grasp_when_held += int((held & info["grasping"]).sum())
        open_grasps += int((info["grasping"] & (state[:, 21:23].sum(1) > 0.07)).sum())
        kept = ~(terminated | truncated)
        entry = obs["state"][:, STATE_SLICES["grasping"]].squeeze(1)
        assert torch.equal(entry[kept] > 0.5, info["grasping"][kept])
        assert torch.equal(state[:, STATE_SLICES["grasping"]].squeeze(1) > 0.5, info["grasping"])
    assert held_steps > 200 and grasp_when_held > 0.97 * held_steps and open_grasps == 0


def expert_step(env, expert, obs):
    return env.step(expert(obs))


def test_grasped_starts_hold_the_cube_in_the_closed_gripper_and_leave_the_other_draws_alone(rng):
    seed = int(rng.integers(1000))
    worlds = 64  # each world draws alone: 16 put fewer than 2 or more than 14 in the hand 0.4 % of the time
    plain = PickPlaceEnv(EnvConfig(num_envs=worlds, device="cpu", seed=seed, renderer="none"))
    env = PickPlaceEnv(EnvConfig(num_envs=worlds, device="cpu", seed=seed, renderer="none", grasped_starts=0.5))
    obs_plain, obs = plain.reset(), env.reset()
    started = env.buffers.counters["start_grasped"].clone()
    assert 2 * worlds // 16 <= int(started.sum()) <= 14 * worlds // 16
    s = obs["state"]
    torch.testing.assert_close(s[:, 7:14], obs_plain["state"][:, 7:14], rtol=0, atol=0)  # purple cubes as drawn
    torch.testing.assert_close(s[~started, :3], obs_plain["state"][~started, :3], rtol=0, atol=0)
    torch.testing.assert_close(s[started, 0:3], s[started, 14:17], rtol=0, atol=1e-6)  # cube centre at the grip
    assert torch.equal(s[:, 23] > 0.5, started)
    # the free joint and the body pose written by place_in_gripper agree with forward kinematics
    before = wp.to_torch(env.state.body_q).clone()
    env.forward()
    torch.testing.assert_close(wp.to_torch(env.state.body_q), before, rtol=0, atol=1e-6)
    hold = torch.zeros(worlds, 7)
    hold[:, 6] = -1.0  # keep the gripper closed, the hand still
    for _ in range(30):
        obs, _, _, _, info = env.step(hold)
    table_z = env.reward_params.table_z
    assert torch.all(obs["state"][started, 2] > table_z + 0.2)  # still carried
    assert torch.all(info["grasping"][started]) and torch.equal(info["start_grasped"], started)


@pytest.mark.parametrize("gripper", ["binary", "position"])
def test_stack_starts_put_the_cube_in_the_hand_over_the_purple_one_and_opening_then_rising_stacks(rng, gripper):
    seed = int(rng.integers(1000))
    # Each world draws its start alone (stacked 1/2, grasped only 1/4): 64 worlds hold both kinds in the shares
    # asked below but for ~1e-6 of the draws (16 worlds missed them 1.4 % of the time: 0.75^16 with no grasp only).
    worlds = 64
    settings = dict(num_envs=worlds, device="cpu", seed=seed, renderer="none", grasped_starts=0.25, gripper=gripper)
    plain = PickPlaceEnv(EnvConfig(**settings))
    env = PickPlaceEnv(EnvConfig(**settings, stack_starts=0.5))
    obs_plain, obs = plain.reset(), env.reset()
    stacked = env.buffers.counters["start_stacked"].clone()
    grasped = env.buffers.counters["start_grasped"].clone()
    assert 3 * worlds // 16 <= int(stacked.sum()) <= 13 * worlds // 16 and torch.all(grasped[stacked])
    assert int((grasped & ~stacked).sum()) >= 1
    assert torch.equal(grasped & ~stacked, plain.buffers.counters["start_grasped"])  # the same draw decides
    s, spec = obs["state"], env.cfg.scene
    untouched = ~stacked
    torch.testing.assert_close(s[untouched], obs_plain["state"][untouched], rtol=0, atol=0)
    torch.testing.assert_close(s[stacked, 0:3], s[stacked, 14:17], rtol=0, atol=1e-6)  # cube centre at the grip
    torch.testing.assert_close(s[stacked, 0:2], s[stacked, 7:9], rtol=0, atol=1e-6)  # over the purple cube
    gap = s[stacked, 2] - s[stacked, 9] - 0.5 * (spec.white_size + spec.purple_size)
    torch.testing.assert_close(gap, torch.full_like(gap, 0.003), rtol=0, atol=2e-4)  # IK to 0.2 mm
    torch.testing.assert_close(s[stacked, 9], obs_plain["state"][stacked, 9], rtol=0, atol=0)  # purple on the table
    torch.testing.assert_close(s[stacked, 10:14], obs_plain["state"][stacked, 10:14], rtol=0, atol=0)  # its yaw
    fingers = s[stacked, 21:23]
    assert torch.all(fingers >= 0.5 * spec.white_size - 1e-6) and torch.all(fingers <= spec.finger_open + 1e-6)
    assert fingers.std() > 1e-3
    before = wp.to_torch(env.state.body_q).clone()
    env.forward()  # the free joints and the body poses written by the reset agree with forward kinematics
    torch.testing.assert_close(wp.to_torch(env.state.body_q), before, rtol=0, atol=1e-6)
    # let go, then rise: the scripted end of the task stacks every stack start; shut, the hand stacks none
    release = torch.zeros(worlds, 7)
    release[:, 6] = 1.0
    shut = torch.zeros(worlds, 7)
    shut[:, 6] = -1.0
    hold = PickPlaceEnv(EnvConfig(**settings, stack_starts=0.5))
    hold.reset()
    ended = torch.zeros(worlds, dtype=torch.bool)
    for step in range(12):
        release[:, 2] = 1.0 if step >= 3 else 0.0
        _, _, terminated, truncated, info = env.step(release)
        ended |= (terminated | truncated) & info["stacked"] & info["start_stacked"]
        _, _, _, _, held_info = hold.step(shut)
        assert not held_info["stacked"][stacked].any()
    assert torch.equal(ended, stacked)
    assert torch.all(held_info["grasping"][stacked])


def test_a_hand_offset_holds_started_cubes_above_the_grip_site_and_moves_nothing_else(rng):
    seed = int(rng.integers(1000))
    settings = dict(num_envs=32, device="cpu", seed=seed, renderer="none", grasped_starts=0.4, stack_starts=0.4)
    at_site = PickPlaceEnv(EnvConfig(**settings)).reset()["state"]
    env = PickPlaceEnv(EnvConfig(**settings, start_hand_offset=0.012))
    s = env.reset()["state"]
    began = env.buffers.counters["start_grasped"].clone()
    stacked = env.buffers.counters["start_stacked"].clone()
    assert int((began & ~stacked).sum()) >= 3 and int(stacked.sum()) >= 3
    torch.testing.assert_close(s[~began], at_site[~began], rtol=0, atol=0)  # the other worlds' draws
    torch.testing.assert_close(s[:, 14:], at_site[:, 14:], rtol=0, atol=0)  # the hands and fingers as without
    up = s[began, 0:3] - s[began, 14:17]
    along = -quat_to_matrix(s[began, 17:21])[:, :, 2]  # against the hand's z axis, which points down at the cube
    height = (up * along).sum(1)
    torch.testing.assert_close(up, height[:, None] * along, rtol=0, atol=1e-6)
    assert height.min() >= -1e-6 and height.max() <= 0.012 + 1e-6 and height.std() > 0.002
    cube = quat_to_matrix(s[began, 3:7])
    assert torch.all(cube[:, 2, 2] > 0.99)  # upright, as a cube on the table (its quaternion reads as one)
    hand_across = quat_to_matrix(s[began, 17:21])[:, :, 1]  # the finger axis: square to two of the cube's faces
    assert torch.all((cube.transpose(1, 2) @ hand_across[..., None]).abs().amax(1) > 0.999)
    torch.testing.assert_close(s[stacked, 0:2], s[stacked, 7:9], rtol=0, atol=1e-6)  # the purple cube under it
    env.forward()  # the free joints and the body poses written by the reset agree with forward kinematics
    torch.testing.assert_close(wp.to_torch(env.state.body_q)[..., :3].reshape(32, -1, 3)[:, env.index.white], s[:, 0:3])


def test_a_settled_stack_ends_at_least_three_steps_after_the_one_step_test():
    """Same scenes and expert: a world stacks on the same step under both, and with 4 settle steps its episode
    ends only once the stack has held for 4 steps in a row."""
    settings = dict(num_envs=4, device="cpu", seed=5, renderer="none")
    quick, settled = PickPlaceEnv(EnvConfig(**settings)), PickPlaceEnv(EnvConfig(**settings, success_settle_steps=4))
    ended_quick = torch.zeros(4, dtype=torch.int32)
    ended_settled = torch.zeros(4, dtype=torch.int32)
    obs_quick, obs_settled = quick.reset(), settled.reset()
    expert_quick, expert_settled = ScriptedExpert(quick), ScriptedExpert(settled)
    for _ in range(140):
        obs_quick, _, term_q, _, info_q = quick.step(expert_quick(obs_quick))
        ended_quick = torch.where(term_q & (ended_quick == 0), info_q["episode_steps"], ended_quick)
        obs_settled, _, term_s, _, info_s = settled.step(expert_settled(obs_settled))
        ended_settled = torch.where(term_s & (ended_settled == 0), info_s["episode_steps"], ended_settled)
    assert torch.all(ended_quick > 0) and torch.all(ended_settled >= ended_quick + 3)


def test_episode_stats_keep_grasped_starts_apart():
    stats = EpisodeStats(4)
    ended = torch.tensor([True, True, True, False])
    info = {
        "grasped": torch.tensor([True, True, False, False]),
        "lifted_aligned": torch.tensor([True, True, False, False]),
        "stacked": torch.tensor([True, False, False, False]),
        "start_grasped": torch.tensor([True, False, False, True]),
    }
    stats.update(torch.full((4,), -0.5), ended & torch.tensor([True, False, False, False]), ended & ~info["stacked"],
                 info)  # fmt: skip
    out = stats.pop()
    assert out["episodes"] == 2 and out["stacked_rate"] == 0.0 and out["lifted_aligned_rate"] == 0.5
    assert out["grasped_start_stacked_rate"] == 1.0 and out["grasped_start_lifted_aligned_rate"] == 1.0
    # an expert-driven episode (not counted) that began grasped is the expert's: in neither rate
    both = dict(info, start_grasped=torch.tensor([True, True, False, False]))
    stats.update(torch.full((4,), -0.5), ended & info["stacked"], ended & ~info["stacked"], both,
                 counted=torch.tensor([False, True, True, True]))  # fmt: skip
    out = stats.pop()
    assert out["episodes"] == 1 and out["stacked_rate"] == 0.0
    assert out["grasped_start_stacked_rate"] == 0.0 and out["grasped_start_lifted_aligned_rate"] == 1.0


def test_a_policy_trained_on_the_shorter_state_acts_the_same_loaded_or_widened_for_a_fine_tune(rng):
    """The shipped paper-state policy read 23 state entries; loaded (first K entries) or widened for
    ``--init-policy`` (zero weights for the new entry) it gives the actions it gave, whatever the new entry holds."""
    from monopick.policy import PRETRAINED_DIR, load_actor_critic
    from monopick.training.checkpoints import (
        POLICY_FORMAT,
        init_from_policy,
        learner_config,
        load_checkpoint,
        network_weights,
    )

    path = PRETRAINED_DIR / "paper-state.pt"
    data = load_checkpoint(path, kind=POLICY_FORMAT)
    old_dim = network_weights(data)["actor_trunk.0.weight"].shape[1]
    assert old_dim < 24
    model, _, _ = load_actor_critic(path)
    state = torch.tensor(rng.normal(size=(64, 24)), dtype=torch.float32)
    with torch.no_grad():
        loaded = model.actor_mean(model.normalize_obs({"state": state}))
        state_flipped = state.clone()
        state_flipped[:, old_dim:] = torch.tensor(rng.normal(size=(64, 24 - old_dim)), dtype=torch.float32)
        torch.testing.assert_close(model.actor_mean(model.normalize_obs({"state": state_flipped})), loaded)
    learner = Learner(learner_config(data).replace(init_log_std=-1.0), state_dim=24)
    init_from_policy(path, learner, EnvConfig())
    with torch.no_grad():
        widened = learner.model.actor_mean(learner.model.normalize_obs({"state": state_flipped}))
    torch.testing.assert_close(widened, loaded, rtol=1e-5, atol=1e-5)
    assert torch.all(learner.model.log_std == -1.0)  # DAgger never trained its std: the run's initial one


def test_a_partial_init_loads_what_a_keypoints_student_shares_with_a_fast_policy_and_keeps_the_rest_fresh(rng):
    """``--init-partial``: the shipped fast pixel policy's first convolutions, CPE branch, head and normalisers go
    into a keypoints student; its third convolution and image layer keep the student's own initialisation; without
    the flag the other preset is refused, naming the flag."""
    from monopick.policy import PRETRAINED_DIR
    from monopick.training.checkpoints import (
        POLICY_FORMAT,
        init_from_policy,
        learner_config,
        load_checkpoint,
        network_weights,
    )

    path = PRETRAINED_DIR / "paper-pixels-look.pt"
    data = load_checkpoint(path, kind=POLICY_FORMAT)
    cfg = learner_config(data).replace(network="keypoints", seed=int(rng.integers(1 << 20)))
    env_cfg = EnvConfig(image_size=data["env_config"]["image_size"])

    def student() -> Learner:
        return Learner(cfg, image_size=env_cfg.image_size, state_dim=24)

    with pytest.raises(ValueError, match="network='fast'.*--init-partial"):
        init_from_policy(path, student(), env_cfg)
    learner, fresh = student(), student().model.state_dict()
    origin = init_from_policy(path, learner, env_cfg, partial=True)
    trained, loaded = network_weights(data), learner.model.state_dict()
    assert {"actor_encoder.convs.4.weight", "actor_encoder.fc.0.weight"} <= set(origin["fresh"])
    assert "actor_encoder.convs.0.weight" not in origin["fresh"] and "mu.weight" not in origin["fresh"]
    for name, value in loaded.items():
        if name in origin["fresh"]:
            assert torch.equal(value, fresh[name]), name
        elif name != "log_std":  # DAgger never trained its std: the run's initial one
            assert torch.equal(value, trained[name]), name
    assert len(origin["fresh"]) < len(loaded) / 2
