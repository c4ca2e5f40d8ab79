"""A render's margin (``EnvConfig.image_margin``): the plain image at the centre of a wider one, the learner's views
cut from it, and networks, training and evaluation reading the centre."""

import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.rl.augment import Augmentation, augment_images, centre_crop
from monopick.rl.config import ModelConfig
from monopick.rl.networks import ActorCritic
from monopick.train import train
from monopick.training.checkpoints import load_checkpoint


@pytest.mark.parametrize("appearance", ["none", "train_camera"])
def test_a_margin_renders_the_plain_image_at_its_centre_and_the_scene_beyond_its_edges(rng, appearance):
    seed, margin, size = int(rng.integers(1000)), int(rng.integers(2, 6)), 16
    plain = PickPlaceEnv(EnvConfig(num_envs=3, device="cpu", seed=seed, image_size=size, appearance=appearance))
    wide_cfg = EnvConfig(
        num_envs=3, device="cpu", seed=seed, image_size=size, image_margin=margin, appearance=appearance
    )
    wide = PickPlaceEnv(wide_cfg)
    assert wide.render_size == size + 2 * margin and wide.image_size == size
    obs_plain, obs_wide = plain.reset(), wide.reset()
    generator = torch.Generator().manual_seed(seed)
    for _ in range(3):
        assert obs_wide["rgb"].shape == (3, 3, size + 2 * margin, size + 2 * margin)
        assert torch.equal(centre_crop(obs_wide["rgb"], size), obs_plain["rgb"])
        # beyond the edges: the scene, not the edge's pixels repeated
        repeated = torch.nn.functional.pad(obs_plain["rgb"].float(), (margin,) * 4, mode="replicate")
        assert (repeated - obs_wide["rgb"].float()).abs().amax() > 20
        actions = 2.0 * torch.rand(3, 7, generator=generator) - 1.0
        obs_plain, obs_wide = plain.step(actions)[0], wide.step(actions)[0]


def test_a_margin_is_checked_by_name():
    with pytest.raises(ValueError, match="image_margin"):
        EnvConfig(image_margin=-1).validate()
    with pytest.raises(TypeError, match="image_margin"):
        EnvConfig(image_margin=2.5).validate()


def test_the_learners_views_are_cut_from_the_margin_as_a_whole_image_warp_would_cut_them(rng):
    size, margin = 16, int(rng.integers(2, 6))
    big = torch.as_tensor(rng.uniform(0, 255, size=(12, 6, size + 2 * margin, size + 2 * margin)), dtype=torch.float32)
    aug = Augmentation(shift=2.0, rotate_deg=8.0, zoom=0.15)
    seed = int(rng.integers(1 << 31))
    views = augment_images(big, aug, torch.Generator().manual_seed(seed), size)
    whole = augment_images(big, aug, torch.Generator().manual_seed(seed))  # the same draws, the whole image warped
    assert views.shape == (12, 6, size, size)
    torch.testing.assert_close(views, centre_crop(whole, size), atol=1e-3, rtol=0)
    assert (views - centre_crop(big, size)).abs().mean() > 5.0


def test_a_zoomed_out_view_shows_the_margin_where_a_bare_image_repeats_its_edge(rng):
    size, margin = 16, 4
    big = torch.full((8, 3, size + 2 * margin, size + 2 * margin), 255.0)
    big[..., margin:-margin, margin:-margin] = 0.0  # the bare image black, the scene beyond it white
    zoom_out = Augmentation(zoom=0.3)
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    # zooms in [0.7, 1.3]: a zoom-out reaches past the bare image's edge, into the margin
    views = augment_images(big, zoom_out, generator, size)
    bare = augment_images(centre_crop(big, size), zoom_out, generator)
    assert bare.abs().amax() == 0.0
    assert (views[..., 0, :].amax(-1) > 0).any() and (views[..., size // 2, size // 2] == 0.0).all()


def test_without_strength_or_outside_its_share_the_view_is_the_centre_and_the_input_is_left_alone(rng):
    size, margin = 16, 3
    big = torch.as_tensor(rng.integers(0, 256, size=(10, 3, size + 2 * margin, size + 2 * margin)), dtype=torch.uint8)
    before = big.clone()
    generator = torch.Generator().manual_seed(int(rng.integers(1 << 31)))
    assert torch.equal(augment_images(big, Augmentation(), generator, size), centre_crop(big, size))
    half = augment_images(big, Augmentation(shift=2.0, noise=4.0, share=0.5), generator, size)
    assert half.shape == (10, 3, size, size) and half.dtype == torch.uint8
    assert torch.equal(half[5:], centre_crop(big, size)[5:]) and not torch.equal(half[:5], centre_crop(big, size)[:5])
    assert torch.equal(big, before)


def test_a_network_reads_the_centre_of_an_image_with_a_margin_and_names_an_image_without_one(rng):
    model = ActorCritic(ModelConfig(network="fast", frame_stack=2), action_dim=7, image_size=32, seed=3).eval()
    big = torch.as_tensor(rng.integers(0, 256, size=(4, 6, 40, 40)), dtype=torch.uint8)
    cpe = torch.as_tensor(rng.normal(size=(4, 3)), dtype=torch.float32)
    with torch.no_grad():
        on_big = model.actor_mean(model.normalize_obs({"rgb": big, "cpe": cpe}))
        on_centre = model.actor_mean(model.normalize_obs({"rgb": big[..., 4:36, 4:36].contiguous(), "cpe": cpe}))
    torch.testing.assert_close(on_big, on_centre, atol=1e-6, rtol=0)
    for side in (31, 35):  # smaller, or no centre square
        with pytest.raises(ValueError, match="centre 32 x 32"):
            model.actor_mean(model.normalize_obs({"rgb": big[..., :side, :side], "cpe": cpe}))


@pytest.mark.parametrize("learner", [[], ["--ppo-teacher", "expert", "--ppo-teacher-buffer", "64"]])
def test_a_run_trains_on_a_margin_and_its_policy_is_evaluated_without_one(tmp_path, learner):
    from monopick.cli import main as cli

    smoke = ["--preset", "cpu-smoke", "--quiet", "--num-envs", "2", "--image-size", "32", *learner]
    run = train([*smoke, "--env", "image_margin=4", "--ppo-augment-shift", "2", "--iterations", "2",
                 "--out", str(tmp_path / "run")])  # fmt: skip
    saved = load_checkpoint(run / "checkpoint.pt")
    assert saved["env_config"]["image_margin"] == 4
    common = ["eval", "--episodes", "2", "--num-envs", "2", "--device", "cpu", "--quiet", "--out", str(tmp_path / "ev")]
    assert cli([*common, "--policy", str(run / "policy.pt"), "--image-size", "32"]) == 0
    assert "policy.pt" in (tmp_path / "ev" / "table.md").read_text()
