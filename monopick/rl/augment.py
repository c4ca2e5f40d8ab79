"""Image augmentation for the pixel policy's updates."""

from __future__ import annotations

import torch
from torch import nn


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
