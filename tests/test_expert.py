"""The scripted expert stacks: physics, controller and success flags work together."""

import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.kernels.observe import STATE_SLICES
from monopick.training.expert import ScriptedExpert


def test_expert_stacks_at_least_90_percent_of_16_on_cpu():
    env = PickPlaceEnv(EnvConfig(num_envs=16, device="cpu", seed=11, image_size=8, renderer="newton"))
    expert = ScriptedExpert(env)
    obs = env.reset()
    finished = torch.zeros(16, dtype=torch.bool)
    outcome = {key: torch.zeros(16, dtype=torch.bool) for key in ("grasped", "lifted_aligned", "stacked")}
    for _ in range(env.cfg.episode_length):
        obs, reward, terminated, truncated, info = env.step(expert(obs))
        ended = (terminated | truncated) & ~finished
        for key in outcome:
            outcome[key] |= ended & info[key]
        # a stack terminates, and only a stack does
        assert torch.equal(terminated, info["stacked"] & (terminated | truncated))
        finished |= ended
        if finished.all():
            break
    assert finished.all()
    assert outcome["stacked"].sum() >= 15, outcome
    # the phases come in order
    assert (outcome["grasped"] >= outcome["lifted_aligned"]).all()
    assert (outcome["lifted_aligned"] >= outcome["stacked"]).all()
    assert (info["physics_resets"] == 0).all()


def test_over_the_purple_cube_the_experts_height_answer_is_continuous_in_the_xy_error():
    # A student that sees the held cube's xy error only roughly must not meet "down" on one side of a threshold
    # and "back up" on the other (measured: the pixel student hovered there in 55 of 150 episodes).
    offsets = torch.arange(0.0, 0.040, 0.0005)  # xy error of the held cube from its stack pose [m]
    n = offsets.numel()
    env = PickPlaceEnv(EnvConfig(num_envs=n, device="cpu", seed=5, image_size=8))
    expert = ScriptedExpert(env)
    state = env.reset()["state"].clone()
    spec, s = env.cfg.scene, STATE_SLICES
    rest = state[:, s["purple_pos"]] + torch.tensor([0.0, 0.0, 0.5 * (spec.white_size + spec.purple_size)])
    white = rest + torch.stack([offsets, torch.zeros(n), torch.full((n,), 0.02)], 1)  # 2 cm above the stack pose
    state[:, s["white_pos"]] = white
    state[:, s["grip_pos"]] = white  # in the hand: at the grip centre, fingers shut on its width
    state[:, s["fingers"]] = 0.4 * spec.white_size
    state[:, s["white_quat"]] = torch.tensor([0.0, 0.0, 0.0, 1.0])
    up = expert({"state": state, "first": torch.ones(n, dtype=torch.bool)})[:, 2]
    assert up[0] < 0 and up[-1] > 0  # on the stack pose it comes down; far off it goes back up to carry
    assert (up[1:] - up[:-1]).abs().max() < 0.05, up  # and nowhere in between does the answer jump


def test_the_experts_state_dict_is_its_whole_memory_and_the_first_step_latches_it():
    """Mid-episode, a fresh expert given only the old one's state dict (its latched finger yaw) answers the same; at
    an episode's first step (``obs["first"]``) a fresh expert latches the same yaw by itself."""
    env = PickPlaceEnv(EnvConfig(num_envs=8, device="cpu", seed=3, image_size=8))
    expert = ScriptedExpert(env)
    obs = env.reset()
    actions = expert(obs)
    torch.testing.assert_close(ScriptedExpert(env)(obs), actions, rtol=0, atol=0)  # first step: nothing to load
    for step in range(1, 60):
        obs, *_ = env.step(actions)
        actions = expert(obs)
        if step in (20, 40, 59):  # mid-approach, grasp / lift, carry
            fresh = ScriptedExpert(env)
            fresh.load_state_dict({k: v.clone() for k, v in expert.state_dict().items()})
            torch.testing.assert_close(fresh(obs), actions, rtol=0, atol=0)
