"""Frame stacking: the latest k images, oldest first, restarted with each episode; trained and evaluated end to end."""

import pytest
import torch

from monopick.frames import FrameHistory


def test_history_keeps_the_latest_k_images_oldest_first_and_restarts_per_env():
    k, n = 3, 2
    frame = lambda value: torch.full((n, 3, 4, 4), value, dtype=torch.uint8)  # noqa: E731
    history = FrameHistory(k, frame(0))
    started = torch.ones(n, dtype=torch.bool)
    stacked = history.push(frame(1), started)
    assert stacked.shape == (n, 9, 4, 4) and (stacked == 1).all()
    for value in (2, 3, 4):
        stacked = history.push(frame(value), torch.zeros(n, dtype=torch.bool))
    assert stacked[:, 0:3].eq(2).all() and stacked[:, 3:6].eq(3).all() and stacked[:, 6:9].eq(4).all()
    stacked = history.push(frame(5), torch.tensor([True, False]))
    assert stacked[0].eq(5).all()  # env 0 began a new episode: its history is its first image only
    assert stacked[1, 0:3].eq(3).all() and stacked[1, 6:9].eq(5).all()
    with pytest.raises(ValueError, match="frame stack"):
        FrameHistory(0, frame(0))


def test_strided_history_sees_every_stride_th_step_and_restores_from_its_buffer():
    k, stride, n = 3, 4, 3
    frame = lambda value: torch.full((n, 3, 2, 2), value, dtype=torch.uint8)  # noqa: E731
    history = FrameHistory(k, frame(0), stride)
    history.stacked.fill_(255)  # poison: every slot must be rewritten
    not_started = torch.zeros(n, dtype=torch.bool)
    values = torch.randint(0, 200, (20,)).tolist()
    history.push(frame(values[0]), torch.ones(n, dtype=torch.bool))
    for t, value in enumerate(values[1:], start=1):
        stacked = history.push(frame(value), not_started)
        seen = [values[max(t - stride * (k - 1 - j), 0)] for j in range(k)]  # before step 0: the first image
        assert [int(stacked[0, 3 * j, 0, 0]) for j in range(k)] == seen
    restored = FrameHistory(k, frame(0), stride)
    assert torch.equal(restored.restore(history.recent.clone()), history.stacked)
    with pytest.raises(ValueError, match="frame stride"):
        FrameHistory(2, frame(0), 0)


def test_frame_stacked_policy_trains_resumes_and_evaluates(tmp_path):
    from monopick.cli import main as cli
    from monopick.train import load_checkpoint, train

    argv = ["--preset", "cpu-smoke", "--quiet", "--num-envs", "2", "--image-size", "32", "--ppo-frame-stack", "2"]
    straight = train([*argv, "--iterations", "2", "--out", str(tmp_path / "a")])
    train([*argv, "--iterations", "1", "--out", str(tmp_path / "b")])
    resumed = train([*argv, "--iterations", "2", "--out", str(tmp_path / "b"), "--resume"])
    a = load_checkpoint(straight / "checkpoint.pt")["ppo"]["model"]
    b = load_checkpoint(resumed / "checkpoint.pt")["ppo"]["model"]
    assert all(torch.equal(a[key], b[key]) for key in a)
    assert a["actor_encoder.convs.0.weight"].shape[1] == 6  # two RGB images in
    out = tmp_path / "eval"
    common = ["--episodes", "2", "--num-envs", "2", "--device", "cpu", "--quiet", "--image-size", "32"]
    assert cli(["eval", "--policy", str(straight / "policy.pt"), *common, "--out", str(out)]) == 0
