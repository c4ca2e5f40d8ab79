"""The learner-side image augmentation (monopick.rl.augment): nothing at strength 0, shapes, dtypes and device kept,
the stored images left alone, and each transform doing what its setting says."""

import math

import pytest
import torch

from monopick.rl.augment import Augmentation, augment_images
from monopick.rl.config import ConfigError, UpdateConfig

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def images(rng, device, dtype=torch.uint8, b=16, size=24):
    return torch.as_tensor(rng.integers(0, 256, size=(b, 3, size, size)), dtype=dtype, device=device)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_zero_strength_changes_nothing_and_any_strength_keeps_shape_dtype_device_and_the_input(rng, device, dtype):
    x = images(rng, device, dtype)
    generator = torch.Generator(device=device).manual_seed(int(rng.integers(1 << 31)))
    assert augment_images(x, Augmentation(), generator) is x
    before = x.clone()
    strong = Augmentation(shift=3, rotate_deg=10, zoom=0.1, brightness=0.3, contrast=0.3, color=0.2, noise=5.0)
    for alone in ("shift", "rotate_deg", "zoom", "brightness", "contrast", "color", "noise"):
        augment_images(x, Augmentation(**{alone: getattr(strong, alone)}), generator)
        assert torch.equal(x, before), alone  # the rollout's / DAgger buffer's images are not touched
    y = augment_images(x, strong, generator)
    assert y.shape == x.shape and y.dtype == x.dtype and y.device == x.device
    assert torch.equal(x, before)
    assert (y.float() - x.float()).abs().mean() > 5.0 and float(y.min()) >= 0.0 and float(y.max()) <= 255.0


def test_each_transform_does_what_its_setting_says(rng):
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    flat = torch.full((64, 3, 16, 16), 100.0)
    b = float(rng.uniform(0.1, 0.4))
    bright = augment_images(flat, Augmentation(brightness=b), generator)
    per_image = bright.flatten(1)
    assert torch.allclose(per_image, per_image[:, :1].expand_as(per_image))  # one gain per image
    assert per_image.min() >= 100 * (1 - b) - 1e-3 and per_image.max() <= 100 * (1 + b) + 1e-3
    assert per_image.std() > 100 * b / 4  # the gains spread over the range
    color = augment_images(flat, Augmentation(color=0.2), generator)
    assert not torch.allclose(color[:, 0], color[:, 1])  # a gain per channel
    contrast = augment_images(flat, Augmentation(contrast=0.5), generator)
    assert torch.allclose(contrast, flat)  # a flat image has no contrast to change
    sigma = float(rng.uniform(2.0, 8.0))
    noisy = augment_images(flat, Augmentation(noise=sigma), generator)
    assert abs((noisy - flat).std().item() - sigma) < 0.05 * sigma
    # a zoom about the centre: a centred square grows by the zoom factor
    square = torch.zeros(8, 1, 33, 33)
    square[:, :, 12:21, 12:21] = 255.0
    zoom = float(rng.uniform(0.1, 0.3))
    zoomed = augment_images(square, Augmentation(zoom=zoom), generator)
    side = (zoomed > 127).float().sum(dim=(1, 2, 3)).sqrt()
    assert side.min() >= 9 * (1 - zoom) - 1.5 and side.max() <= 9 * (1 + zoom) + 1.5 and side.std() > 0
    # a rotation keeps the centre and moves an off-centre dot along its circle
    dot = torch.zeros(32, 1, 41, 41)
    dot[:, :, 20, 30] = 255.0  # 10 px right of the centre
    turned = augment_images(dot, Augmentation(rotate_deg=20.0), generator)
    rows, cols = torch.meshgrid(torch.arange(41.0), torch.arange(41.0), indexing="ij")
    weight = turned[:, 0] / turned[:, 0].sum(dim=(1, 2), keepdim=True)
    r, c = (weight * rows).sum(dim=(1, 2)) - 20, (weight * cols).sum(dim=(1, 2)) - 20
    angle = torch.atan2(r, c).abs()
    assert (torch.hypot(r, c) - 10).abs().max() < 1.0 and angle.max() <= math.radians(20) + 0.05
    assert angle.max() > math.radians(5)


def test_a_shift_alone_is_a_crop_of_the_edge_padded_image_per_sample(rng):
    """DrQ's random shift: each output is exactly one of the (2s + 1)^2 crops of its image padded with its edge
    pixels, and the offsets differ between images."""
    b, s = 12, 2
    x = torch.as_tensor(rng.integers(0, 256, size=(b, 6, 9, 11)), dtype=torch.uint8)
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    shifted = augment_images(x, Augmentation(shift=s), generator)
    padded = torch.nn.functional.pad(x.float(), (s, s, s, s), mode="replicate").to(torch.uint8)
    offsets = []
    for i in range(b):
        found = [(dy, dx) for dy in range(2 * s + 1) for dx in range(2 * s + 1)
                 if torch.equal(shifted[i], padded[i, :, dy : dy + 9, dx : dx + 11])]  # fmt: skip
        assert len(found) == 1, (i, found)
        offsets.append(found[0])
    assert len(set(offsets)) > 1


def test_colour_gains_are_the_same_for_every_stacked_frame(rng):
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    flat = torch.full((32, 6, 8, 8), 100.0)  # two stacked RGB frames
    out = augment_images(flat, Augmentation(color=0.3, brightness=0.2, contrast=0.2), generator)
    assert torch.allclose(out[:, :3], out[:, 3:]) and not torch.allclose(out[:, 0], out[:, 1])


def test_strengths_are_learner_settings_checked_by_name():
    assert UpdateConfig(augment_noise=4.0, augment_zoom=0.1).augmentation == Augmentation(noise=4.0, zoom=0.1)
    assert not UpdateConfig().augmentation.active
    with pytest.raises(ConfigError, match="augment_brightness"):
        UpdateConfig(augment_brightness=1.5)
    with pytest.raises(ConfigError, match="augment_noise"):
        UpdateConfig(augment_noise=-1.0)
