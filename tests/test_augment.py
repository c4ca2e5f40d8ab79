"""The learner-side image augmentation (monopick.rl.augment): nothing at strength 0, shapes, dtypes and device kept,
the stored images left alone, and each transform doing what its setting says."""

import io
import math

import pytest
import torch

from monopick.rl.augment import Augmentation, EpisodeWarp, augment_images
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
    # a zoom about the centre: a centred square grows by the zoom factor. A 9-pixel side changes only once the factor
    # leaves about [0.89, 1.11]: with 8 images and zooms from 0.1 all stayed 9 in ~3 % of draws; 64 images and zooms
    # >= 0.2 leave that range in some image but for ~1e-16 of draws
    square = torch.zeros(64, 1, 33, 33)
    square[:, :, 12:21, 12:21] = 255.0
    zoom = float(rng.uniform(0.2, 0.3))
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


def test_a_shift_alone_moves_each_image_by_its_own_offset_of_at_most_the_setting_along_each_axis(rng):
    """A dot, shifted: its mass stays, it covers at most 2 x 2 pixels (one bilinear resampling, no blur beyond it),
    its centroid moves by an offset within +-shift per axis, and the offsets spread over that range, sub-pixel."""
    b, size = 256, 21
    s = float(rng.uniform(1.5, 4.0))
    dot = torch.zeros(b, 3, size, size)
    dot[:, :, 10, 10] = 200.0
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    shifted = augment_images(dot, Augmentation(shift=s), generator)
    assert torch.allclose(shifted.sum(dim=(2, 3)), torch.full((b, 3), 200.0), atol=1e-3)
    assert int((shifted[:, 0] > 1e-3).flatten(1).sum(1).max()) <= 4
    rows, cols = torch.meshgrid(torch.arange(size * 1.0), torch.arange(size * 1.0), indexing="ij")
    weight = shifted[:, 0] / 200.0
    offsets = torch.stack([(weight * rows).sum(dim=(1, 2)) - 10, (weight * cols).sum(dim=(1, 2)) - 10], 1)
    assert float(offsets.abs().max()) <= s + 1e-4
    assert torch.allclose(offsets.std(0), torch.full((2,), s / math.sqrt(3.0)), rtol=0.2)  # uniform in [-s, s]
    assert float((offsets - offsets.round()).abs().max()) > 0.1  # not only whole pixels
    assert torch.allclose(shifted[:, 0], shifted[:, 2])  # one offset per image, every channel alike


def test_a_share_augments_that_part_of_the_batch_and_copies_the_rest(rng):
    x = images(rng, "cpu", b=20)
    before = x.clone()
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    share = float(rng.choice([0.25, 0.5, 0.75]))
    out = augment_images(x, Augmentation(shift=2, brightness=0.3, noise=4.0, share=share), generator)
    count = round(share * 20)
    assert torch.equal(out[count:], x[count:]) and out.data_ptr() != x.data_ptr()
    assert ((out[:count].float() - x[:count].float()).abs().flatten(1).mean(1) > 1.0).all()
    assert torch.equal(x, before)
    assert augment_images(x, Augmentation(share=0.5), generator) is x  # no strength: nothing to do
    with pytest.raises(ConfigError, match="augment_share"):
        UpdateConfig(augment_share=0.0)


def test_the_widening_schedule_scales_the_geometry_alone():
    full = Augmentation(shift=3, rotate_deg=4.0, zoom=0.15, brightness=0.4, contrast=0.3, color=0.2, noise=9.0)
    half = full.with_geometry_scaled(0.5)
    assert (half.shift, half.rotate_deg, half.zoom) == (1.5, 2.0, 0.075)
    assert (half.brightness, half.contrast, half.color, half.noise) == (0.4, 0.3, 0.2, 9.0)
    assert full.with_geometry_scaled(1.0) == full
    assert not Augmentation(shift=2, zoom=0.1).with_geometry_scaled(0.0).active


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


def _dot_images(n: int, size: int = 21) -> torch.Tensor:
    dot = torch.zeros(n, 3, size, size, dtype=torch.uint8)
    dot[:, :, 9:12, 9:12] = 250
    return dot


def _centroids(images: torch.Tensor) -> torch.Tensor:
    """(N, 2) row, column of each image's first-channel mass."""
    size = images.shape[-1]
    rows, cols = torch.meshgrid(torch.arange(size * 1.0), torch.arange(size * 1.0), indexing="ij")
    weight = images[:, 0].float() / images[:, 0].float().sum(dim=(1, 2), keepdim=True)
    return torch.stack([(weight * rows).sum(dim=(1, 2)), (weight * cols).sum(dim=(1, 2))], 1)


def test_an_episode_warp_is_held_until_its_episode_ends_and_drawn_anew_when_the_next_begins(rng):
    n, s = 128, float(rng.uniform(1.5, 3.0))
    warp = EpisodeWarp(n, Augmentation(shift=s, rotate_deg=2.0, zoom=0.05), int(rng.integers(1 << 31)), "cpu")
    raw = _dot_images(n)
    before = raw.clone()
    first = warp.observe({"rgb": raw, "cpe": torch.zeros(n, 3)}, None)
    assert first["rgb"].dtype == torch.uint8 and first["rgb"].shape == raw.shape and torch.equal(raw, before)
    start = _centroids(first["rgb"])
    moved = (start - 10.0).abs()
    assert float(moved.max()) <= s + 2 * 0.05 * 10 + 0.5  # the shift, and the zoom and turn of a dot 0..1 px off
    assert float(moved.max(1).values.median()) > 0.3  # most envs look aside
    for _ in range(3):  # no episode ends: every env keeps its warp
        assert torch.equal(warp.observe({"rgb": raw}, torch.zeros(n, dtype=torch.bool))["rgb"], first["rgb"])
    began = torch.as_tensor(rng.random(n) < 0.5)
    again = warp.observe({"rgb": raw}, began)["rgb"]
    assert torch.equal(again[~began], first["rgb"][~began])
    changed = (again[began].float() - first["rgb"][began].float()).abs().flatten(1).sum(1) > 0
    assert float(changed.float().mean()) > 0.9


def test_an_episode_warp_spares_the_episodes_that_lose_its_share_and_does_nothing_at_strength_zero(rng):
    n = 400
    share = float(rng.uniform(0.3, 0.7))
    warp = EpisodeWarp(n, Augmentation(shift=3.0, share=share), int(rng.integers(1 << 31)), "cpu")
    raw = _dot_images(n)
    out = warp.observe({"rgb": raw}, None)["rgb"]
    plain = (out == raw).flatten(1).all(1)
    assert bool(plain[~warp.warped].all()) and abs(float(warp.warped.float().mean()) - share) < 0.1
    assert float((~plain).float().mean()) > share - 0.15
    off = EpisodeWarp(n, Augmentation(brightness=0.3, noise=4.0), 0, "cpu")  # no geometry: nothing to hold
    obs = {"rgb": raw}
    assert off.observe(obs, None) is obs
    state_only = {"cpe": torch.ones(n, 3)}
    assert EpisodeWarp(n, Augmentation(shift=2.0), 0, "cpu").observe(state_only, None) is state_only


def test_an_episode_warp_resumes_exactly_from_its_state(rng):
    n = 32
    aug = Augmentation(shift=2.5, rotate_deg=3.0, zoom=0.1, share=0.7)
    a = EpisodeWarp(n, aug, int(rng.integers(1 << 31)), "cpu")
    raw = _dot_images(n)
    a.observe({"rgb": raw}, None)
    buffer = io.BytesIO()
    torch.save(a.state_dict(), buffer)
    buffer.seek(0)
    b = EpisodeWarp(n, aug, 12345, "cpu")
    b.load_state_dict(torch.load(buffer, weights_only=True))
    drawn = b.generator.get_state()
    assert torch.equal(b.apply({"rgb": raw})["rgb"], a.observe({"rgb": raw}, torch.zeros(n, dtype=torch.bool))["rgb"])
    assert torch.equal(b.generator.get_state(), drawn)  # applying the held warps draws nothing
    b.generator.set_state(a.generator.get_state())  # a drew once more above
    for _ in range(3):
        began = torch.as_tensor(rng.random(n) < 0.3)
        assert torch.equal(a.observe({"rgb": raw}, began)["rgb"], b.observe({"rgb": raw}, began)["rgb"])


def test_episode_warp_settings_are_checked_by_name():
    assert UpdateConfig(episode_shift=4.0, episode_share=0.5).episode_warp == Augmentation(shift=4.0, share=0.5)
    with pytest.raises(ConfigError, match="episode_share"):
        UpdateConfig(episode_share=1.5)
    with pytest.raises(ConfigError, match="episode_zoom"):
        UpdateConfig(episode_zoom=1.0)
