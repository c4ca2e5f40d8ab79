"""Image augmentation for the pixel policy's updates (DrQ / RAD style), applied to the learner's minibatch images
only, on their device: the labels (DAgger's teacher reads the state) and the stored rollout stay as they were.

:func:`augment_images` draws, per image: a shift of up to ``shift`` pixels along each axis (uniform, sub-pixel;
edges replicated), a rotation of up to ``rotate_deg`` about the image centre and a zoom in ``[1 - zoom, 1 + zoom]``
(one bilinear resampling for the three), a brightness gain in ``[1 - brightness, 1 + brightness]``, a contrast about
the image mean in ``[1 - contrast, 1 + contrast]``, a gain per colour channel in ``[1 - color, 1 + color]`` (the
same for each stacked frame), and Gaussian pixel noise of standard deviation ``noise`` (in grey levels of 255),
independent per frame. With ``share`` < 1 only the first ``round(share * B)`` images are augmented and the others
copied as they are (a minibatch drawn at random makes them a random subset): a fine-tuned student keeps seeing the
plain images it was precise on beside the augmented ones. Every strength 0 returns the images unchanged. Images
rendered with a margin (``EnvConfig.image_margin``) come out as their centre ``size`` square, and the shifts,
rotations and zooms cut their views from the whole render (RAD's crops: a view zoomed out or turned shows what the
camera sees beyond the bare image's edges, where a warp of the bare image repeats its edge's pixels). The
geometric transforms are one bilinear resampling and the photometric ones one affine map per channel: on a CPU
this is most of a DAgger update's time.

:class:`EpisodeWarp` is the rollouts' side: one shift, rotation and zoom per env, drawn when its episode begins and
held until it ends, on the images the policy acts on (and the rollout stores).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import torch
from torch import nn


def centre_crop(images: torch.Tensor, size: int) -> torch.Tensor:
    """The centre ``size`` x ``size`` square of ``images`` (..., S, S) (a view; ``images`` itself when S == size).
    ``ValueError`` when S < size or S - size is odd (no centre square)."""
    side = images.shape[-1]
    if side == size:
        return images
    if side < size or (side - size) % 2 or images.shape[-2] != side:
        raise ValueError(
            f"images of {tuple(images.shape[-2:])} px have no centre {size} x {size} square: expected {size} px, or "
            f"{size} + 2 x a margin (EnvConfig.image_margin) on both sides"
        )
    margin = (side - size) // 2
    return images[..., margin : margin + size, margin : margin + size]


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

    @property
    def moves_images(self) -> bool:
        """Whether any geometric strength (shift, rotation, zoom) is on."""
        return self.shift > 0 or self.rotate_deg > 0 or self.zoom > 0

    def with_geometry_scaled(self, scale: float) -> Augmentation:
        """The same with shift, rotation and zoom at ``scale`` (0..1) of their strengths (DAgger's widening
        schedule); the photometric ones unchanged."""
        return replace(self, shift=self.shift * scale, rotate_deg=self.rotate_deg * scale, zoom=self.zoom * scale)


def _uniform(b: int, half_width: float, device: torch.device, generator: torch.Generator) -> torch.Tensor:
    """(B,) draws in [1 - half_width, 1 + half_width]."""
    return 1.0 + half_width * (2.0 * torch.rand(b, generator=generator, device=device) - 1.0)


def _draw_warps(
    b: int, h: int, w: int, aug: Augmentation, generator: torch.Generator, device, crop: float = 1.0
) -> torch.Tensor:
    """(B, 2, 3) affine maps of ``affine_grid`` for a shift, rotation and zoom per image of H x W pixels (those of
    the input), for an output of ``crop`` times the input's side about its centre."""
    angle = math.radians(aug.rotate_deg) * (2.0 * torch.rand(b, generator=generator, device=device) - 1.0)
    scale = crop / _uniform(b, aug.zoom, device, generator)
    shift = aug.shift * (2.0 * torch.rand(2, b, generator=generator, device=device) - 1.0)
    cos, sin = torch.cos(angle) * scale, torch.sin(angle) * scale  # sampling a smaller area enlarges the content
    # affine_grid's coordinates span [-1, 1] over the image: one pixel is 2 / W across, 2 / H down
    row_x = torch.stack([cos, -sin, 2.0 * shift[1] / w], -1)
    row_y = torch.stack([sin, cos, 2.0 * shift[0] / h], -1)
    return torch.stack([row_x, row_y], 1)


def _warp(images: torch.Tensor, warps: torch.Tensor, size: int | None = None) -> torch.Tensor:
    """Float ``images`` (B, C, H, W) resampled through ``warps`` (B, 2, 3) to ``size`` x ``size`` (None: H x W),
    bilinear, edges replicated (a camera turned a little on its mount sees about this; DrQ's padded random crop is
    the whole-pixel shift)."""
    b, _, h, w = images.shape
    out_h, out_w = (h, w) if size is None else (size, size)
    grid = nn.functional.affine_grid(warps, [b, 1, out_h, out_w], align_corners=False)
    return nn.functional.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)


def _resample(images: torch.Tensor, aug: Augmentation, generator: torch.Generator, size: int) -> torch.Tensor:
    """Shift, rotation and zoom of float ``images`` (B, C, S, S) in one bilinear resampling, a draw per image, to
    the centre ``size`` square's views."""
    b, _, h, w = images.shape
    return _warp(images, _draw_warps(b, h, w, aug, generator, images.device, crop=size / w), size)


def _colour_gains(b: int, channels: int, aug: Augmentation, like: torch.Tensor, generator: torch.Generator):
    """(B, C) gain of each image's channels: brightness per image times a gain per colour, the same colour gain for
    every stacked frame (channels ``3k + i`` are colour ``i`` of frame ``k``)."""
    gain = torch.ones(b, channels, device=like.device)
    if aug.brightness > 0:
        gain = gain * _uniform(b, aug.brightness, like.device, generator)[:, None]
    if aug.color > 0:
        colours = 3 if channels % 3 == 0 else channels
        per_colour = _uniform(b * colours, aug.color, like.device, generator).view(b, colours)
        gain = gain * per_colour.repeat(1, channels // colours)
    return gain


def augment_images(
    images: torch.Tensor, aug: Augmentation, generator: torch.Generator, size: int | None = None
) -> torch.Tensor:
    """``images`` (B, C, S, S), uint8 or float in [0, 255], augmented per image (module doc); same dtype out, of
    ``size`` x ``size`` (None: S), views of the centre ``size`` square (S - size: twice the render's margin)."""
    size = images.shape[-1] if size is None else size
    if not aug.active:
        return centre_crop(images, size)
    if aug.share < 1.0:
        count = round(aug.share * images.shape[0])
        out = centre_crop(images, size).clone()
        if count:
            out[:count] = augment_images(images[:count], replace(aug, share=1.0), generator, size)
        return out
    b, channels = images.shape[:2]
    if aug.moves_images:
        out = _resample(images.float(), aug, generator, size)
    else:  # a copy: the steps below work in place, and the caller's images must stay as they were
        out = centre_crop(images, size).to(torch.float32, copy=True)
    if aug.contrast > 0 or aug.brightness > 0 or aug.color > 0:
        # contrast about the image mean, then the gains, as one affine map per (image, channel): c x + (1 - c) m
        gain = _colour_gains(b, channels, aug, out, generator)
        offset = torch.zeros_like(gain)
        if aug.contrast > 0:
            contrast = _uniform(b, aug.contrast, out.device, generator)[:, None]
            offset = (1.0 - contrast) * out.mean(dim=(1, 2, 3))[:, None] * gain
            gain = gain * contrast
        out = torch.addcmul(offset[:, :, None, None], out, gain[:, :, None, None])
    if aug.noise > 0:
        out.add_(torch.randn(out.shape, generator=generator, device=out.device), alpha=aug.noise)
    out = out.clamp_(0.0, 255.0)
    return out.round_().to(images.dtype) if not images.dtype.is_floating_point else out.to(images.dtype)


class EpisodeWarp:
    """A shift, rotation and zoom drawn per env at the start of each episode and held until it ends, applied to the
    rollouts' ``obs["rgb"]`` before the policy reads it (PPO and DAgger alike): the closed loop the policy acts in
    sees a camera looking a little aside for a whole episode, as a camera turned on its mount does, where
    :func:`augment_images` shows the update each image moved on its own. The policy acts on and is fitted on the
    warped images (they are what the rollout stores), so PPO's ratios stay exact. ``aug``'s photometric strengths
    are not used; ``aug.share`` is the chance that an episode draws a warp, the others seeing the images as
    rendered. Every step is on the envs' device, without a host sync.

    Args:
        num_envs: N.
        aug: the strengths (``UpdateConfig.episode_warp``); inactive geometry turns the whole thing off.
        seed: of the draws' generator.
        device: the envs' device.
    """

    def __init__(self, num_envs: int, aug: Augmentation, seed: int, device: torch.device | str) -> None:
        self.aug = aug
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(int(seed))
        self.warps = torch.zeros(num_envs, 2, 3, device=self.device)
        self.warped = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        """(N,) whether each env's episode draws a warp (``aug.share``); the others' images pass unchanged."""

    @property
    def active(self) -> bool:
        return self.aug.moves_images

    def observe(self, obs: Mapping[str, torch.Tensor], began: torch.Tensor | None) -> Mapping[str, torch.Tensor]:
        """``obs`` with its ``"rgb"`` (N, C, H, W) warped per env; ``began`` bool (N,): the envs whose ``obs`` is
        the first of a new episode, which draw a new warp first (None: every env, as after ``env.reset()``). An
        inactive warp, or an ``obs`` without images, is returned as it is."""
        if not self.active or "rgb" not in obs:
            return obs
        n, _, h, w = obs["rgb"].shape
        if began is None:
            began = torch.ones(n, dtype=torch.bool, device=self.device)
        warps = _draw_warps(n, h, w, self.aug, self.generator, self.device)
        draws = torch.rand(n, generator=self.generator, device=self.device) < self.aug.share
        self.warps = torch.where(began[:, None, None], warps, self.warps)
        self.warped = torch.where(began, draws, self.warped)
        return self.apply(obs)

    def apply(self, obs: Mapping[str, torch.Tensor]) -> Mapping[str, torch.Tensor]:
        """``obs`` warped by the warps the episodes already hold, drawing nothing (an observation restored from a
        checkpoint, whose episodes go on); as :meth:`observe` for an inactive warp or an ``obs`` without images."""
        if not self.active or "rgb" not in obs:
            return obs
        images = obs["rgb"]
        out = _warp(images.float(), self.warps)
        out = out.round_().clamp_(0.0, 255.0).to(images.dtype) if not images.dtype.is_floating_point else out
        return dict(obs, rgb=torch.where(self.warped[:, None, None, None], out, images))

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The episodes' warps and the generator, for an exact resume."""
        return {"warps": self.warps, "warped": self.warped, "generator": self.generator.get_state()}

    def load_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        self.warps = state["warps"].to(self.device).clone()
        self.warped = state["warped"].to(self.device).clone()
        self.generator.set_state(torch.as_tensor(state["generator"]).cpu())
