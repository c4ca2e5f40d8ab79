"""Image augmentation for the pixel policy's updates (DrQ / RAD style), applied to the learner's minibatch images
only, on their device: the labels (DAgger's teacher reads the state) and the stored rollout stay as they were.

:func:`augment_images` draws, per image: a shift of up to ``shift`` pixels (replicate padding), a rotation of up to
``rotate_deg`` about the image centre and a zoom in ``[1 - zoom, 1 + zoom]`` (one bilinear resampling for both),
a brightness gain in ``[1 - brightness, 1 + brightness]``, a contrast about the image mean in
``[1 - contrast, 1 + contrast]``, a gain per colour channel in ``[1 - color, 1 + color]``, and Gaussian pixel noise
of standard deviation ``noise`` (in grey levels of 255). Every strength 0 returns the images unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class Augmentation:
    """Strengths of each augmentation (module doc); 0 turns one off."""

    shift: int = 0
    rotate_deg: float = 0.0
    zoom: float = 0.0
    brightness: float = 0.0
    contrast: float = 0.0
    color: float = 0.0
    noise: float = 0.0

    @property
    def active(self) -> bool:
        return any(getattr(self, name) for name in self.__dataclass_fields__)


def random_shift(images: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
    """Translate each image of ``images`` (B, C, H, W) by its own random offset in [-shift, shift] pixels along
    each axis, filling with the edge pixels (the random-shift augmentation of DrQ / RAD). Same dtype out."""
    if shift <= 0:
        return images
    b, _, h, w = images.shape
    padded = nn.functional.pad(images.float(), (shift, shift, shift, shift), mode="replicate")
    offsets = torch.randint(0, 2 * shift + 1, (2, b), generator=generator, device=images.device)
    rows = offsets[0, :, None] + torch.arange(h, device=images.device)
    cols = offsets[1, :, None] + torch.arange(w, device=images.device)
    batch = torch.arange(b, device=images.device)[:, None, None]
    shifted = padded.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]]  # (B, H, W, C)
    return shifted.permute(0, 3, 1, 2).to(images.dtype).contiguous()


def _uniform(b: int, half_width: float, like: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """(B,) draws in [1 - half_width, 1 + half_width]."""
    return 1.0 + half_width * (2.0 * torch.rand(b, generator=generator, device=like.device) - 1.0)


def _rotate_and_zoom(images: torch.Tensor, aug: Augmentation, generator: torch.Generator) -> torch.Tensor:
    b = images.shape[0]
    angle = math.radians(aug.rotate_deg) * (2.0 * torch.rand(b, generator=generator, device=images.device) - 1.0)
    scale = 1.0 / _uniform(b, aug.zoom, images, generator)  # sampling a smaller area enlarges the content
    cos, sin = torch.cos(angle) * scale, torch.sin(angle) * scale
    zero = torch.zeros_like(cos)
    theta = torch.stack([torch.stack([cos, -sin, zero], -1), torch.stack([sin, cos, zero], -1)], 1)  # (B, 2, 3)
    grid = nn.functional.affine_grid(theta, list(images.shape), align_corners=False)
    return nn.functional.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)


def augment_images(images: torch.Tensor, aug: Augmentation, generator: torch.Generator) -> torch.Tensor:
    """``images`` (B, C, H, W), uint8 or float in [0, 255], augmented per image (module doc); same dtype out."""
    if not aug.active:
        return images
    out = random_shift(images, aug.shift, generator).float()
    b = out.shape[0]
    if aug.rotate_deg > 0 or aug.zoom > 0:
        out = _rotate_and_zoom(out, aug, generator)
    if aug.contrast > 0:
        mean = out.mean(dim=(1, 2, 3), keepdim=True)
        out = mean + (out - mean) * _uniform(b, aug.contrast, out, generator)[:, None, None, None]
    if aug.brightness > 0:
        out = out * _uniform(b, aug.brightness, out, generator)[:, None, None, None]
    if aug.color > 0:
        gains = _uniform(b * out.shape[1], aug.color, out, generator).view(b, -1, 1, 1)
        out = out * gains
    if aug.noise > 0:
        out = out + aug.noise * torch.randn(out.shape, generator=generator, device=out.device)
    out = out.clamp(0.0, 255.0)
    return out.round().to(images.dtype) if not images.dtype.is_floating_point else out.to(images.dtype)
