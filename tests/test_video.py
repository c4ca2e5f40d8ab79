"""Episode videos: demo, eval and train write them; each frame is the camera mosaic beside the third-person grid."""

import imageio.v3 as iio
import numpy as np
import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.cli import main as cli
from monopick.render.viz import mosaic
from monopick.sim.video import EpisodeVideo
from monopick.training.expert import ScriptedExpert


def test_frames_show_the_camera_mosaic_beside_the_third_person_grid(tmp_path):
    env = PickPlaceEnv(EnvConfig(num_envs=3, device="cpu", seed=2, image_size=32, episode_length=40))
    expert = ScriptedExpert(env)
    obs = env.reset()
    shown = []
    with EpisodeVideo(env, tmp_path / "clip.mp4", worlds=2, size=48, fps=30) as video:
        for step in range(12):
            video.add(obs)
            if step % video.stride == 0:
                shown.append(mosaic(obs["rgb"]).clone())
            obs, *_ = env.step(expert(obs))
    frames = iio.imread(tmp_path / "clip.mp4", plugin="pyav")
    assert video.stride == 2 and frames.shape[0] == len(shown) == 6
    assert frames.shape[1] % 2 == 0 and frames.shape[2] % 2 == 0  # H.264 needs even sides
    eye = shown[-1].numpy()  # 65 x 65 mosaic (2 x 2 tiles of 32 px), drawn at the scale of the 48 px grid: x 1
    decoded = frames[-1, : eye.shape[0], : eye.shape[1]].astype(int)
    assert np.abs(decoded - eye).mean() < 8  # lossy H.264, but the same picture
    side = frames[:, : 2 * 48 + 1, eye.shape[1] + 4 :]
    assert side.std() > 10 and np.abs(side[0].astype(int) - side[-1]).mean() > 0.2  # the arm moves in the grid


def test_videos_and_failure_gifs_show_the_same_third_person_view(tmp_path):
    from monopick.evaluate import FailureRecorder

    env = PickPlaceEnv(EnvConfig(num_envs=3, device="cpu", seed=4, image_size=24))
    obs, expert = env.reset(), ScriptedExpert(env)
    for _ in range(5):
        obs, *_ = env.step(expert(obs))
    grid = EpisodeVideo(env, tmp_path / "clip.gif", worlds=2, size=24).third.render(env.state)
    side = FailureRecorder(env, tmp_path).side_view.render(env.state)
    assert grid.shape == (2, 3, 24, 24) and side.shape == (3, 3, 24, 24)
    assert torch.equal(grid, side[:2]) and grid.float().std() > 10


def test_demo_eval_and_train_write_videos(tmp_path, capsys):
    common = ["--device", "cpu", "--quiet", "--num-envs", "2", "--image-size", "32"]
    assert cli(["demo", *common, "--episode-length", "8", "--video", str(tmp_path / "demo.gif"),
                "--out", str(tmp_path / "d"), "--json"]) == 0  # fmt: skip
    assert '"video":' in capsys.readouterr().out and (tmp_path / "demo.gif").stat().st_size > 1000
    evaluate = ["eval", *common, "--episodes", "2", "--policy", "expert", "--policy", "zero", "--video-steps", "10"]
    assert cli([*evaluate, "--video", str(tmp_path / "ev.mp4"), "--out", str(tmp_path / "e")]) == 0
    for name in ("ev_0_expert.mp4", "ev_1_zero.mp4"):
        assert iio.imread(tmp_path / name, plugin="pyav").shape[0] == 5  # 10 steps at 30 fps
    from monopick.train import train

    run = train(["--preset", "cpu-smoke", *common[:3], "--num-envs", "2", "--image-size", "32", "--iterations", "3",
                 "--watch", "8", "--watch-video", "--out", str(tmp_path / "run")])  # fmt: skip
    clips = sorted((run / "watch").glob("clip_*.mp4"))
    assert clips and not list((run / "watch").glob("*.png"))


def test_a_video_file_needs_a_known_suffix(tmp_path, capsys):
    env = PickPlaceEnv(EnvConfig(num_envs=1, device="cpu", image_size=16))
    with pytest.raises(ValueError, match=r"\.mp4"):
        EpisodeVideo(env, tmp_path / "clip.avi")
    argv = ["demo", "--device", "cpu", "--num-envs", "1", "--quiet", "--video", str(tmp_path / "x.webm")]
    assert cli(argv) == 2 and ".mp4" in capsys.readouterr().err
