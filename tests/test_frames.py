"""Frame stacking: the latest k images, oldest first, restarted with each episode; trained and evaluated end to end."""

import pytest
import torch

from monopick.sim.frames import FrameHistory


def observation(value: int, first: list[bool], side: int = 4) -> dict[str, torch.Tensor]:
    n = len(first)
    return {"rgb": torch.full((n, 3, side, side), value, dtype=torch.uint8), "first": torch.tensor(first)}


def test_history_keeps_the_latest_k_images_oldest_first_and_restarts_per_env():
    k, n = 3, 2
    history = FrameHistory(k, observation(0, [True] * n)["rgb"])
    stacked = history.stack(observation(1, [True, True]))["rgb"]
    assert stacked.shape == (n, 9, 4, 4) and (stacked == 1).all()
    for value in (2, 3, 4):
        stacked = history.stack(observation(value, [False, False]))["rgb"]
    assert stacked[:, 0:3].eq(2).all() and stacked[:, 3:6].eq(3).all() and stacked[:, 6:9].eq(4).all()
    stacked = history.stack(observation(5, [True, False]))["rgb"]
    assert stacked[0].eq(5).all()  # env 0 began a new episode: its history is its first image only
    assert stacked[1, 0:3].eq(3).all() and stacked[1, 6:9].eq(5).all()
    stacked = history.stack(observation(6, [False, False]))["rgb"]
    assert stacked[0, 0:6].eq(5).all() and stacked[0, 6:9].eq(6).all()  # nothing from before the new episode
    with pytest.raises(ValueError, match="frame stack"):
        FrameHistory(0, observation(0, [True])["rgb"])


def test_strided_history_matches_a_reference_with_random_episode_starts_and_restores_from_its_state(rng):
    k, stride, n, steps = 3, 4, 5, 40
    history = FrameHistory(k, observation(0, [True] * n, side=2)["rgb"], stride)
    history.stacked.fill_(255)  # poison: every slot must be rewritten
    generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
    values = torch.randint(0, 200, (steps, n), generator=generator)
    first = torch.rand(steps, n, generator=generator) < 0.1
    first[0] = True
    begun = torch.zeros(n, dtype=torch.long)
    for t in range(steps):
        begun = torch.where(first[t], t, begun)
        obs = {"rgb": values[t].to(torch.uint8).view(n, 1, 1, 1).expand(n, 3, 2, 2).clone(), "first": first[t]}
        stacked = history.stack(obs)["rgb"]
        for env in range(n):  # slot j shows step t - stride (k - 1 - j), but none before the episode's first
            seen = [int(values[max(t - stride * (k - 1 - j), int(begun[env])), env]) for j in range(k)]
            assert [int(stacked[env, 3 * j, 0, 0]) for j in range(k)] == seen, (t, env)
    restored = FrameHistory(k, observation(0, [True] * n, side=2)["rgb"], stride)
    restored.load_state_dict(history.state_dict())
    assert torch.equal(restored.stacked, history.stacked)
    step = {"rgb": torch.full((n, 3, 2, 2), 201, dtype=torch.uint8), "first": torch.zeros(n, dtype=torch.bool)}
    assert torch.equal(restored.stack(dict(step))["rgb"], history.stack(dict(step))["rgb"])
    with pytest.raises(ValueError, match="frame stride"):
        FrameHistory(2, observation(0, [True])["rgb"], 0)


def test_frame_stacked_policy_trains_resumes_and_evaluates(tmp_path):
    from monopick.cli import main as cli
    from monopick.train import train
    from monopick.training.checkpoints import load_checkpoint

    argv = ["--preset", "cpu-smoke", "--quiet", "--num-envs", "2", "--image-size", "32", "--ppo-frame-stack", "2"]
    straight = train([*argv, "--iterations", "2", "--out", str(tmp_path / "a")])
    train([*argv, "--iterations", "1", "--out", str(tmp_path / "b")])
    resumed = train([*argv, "--iterations", "2", "--out", str(tmp_path / "b"), "--resume"])
    a = load_checkpoint(straight / "checkpoint.pt")["learner"]["model"]
    b = load_checkpoint(resumed / "checkpoint.pt")["learner"]["model"]
    assert all(torch.equal(a[key], b[key]) for key in a)
    assert a["actor_encoder.convs.0.weight"].shape[1] == 6  # two RGB images in
    out = tmp_path / "eval"
    common = ["--episodes", "2", "--num-envs", "2", "--device", "cpu", "--quiet", "--image-size", "32"]
    assert cli(["eval", "--policy", str(straight / "policy.pt"), *common, "--out", str(out)]) == 0
