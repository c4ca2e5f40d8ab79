"""Image augmentation for the pixel policy's updates (DrQ / RAD style), applied to the learner's minibatch images
only, on their device: the labels (DAgger's teacher reads the state) and the stored rollout stay as they were.

:func:`augment_images` draws, per image: a shift of up to ``shift`` pixels along each axis (uniform, sub-pixel;
edges replicated), a rotation of up to ``rotate_deg`` about the image centre and a zoom in ``[1 - zoom, 1 + zoom]``
(one bilinear resampling for the three), a brightness gain in ``[1 - brightness, 1 + brightness]``, a contrast about
the image mean in ``[1 - contrast, 1 + contrast]``, a gain per colour channel in ``[1 - color, 1 + color]`` (the
same for each stacked frame), and Gaussian pixel noise of standard deviation ``noise`` (in grey levels of 255),
independent per frame. With ``share`` < 1 only the first ``round(share * B)`` images are augmented and the others
copied as they are (a minibatch drawn at random makes them a random subset): a fine-tuned student keeps seeing the
plain images it was precise on beside the augmented ones. Every strength 0 returns the images unchanged. The
geometric transforms are one bilinear resampling and the photometric ones one affine map per channel: on a CPU
this is most of a DAgger update's time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import nn


@dataclass(frozen=True)
class Augmentation:
    """Strengths of each augmentation (module doc); 0 turns one off."""

    shift: float = 0.0
    rotate_deg: float = 0.0
    zoom: float = 0.0
    brightness: float = 0.0
    contrast: float = 0.0
    color: float = 0.0
    noise: float = 0.0
    share: float = 1.0
    """Share of a batch's images augmented (module doc), in (0, 1]."""

    @property
    def active(self) -> bool:
        return any(getattr(self, name) for name in self.__dataclass_fields__ if name != "share")

    def with_geometry_scaled(self, scale: float) -> Augmentation:
        """The same with shift, rotation and zoom at ``scale`` (0..1) of their strengths (DAgger's widening
        schedule); the photometric ones unchanged."""
        return replace(self, shift=self.shift * scale, rotate_deg=self.rotate_deg * scale, zoom=self.zoom * scale)


def _uniform(b: int, half_width: float, like: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """(B,) draws in [1 - half_width, 1 + half_width]."""
    return 1.0 + half_width * (2.0 * torch.rand(b, generator=generator, device=like.device) - 1.0)


def _resample(images: torch.Tensor, aug: Augmentation, generator: torch.Generator) -> torch.Tensor:
    """Shift, rotation and zoom of float ``images`` (B, C, H, W) in one bilinear resampling, edges replicated (a
    camera turned a little on its mount sees about this; DrQ's padded random crop is the whole-pixel shift)."""
    b, _, h, w = images.shape
    device = images.device
    angle = math.radians(aug.rotate_deg) * (2.0 * torch.rand(b, generator=generator, device=device) - 1.0)
    scale = 1.0 / _uniform(b, aug.zoom, images, generator)  # sampling a smaller area enlarges the content
    shift = aug.shift * (2.0 * torch.rand(2, b, generator=generator, device=device) - 1.0)
    cos, sin = torch.cos(angle) * scale, torch.sin(angle) * scale
    # affine_grid's coordinates span [-1, 1] over the image: one pixel is 2 / W across, 2 / H down
    row_x = torch.stack([cos, -sin, 2.0 * shift[1] / w], -1)
    row_y = torch.stack([sin, cos, 2.0 * shift[0] / h], -1)
    grid = nn.functional.affine_grid(torch.stack([row_x, row_y], 1), [b, 1, h, w], align_corners=False)
    return nn.functional.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)


def _colour_gains(b: int, channels: int, aug: Augmentation, like: torch.Tensor, generator: torch.Generator):
    """(B, C) gain of each image's channels: brightness per image times a gain per colour, the same colour gain for
    every stacked frame (channels ``3k + i`` are colour ``i`` of frame ``k``)."""
    gain = torch.ones(b, channels, device=like.device)
    if aug.brightness > 0:
        gain = gain * _uniform(b, aug.brightness, like, generator)[:, None]
    if aug.color > 0:
        colours = 3 if channels % 3 == 0 else channels
        per_colour = _uniform(b * colours, aug.color, like, generator).view(b, colours)
        gain = gain * per_colour.repeat(1, channels // colours)
    return gain


def augment_images(images: torch.Tensor, aug: Augmentation, generator: torch.Generator) -> torch.Tensor:
    """``images`` (B, C, H, W), uint8 or float in [0, 255], augmented per image (module doc); same dtype out."""
    if not aug.active:
        return images
    if aug.share < 1.0:
        count = round(aug.share * images.shape[0])
        out = images.clone()
        if count:
            out[:count] = augment_images(images[:count], replace(aug, share=1.0), generator)
        return out
    b, channels = images.shape[:2]
    if aug.shift > 0 or aug.rotate_deg > 0 or aug.zoom > 0:
        out = _resample(images.float(), aug, generator)
    else:  # a copy: the steps below work in place, and the caller's images must stay as they were
        out = images.to(torch.float32, copy=True)
    if aug.contrast > 0 or aug.brightness > 0 or aug.color > 0:
        # contrast about the image mean, then the gains, as one affine map per (image, channel): c x + (1 - c) m
        gain = _colour_gains(b, channels, aug, out, generator)
        offset = torch.zeros_like(gain)
        if aug.contrast > 0:
            contrast = _uniform(b, aug.contrast, out, generator)[:, None]
            offset = (1.0 - contrast) * out.mean(dim=(1, 2, 3))[:, None] * gain
            gain = gain * contrast
        out = torch.addcmul(offset[:, :, None, None], out, gain[:, :, None, None])
    if aug.noise > 0:
        out.add_(torch.randn(out.shape, generator=generator, device=out.device), alpha=aug.noise)
    out = out.clamp_(0.0, 255.0)
    return out.round_().to(images.dtype) if not images.dtype.is_floating_point else out.to(images.dtype)
