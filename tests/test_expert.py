"""The scripted expert stacks: physics, controller and success flags work together."""

import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.expert import ScriptedExpert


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
