"""Image perturbations (monopick.render.appearance, kernels/look.py): each aspect against a reference rendering
without it, the held-out ranges outside the training ones, and the draws seeded, per world and saved with the env's
state."""

import dataclasses
import math

import pytest
import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv
from monopick.render.camera import look_at
from monopick.render.perturbations import HELD_OUT, PERTURBATIONS, TRAINING_LOOKS, Perturbation
from monopick.render.raycaster import RayCastCamera

N, SIZE = 3, 48


@pytest.fixture(scope="module")
def scene(module_seed):
    env = PickPlaceEnv(EnvConfig(num_envs=N, device="cpu", image_size=SIZE, seed=module_seed % 999))
    env.reset()
    white = wp.to_torch(env.state.body_q).view(N, -1, 7)[:, env.index.white, :3]
    poses = [list(look_at((x + 0.05, y - 0.04, z + 0.35), (x, y, z))) for x, y, z in white.tolist()]
    return env.model, env.state.body_q, wp.array(poses, dtype=wp.transform)


def render(camera: RayCastCamera, body_q, poses, look=None) -> torch.Tensor:
    rgb = torch.zeros(N, 3, SIZE, SIZE, dtype=torch.uint8)
    camera.render(body_q, poses, wp.from_torch(rgb), look=look)
    return rgb.to(torch.int32)


def off_fraction(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(((a - b).abs().amax(1) > 1).float().mean())


def test_an_empty_look_and_neutral_values_render_the_plain_image(scene):
    model, body_q, poses = scene
    camera = RayCastCamera(model, SIZE, SIZE, 75.0)
    plain = render(camera, body_q, poses)
    assert torch.equal(render(camera, body_q, poses, camera.plain_look()), plain)
    look = camera.plain_look()
    look.to_light = wp.array([camera.to_light] * N, dtype=wp.vec3)
    look.light_scale = wp.ones(N, dtype=float)
    look.slot_tint = wp.array([(1.0, 1.0, 1.0)] * camera.slot_count, dtype=wp.vec3)
    look.noise = wp.zeros(N, dtype=float)
    assert torch.equal(render(camera, body_q, poses, look), plain)


def test_zoom_equals_a_camera_of_the_narrower_field_of_view(scene, rng):
    model, body_q, poses = scene
    zoom = float(rng.uniform(1.1, 1.3))  # a 5 % zoom can move fewer pixels than the threshold below
    look = RayCastCamera(model, SIZE, SIZE, 75.0).plain_look()
    look.zoom = wp.full(N, zoom, dtype=float)
    zoomed = render(RayCastCamera(model, SIZE, SIZE, 75.0), body_q, poses, look)
    narrow = 2.0 * math.degrees(math.atan(math.tan(math.radians(37.5)) / zoom))
    reference = render(RayCastCamera(model, SIZE, SIZE, narrow), body_q, poses)
    assert off_fraction(zoomed, reference) < 0.005
    # not vacuous: the zoom moved pixels (at zoom 1.1, 0.032-0.058 of them over 20 scenes, against 0 above)
    assert off_fraction(zoomed, render(RayCastCamera(model, SIZE, SIZE, 75.0), body_q, poses)) > 0.02


def test_a_mount_offset_equals_moving_the_camera_poses(scene, rng):
    model, body_q, poses = scene
    camera = RayCastCamera(model, SIZE, SIZE, 75.0)
    # A turn about the optical axis moves few pixels of a 48-px image; one about an axis across it shifts the view.
    across = rng.uniform(0.0, 2.0 * math.pi)
    axis = (math.cos(across), math.sin(across), 0.0)
    angle = math.radians(rng.uniform(3.0, 5.0))
    offset = wp.transform(wp.vec3(*rng.uniform(-0.02, 0.02, size=3)), wp.quat_from_axis_angle(wp.vec3(*axis), angle))
    look = camera.plain_look()
    look.mount = wp.array([offset] * N, dtype=wp.transform)
    moved = wp.array([wp.transform_multiply(wp.transform(*p), offset) for p in poses.numpy()], dtype=wp.transform)
    got = render(camera, body_q, poses, look)
    assert off_fraction(got, render(camera, body_q, moved)) < 0.005
    assert off_fraction(got, render(camera, body_q, poses)) > 0.01  # 0.028 the least over 90 fresh draws


def test_noise_has_the_asked_spread_and_follows_its_seed(scene, rng):
    model, body_q, poses = scene
    camera = RayCastCamera(model, SIZE, SIZE, 75.0)
    plain = render(camera, body_q, poses)
    sigma = float(rng.uniform(3.0, 8.0))
    look = camera.plain_look()
    look.noise = wp.full(N, sigma, dtype=float)
    look.seed = int(rng.integers(1 << 20))
    first = render(camera, body_q, poses, look)
    unclipped = (plain > 3 * sigma) & (plain < 255 - 3 * sigma)
    diff = (first - plain)[unclipped].double()
    assert abs(diff.std().item() - sigma) < 0.15 * sigma and abs(diff.mean().item()) < 0.2
    assert torch.equal(render(camera, body_q, poses, look), first)
    look.seed += 1
    assert not torch.equal(render(camera, body_q, poses, look), first)


def test_a_tint_changes_only_the_pixels_of_its_shape(scene):
    model, body_q, poses = scene
    camera = RayCastCamera(model, SIZE, SIZE, 75.0)
    shape_index = torch.full((N, SIZE, SIZE), -2, dtype=torch.int32)
    rgb = torch.zeros(N, 3, SIZE, SIZE, dtype=torch.uint8)
    camera.render(body_q, poses, wp.from_torch(rgb), shape_index_out=wp.from_torch(shape_index))
    shown, counts = torch.unique(shape_index[0][shape_index[0] >= 0], return_counts=True)
    shape = int(shown[counts.argmax()])  # the shape covering most of world 0's view
    tint = [(1.0, 1.0, 1.0)] * camera.slot_count
    slots = [k for k, s in enumerate(camera.slot_shapes) if s == shape]
    for k in slots:
        tint[k] = (0.5, 1.2, 0.8)
    look = camera.plain_look()
    look.slot_tint = wp.array(tint, dtype=wp.vec3)
    changed = (render(camera, body_q, poses, look) != rgb.to(torch.int32)).any(1)
    assert changed[0][shape_index[0] == shape].float().mean() > 0.9
    assert not changed[shape_index != shape].any()


def test_held_out_perturbations_lie_outside_the_training_ranges():
    train = PERTURBATIONS["train"]
    assert set(HELD_OUT) | set(TRAINING_LOOKS) == set(PERTURBATIONS) and not set(HELD_OUT) & set(TRAINING_LOOKS)
    camera_only, wide = PERTURBATIONS["train_camera"], PERTURBATIONS["train_camera_wide"]
    for field in Perturbation.__dataclass_fields__:  # train's camera geometry, nothing else; wide at 1.5 times it
        geometry = field.startswith(("zoom", "mount"))
        assert getattr(camera_only, field) == (getattr(train, field) if geometry else None), field
        widened = tuple(1.5 * bound for bound in getattr(train, field)) if geometry else None
        assert getattr(wide, field) == (pytest.approx(widened) if geometry else None), field
    for name in HELD_OUT:
        spec = PERTURBATIONS[name]
        aspects = [f for f in Perturbation.__dataclass_fields__ if getattr(spec, f) is not None]
        assert aspects, name
        for field, look in ((f, look) for f in aspects for look in TRAINING_LOOKS):
            lo, hi = getattr(spec, field)
            trained = getattr(PERTURBATIONS[look], field)
            assert trained is None or hi < trained[0] or lo > trained[1], (name, field, look)
    mount, offset, angle = (PERTURBATIONS[name] for name in ("mount", "mount_offset", "mount_angle"))
    assert (offset.mount_offset_m, angle.mount_angle_deg) == (mount.mount_offset_m, mount.mount_angle_deg)


def test_env_draws_per_world_seeded_and_anew_at_each_reset():
    def first_images(seed: int) -> torch.Tensor:
        env = PickPlaceEnv(EnvConfig(num_envs=N, device="cpu", image_size=32, seed=seed, appearance="train"))
        return env.reset()["rgb"].clone(), env

    a, env = first_images(5)
    b, _ = first_images(5)
    assert torch.equal(a, b)
    plain = PickPlaceEnv(EnvConfig(num_envs=N, device="cpu", image_size=32, seed=5)).reset()["rgb"]
    assert (a != plain).flatten(1).any(1).all()  # every world perturbed
    light = env.appearance.tensors["to_light"].clone()
    mask = torch.tensor([True] + [False] * (N - 1))
    env.reset(mask=mask)
    after = env.appearance.tensors["to_light"]
    assert not torch.equal(after[0], light[0]) and torch.equal(after[1:], light[1:])
    for bad, message in (({"appearance": "fog"}, "appearance"), ({"appearance": "dim", "renderer": "newton"}, "warp")):
        with pytest.raises(ValueError, match=message):
            EnvConfig(**bad).validate()


def test_a_strength_scales_every_aspect_from_the_plain_scene_and_zero_renders_it_plain(rng):
    seed = int(rng.integers(999))
    cfg = EnvConfig(num_envs=N, device="cpu", image_size=32, seed=seed, appearance="train")
    full, part, none = PickPlaceEnv(cfg), PickPlaceEnv(cfg), PickPlaceEnv(cfg)
    k = float(rng.uniform(0.2, 0.8))
    part.set_appearance_strength(k)
    none.set_appearance_strength(0.0)
    first = [env.reset()["rgb"].to(torch.int32) for env in (full, part, none)]
    plain = PickPlaceEnv(EnvConfig(num_envs=N, device="cpu", image_size=32, seed=seed)).reset()["rgb"]
    assert off_fraction(first[2], plain.to(torch.int32)) == 0.0
    assert off_fraction(first[0], plain.to(torch.int32)) > 0.01
    f, p = full.appearance.tensors, part.appearance.tensors
    configured = PickPlaceEnv(dataclasses.replace(cfg, appearance_strength=k))  # the same from the config
    configured.reset()
    for name, tensor in configured.appearance.tensors.items():
        assert torch.equal(tensor, p[name]), name
    for name, neutral in (("zoom", 1.0), ("light_scale", 1.0), ("slot_tint", 1.0), ("noise", 0.0)):
        assert torch.allclose(p[name] - neutral, k * (f[name] - neutral), atol=1e-6), name
    assert torch.allclose(p["mount"][:, :3], k * f["mount"][:, :3], atol=1e-7)  # the offset
    angle = lambda q: 2.0 * torch.atan2(q[:, 3:6].norm(dim=1), q[:, 6])  # noqa: E731
    assert torch.allclose(angle(p["mount"]), k * angle(f["mount"]), atol=1e-5)
    base = full.appearance.base_to_light
    turned = lambda v: torch.arccos((v @ base / base.norm()).clamp(-1, 1))  # noqa: E731
    assert (turned(p["to_light"]) < turned(f["to_light"])).all() and (turned(p["to_light"]) > 0).all()
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="strength"):
            full.set_appearance_strength(bad)
        with pytest.raises(ValueError, match="appearance_strength"):
            dataclasses.replace(cfg, appearance_strength=bad).validate()
    with pytest.raises(ValueError, match="appearance is 'none'"):
        PickPlaceEnv(EnvConfig(num_envs=1, device="cpu", image_size=16)).set_appearance_strength(0.5)


def test_a_strength_scales_only_the_named_aspects_and_leaves_the_others_at_their_whole_ranges(rng):
    cfg = EnvConfig(num_envs=N, device="cpu", image_size=32, seed=int(rng.integers(999)), appearance="train")
    k = float(rng.choice([0.0, rng.uniform(0.2, 0.8)]))
    full = PickPlaceEnv(cfg)
    light_only = PickPlaceEnv(dataclasses.replace(cfg, appearance_strength=k, appearance_scaled="light"))
    camera_tint = PickPlaceEnv(dataclasses.replace(cfg, appearance_strength=k, appearance_scaled="camera, tint"))
    for env in (full, light_only, camera_tint):
        env.reset()
    f, p, c = (env.appearance.tensors for env in (full, light_only, camera_tint))
    for name in ("zoom", "mount", "slot_tint", "noise"):
        assert torch.equal(p[name], f[name]), name
    assert torch.allclose(p["light_scale"] - 1.0, k * (f["light_scale"] - 1.0), atol=1e-6)
    if k == 0.0:
        base = full.appearance.base_to_light
        assert torch.allclose(p["to_light"], (base / base.norm()).expand_as(p["to_light"]), atol=1e-6)
    for name in ("to_light", "light_scale", "noise"):
        assert torch.equal(c[name], f[name]), name
    assert torch.allclose(c["zoom"] - 1.0, k * (f["zoom"] - 1.0), atol=1e-6)
    assert torch.allclose(c["slot_tint"] - 1.0, k * (f["slot_tint"] - 1.0), atol=1e-6)
    for bad in ("lights", "", "all,camera"):
        with pytest.raises(ValueError, match="appearance_scaled"):
            dataclasses.replace(cfg, appearance_scaled=bad).validate()


def test_a_share_of_worlds_renders_plain_and_the_share_is_drawn_anew_at_each_reset(rng):
    n, seed, share = 24, int(rng.integers(999)), float(rng.uniform(0.3, 0.7))
    cfg = dict(num_envs=n, device="cpu", image_size=16, seed=seed)
    env = PickPlaceEnv(EnvConfig(**cfg, appearance="train_camera", appearance_share=share))
    plain_env = PickPlaceEnv(EnvConfig(**cfg))
    drawn_before = None
    for _ in range(2):
        rgb, plain = env.reset()["rgb"].to(torch.int32), plain_env.reset()["rgb"].to(torch.int32)
        t = env.appearance.tensors
        drawn = (t["zoom"] != 1.0) | (t["mount"][:, :3].norm(dim=1) > 0)
        assert 0 < int(drawn.sum()) < n  # both kinds (each side empty with chance <= 0.7 ** 24)
        assert torch.equal(t["zoom"][~drawn], torch.ones(int((~drawn).sum())))
        assert torch.equal(t["mount"][~drawn, 6], torch.ones(int((~drawn).sum())))  # no turn either
        off = torch.tensor([off_fraction(rgb[w : w + 1], plain[w : w + 1]) for w in range(n)])
        assert (off[~drawn] == 0.0).all()
        assert (off[drawn] > 0.0).float().mean() > 0.5  # (a draw near the plain camera may move no pixel at 16 px)
        assert drawn_before is None or not torch.equal(drawn, drawn_before)  # (equal with chance <= 0.58 ** 24)
        drawn_before = drawn
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="appearance_share"):
            EnvConfig(appearance="train", appearance_share=bad).validate()


def test_a_loaded_state_renders_what_the_unbroken_run_renders(tmp_path, rng):
    """Save mid-run (after resets, a re-seeding and renders), then replay the same actions in a fresh env loaded
    from the saved file: the same images and observations step for step, across episode resets (so across new
    appearance draws after the load)."""
    cfg = EnvConfig(num_envs=N, device="cpu", image_size=16, seed=int(rng.integers(999)), appearance="train",
                    episode_length=5)  # fmt: skip

    def random_actions() -> torch.Tensor:
        return torch.as_tensor(rng.uniform(-1.0, 1.0, (N, 7)), dtype=torch.float32)

    env = PickPlaceEnv(cfg)
    env.reset()
    for _ in range(int(rng.integers(2, 7))):
        env.step(random_actions())
    env.reset(seed=int(rng.integers(1000, 2000)))  # the scenes' and the draws' streams move to another seed
    env.reset(mask=torch.as_tensor(rng.random(N) < 0.5))
    for _ in range(int(rng.integers(1, 4))):
        env.step(random_actions())
    torch.save(env.state_dict(), tmp_path / "env.pt")
    actions = [random_actions() for _ in range(12)]
    unbroken = [{k: v.clone() for k, v in env.step(a)[0].items()} for a in actions]

    resumed = PickPlaceEnv(cfg)
    resumed.load_state_dict(torch.load(tmp_path / "env.pt", weights_only=True))
    for step, (a, expected) in enumerate(zip(actions, unbroken, strict=True)):
        obs = resumed.step(a)[0]
        for key, value in expected.items():
            assert torch.equal(obs[key], value), (step, key)
    assert sum(int(o["first"].sum()) for o in unbroken) >= N  # every world began a new episode after the load
    saved = torch.load(tmp_path / "env.pt", weights_only=True)
    older = {k: v for k, v in saved.items() if not k.startswith(("appearance.", "env.reset_seed"))}
    with pytest.warns(UserWarning, match="no appearance draws"):  # a state saved before these entries still loads
        PickPlaceEnv(cfg).load_state_dict(older)
