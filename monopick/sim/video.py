"""Episode videos: every env's eye-in-hand camera, tiled, beside a third-person view of a grid of worlds.

Each frame is the mosaic of all N eye-in-hand images (the newest of a frame stack) on the left and, on the right,
the first ``worlds`` worlds seen from beside the table (robot, table, cubes: the paper's Figures 1 and 4), rendered
by our ray caster. Frames are taken every ``round(1 / (policy_dt * fps))`` steps, so the video plays in real time.
``.mp4`` files stream through imageio and PyAV (H.264); ``.gif`` files (for a README) are written when the video is
closed, so keep those short.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

import numpy as np
import torch
from PIL import Image

from ..render.camera import ThirdPersonView
from ..render.viz import mosaic
from .env import PickPlaceEnv

SUFFIXES = (".mp4", ".gif")
Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]


class EpisodeVideo:
    """Writes the frames of ``env``'s observations to ``path`` (module doc).

    Args:
        env: the env whose ``obs`` are given to :meth:`add` (a frame stack's newest image is shown).
        path: ``.mp4`` or ``.gif``.
        worlds: how many worlds the third-person grid shows (the first ones).
        size: side of each third-person view [px].
        fps: frames per second of the video.
        steps: record the first this many env steps, then ignore :meth:`add` (``None``: all of them).
    """

    def __init__(
        self, env: PickPlaceEnv, path: str | Path, worlds: int = 16, size: int = 96, fps: int = 30,
        steps: int | None = None,
    ) -> None:  # fmt: skip
        self.path = Path(path)
        if self.path.suffix.lower() not in SUFFIXES:
            raise ValueError(f"video file {self.path} must end in one of {SUFFIXES}")
        if worlds < 1 or size < 8 or fps < 1:
            raise ValueError(f"video needs worlds >= 1, size >= 8 and fps >= 1, got {worlds}, {size}, {fps}")
        self.env, self.fps, self.max_steps = env, fps, steps
        self.stride = max(1, round(1.0 / (env.cfg.policy_dt * fps)))
        self.third = ThirdPersonView(env.model, env.cfg.scene.table_center, min(worlds, env.num_envs), size)
        self.steps = 0
        self.frames = 0
        self._gif: list[Image.Image] = []
        self._writer = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.suffix.lower() == ".mp4":
            try:
                import imageio.v3 as iio  # optional dependency: monopick[video]
            except ImportError as error:
                needs = "needs imageio and PyAV: pip install 'monopick[video]'"
                raise ValueError(f"writing {self.path} {needs}") from error
            self._writer = iio.imopen(self.path, "w", plugin="pyav")
            self._writer.init_video_stream("libx264", fps=fps)

    def add(self, obs: dict[str, torch.Tensor]) -> None:
        """Take the frame of ``obs`` (every ``stride``-th call): the env's state is rendered as it is now."""
        self.steps += 1
        if (self.steps - 1) % self.stride or (self.max_steps is not None and self.steps > self.max_steps):
            return
        side = mosaic(self.third.render(self.env.state)).permute(2, 0, 1)
        eye = mosaic(obs["rgb"][:, -3:]).permute(2, 0, 1)
        scale = max(1, round(side.shape[1] / eye.shape[1]))
        eye = eye.repeat_interleave(scale, dim=1).repeat_interleave(scale, dim=2)  # nearest-neighbour upscale
        gap = 4
        height, width = max(eye.shape[1], side.shape[1]), eye.shape[2] + gap + side.shape[2]
        frame = torch.zeros(3, height + height % 2, width + width % 2, dtype=torch.uint8, device=eye.device)
        frame[:, : eye.shape[1], : eye.shape[2]] = eye  # libx264 wants even sides: the padding stays black
        frame[:, : side.shape[1], eye.shape[2] + gap : width] = side
        picture = np.ascontiguousarray(frame.permute(1, 2, 0).cpu().numpy())
        if self._writer is not None:
            self._writer.write_frame(picture)
        else:
            self._gif.append(Image.fromarray(picture))
        self.frames += 1

    def wrap(self, policy: Policy) -> Policy:
        """``policy`` that adds every observation it is asked about to the video first."""

        def recorded(obs: dict[str, torch.Tensor]) -> torch.Tensor:
            self.add(obs)
            return policy(obs)

        return recorded

    def close(self) -> Path:
        """Finish the file; returns its path."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        elif self._gif:
            duration = math.ceil(1000 / self.fps)
            self._gif[0].save(self.path, save_all=True, append_images=self._gif[1:], duration=duration, loop=0)
            self._gif = []
        return self.path

    def __enter__(self) -> EpisodeVideo:
        return self

    def __exit__(self, kind: type | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self.close()


class WatchClips:
    """``env`` that writes ``folder/clip_<step>.mp4``, the next ``seconds`` of its steps, every ``every`` env steps
    (``monopick train --watch EVERY --watch-video``); everything else passes through to ``env``."""

    def __init__(self, env: PickPlaceEnv, every: int, folder: str | Path, seconds: float = 2.0) -> None:
        self.env, self.every, self.folder = env, int(every), Path(folder)
        self.clip_steps = max(1, round(seconds / env.cfg.policy_dt))
        self.count = 0
        self.video: EpisodeVideo | None = None

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def reset(self) -> dict[str, torch.Tensor]:
        return self.env.reset()

    def step(self, actions: torch.Tensor):
        out = self.env.step(actions)
        self.count += 1
        if self.video is None and self.count % self.every == 0:
            self.video = EpisodeVideo(self.env, self.folder / f"clip_{self.count:07d}.mp4", steps=self.clip_steps)
        if self.video is not None:
            self.video.add(out[0])
            if self.video.steps >= self.clip_steps:
                self.video.close()
                self.video = None
        return out
