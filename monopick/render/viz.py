"""Watching every sub-environment: all eye-in-hand images tiled into one mosaic, built on the device."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from PIL import Image


def mosaic(rgb: torch.Tensor, columns: int | None = None, border: int = 1) -> torch.Tensor:
    """Tile N images into one, on their device, with no loop over envs.

    Args:
        rgb: uint8 (N, 3, H, W).
        columns: tiles per row; default the smallest square grid.
        border: pixels of black between tiles.

    Returns:
        uint8 (rows * (H + border) - border, columns * (W + border) - border, 3), row-major env order.
    """
    if rgb.ndim != 4 or rgb.shape[1] != 3 or rgb.dtype != torch.uint8:
        raise ValueError(f"mosaic expects uint8 (N, 3, H, W), got {rgb.dtype} {tuple(rgb.shape)}")
    n, _, h, w = rgb.shape
    columns = columns or math.ceil(math.sqrt(n))
    rows = math.ceil(n / columns)
    tiles = torch.zeros(rows * columns, 3, h + border, w + border, dtype=torch.uint8, device=rgb.device)
    tiles[:n, :, :h, :w] = rgb
    grid = tiles.view(rows, columns, 3, h + border, w + border).permute(0, 3, 1, 4, 2)
    grid = grid.reshape(rows * (h + border), columns * (w + border), 3)
    return grid[: grid.shape[0] - border, : grid.shape[1] - border]


def save_png(image: torch.Tensor, path: str | Path, scale: int = 1) -> Path:
    """Write an (H, W, 3) uint8 image to ``path`` (parents created), nearest-neighbour upscaled ``scale`` times."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    array = np.ascontiguousarray(image.detach().cpu().numpy())
    picture = Image.fromarray(array)
    if scale > 1:
        picture = picture.resize((array.shape[1] * scale, array.shape[0] * scale), Image.NEAREST)
    picture.save(path)
    return path
