"""Tests of :class:`monopick.render.raycaster.RayCastCamera` against Newton's ``SensorCamera`` and pinhole geometry.

Runs on the CPU; set ``MONOPICK_TEST_DEVICE=cuda:0`` to run on a GPU and ``MONOPICK_TEST_SEED`` to redraw scenes.
"""

from __future__ import annotations

import math
import os
import zlib

import newton
import numpy as np
import pytest
import warp as wp
from newton.sensors import SensorCamera

from monopick.kernels import raycast
from monopick.render.camera import look_at
from monopick.render.raycaster import RayCastCamera

BASE_SEED = int(os.environ.get("MONOPICK_TEST_SEED", "7"))
DEVICE = os.environ.get("MONOPICK_TEST_DEVICE", "cpu")
HIDDEN = newton.ModelBuilder.ShapeConfig(is_visible=False)
# Thin enough that the plate's side faces cover under 0.01 px, so its image is its front face.
PLATE_HALF_THICKNESS = 1.0e-5


@pytest.fixture
def rng(request: pytest.FixtureRequest) -> np.random.Generator:
    """A generator seeded from BASE_SEED and the test id: reproducible, different for every test case."""
    return np.random.default_rng([BASE_SEED, zlib.crc32(request.node.nodeid.encode())])


def _quat_np(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate ``v`` (..., 3) by the xyzw unit quaternion ``q`` in float64."""
    u, w = q[:3], q[3]
    return 2.0 * (v @ u)[..., None] * u + (w * w - u @ u) * v + 2.0 * w * np.cross(u, v)


def _random_scene(
    rng: np.random.Generator, world_count: int, objects: int, cones: bool = True
) -> tuple[newton.Model, newton.State]:
    """Worlds overlapping in space, each with a table, primitives of every type in turn on free bodies at random
    poses, a hidden box that must not render, and a global ground plane; world 0 also has a finite tilted plane."""
    kinds = [0, 1, 2, 3, 4, 5] if cones else [0, 1, 2, 3, 5]
    builder = newton.ModelBuilder()
    builder.add_ground_plane(color=tuple(rng.uniform(0.1, 0.9, 3)))
    for world in range(world_count):
        builder.begin_world()
        # The table top (z = 0.02) is kept off the ground plane (z = 0): coplanar faces have no defined winner.
        builder.add_shape_box(
            -1,
            xform=wp.transform((0.0, 0.0, -0.03), wp.quat_identity()),
            hx=0.5,
            hy=0.5,
            hz=0.05,
            color=tuple(rng.uniform(0.2, 1.0, 3)),
        )
        if world == 0:
            tilt = wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), 0.4)
            builder.add_shape_plane(
                xform=wp.transform((0.3, 0.3, 0.15), tilt), width=0.3, length=0.2, color=(0.9, 0.9, 0.2)
            )
        for i in range(objects):
            body = builder.add_body()
            color = tuple(rng.uniform(0.05, 1.0, 3))
            kind = kinds[(i + world) % len(kinds)]
            size = rng.uniform(0.03, 0.12, 3)
            if kind == 0:
                builder.add_shape_box(body, hx=size[0], hy=size[1], hz=size[2], color=color)
            elif kind == 1:
                builder.add_shape_sphere(body, radius=size[0] + 0.02, color=color)
            elif kind == 2:
                builder.add_shape_capsule(body, radius=size[0], half_height=size[1], color=color)
            elif kind == 3:
                builder.add_shape_cylinder(body, radius=size[0], half_height=size[1], color=color)
            elif kind == 4:
                builder.add_shape_cone(body, radius=size[0] + 0.02, half_height=size[1] + 0.02, color=color)
            else:
                builder.add_shape_ellipsoid(body, rx=size[0], ry=size[1], rz=size[2], color=color)
        builder.add_shape_box(builder.add_body(), hx=0.3, hy=0.3, hz=0.3, cfg=HIDDEN)
        builder.end_world()
    model = builder.finalize(device=DEVICE)
    state = model.state()
    q = state.body_q.numpy()
    q[:, :3] = rng.uniform([-0.25, -0.25, 0.05], [0.25, 0.25, 0.3], (len(q), 3))
    quat = rng.normal(size=(len(q), 4))
    q[:, 3:] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    state.body_q.assign(q)
    return model, state


def _random_poses(rng: np.random.Generator, count: int) -> wp.array:
    """Cameras on a shell around the scene, elevated 17-63 deg, looking near its centre."""
    poses = []
    for _ in range(count):
        azimuth, elevation, radius = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.3, 1.1), rng.uniform(0.6, 1.0)
        eye = radius * np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        poses.append(look_at(eye, np.array([*rng.uniform(-0.1, 0.1, 2), 0.15])))
    return wp.array(poses, dtype=wp.transform, device=DEVICE)


def _srgb_byte(linear: np.ndarray) -> np.ndarray:
    linear = np.clip(linear, 0.0, 1.0)
    encoded = np.where(linear <= 0.0031308, linear * 12.92, 1.055 * linear ** (1.0 / 2.4) - 0.055)
    return np.floor(encoded * 255.0 + 0.5)


def _render_newton(
    model: newton.Model, state: newton.State, poses: wp.array, width: int, height: int, fov_deg: float, shadows: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SensorCamera with its default light: shape ids (N, H, W) int64 with -1 for misses, RGB bytes (N, H, W, 3)
    and the linear colour before encoding (N, H, W, 3)."""
    sensor = SensorCamera(model)
    sensor.create_default_light(enable_shadows=True)
    # SensorCamera takes the vertical field of view; ours is horizontal with square pixels.
    vfov = 2.0 * math.atan(math.tan(math.radians(fov_deg) / 2.0) * height / width)
    rays = SensorCamera.compute_camera_rays_pinhole(width, height, camera_fov=vfov, device=model.device)
    count = poses.shape[0]
    color = sensor.allocate_image_color(count, width, height)
    ids = sensor.allocate_image_shape_index(count, width, height)
    hdr = sensor.allocate_image_color_hdr(count, width, height)
    model.bvh_refit_shapes(state)
    sensor.update(
        state,
        poses,
        rays,
        color_image=color,
        shape_index_image=ids,
        hdr_color_image=hdr,
        render_config=SensorCamera.RenderConfig(enable_shadows=shadows),
    )
    ids_np = ids.numpy().astype(np.int64)
    ids_np[ids_np == 0xFFFFFFFF] = -1
    rgb = color.numpy().view(np.uint8).reshape(count, height, width, 4)[..., :3]
    return ids_np, rgb, hdr.numpy()


def _render_ours(camera: RayCastCamera, state: newton.State, poses: wp.array) -> tuple[np.ndarray, np.ndarray]:
    """Our shape ids (N, H, W) and RGB (N, H, W, 3)."""
    n, h, w = camera.world_count, camera.height, camera.width
    rgb = wp.empty((n, 3, h, w), dtype=wp.uint8, device=camera.device)
    ids = wp.empty((n, h, w), dtype=wp.int32, device=camera.device)
    camera.render(state.body_q, poses, rgb, shape_index_out=ids)
    return ids.numpy().astype(np.int64), rgb.numpy().transpose(0, 2, 3, 1)


def _interior(ids: np.ndarray) -> np.ndarray:
    """Pixels whose whole 3x3 neighbourhood (clipped to the image) shows the same shape id."""
    _, h, w = ids.shape
    padded = np.pad(ids, ((0, 0), (1, 1), (1, 1)), mode="edge")
    mask = np.ones(ids.shape, dtype=bool)
    for dy in range(3):
        for dx in range(3):
            mask &= padded[:, dy : dy + h, dx : dx + w] == ids
    return mask


@pytest.mark.parametrize(("width", "height", "fov_deg"), [(64, 48, 75.0), (48, 64, 60.0)])
def test_shape_identity_matches_sensor_camera(rng: np.random.Generator, width: int, height: int, fov_deg: float):
    model, state = _random_scene(rng, world_count=3, objects=12)
    poses = _random_poses(rng, 3)
    ref_ids, _, _ = _render_newton(model, state, poses, width, height, fov_deg, shadows=False)
    ids, _ = _render_ours(RayCastCamera(model, width, height, fov_deg), state, poses)

    interior = _interior(ref_ids)
    # Guard against a vacuous pass: most pixels away from edges, many objects and few sky pixels in view.
    assert interior.mean() > 0.4
    assert len(np.unique(ref_ids)) >= 12
    assert (ref_ids >= 0).mean() > 0.5
    agreement = (ids == ref_ids)[interior].mean()
    assert agreement >= 0.995, f"shape identity agreement {agreement:.4%} away from edges"
    assert (ids == ref_ids).mean() >= 0.97
    # Per shape type too, so that one wrong primitive cannot hide among the others.
    ref_types = np.where(ref_ids >= 0, model.shape_type.numpy()[ref_ids], -1)
    for geo_type in np.unique(ref_types[interior]):
        pixels = interior & (ref_types == geo_type)
        if pixels.sum() >= 20:
            per_type = (ids == ref_ids)[pixels].mean()
            assert per_type >= 0.98, f"{newton.GeoType(geo_type).name if geo_type >= 0 else 'miss'}: {per_type:.2%}"


@pytest.mark.parametrize("shadows", [False, True])
def test_colour_matches_sensor_camera(rng: np.random.Generator, shadows: bool):
    width, height, fov_deg = 48, 48, 70.0
    # SensorCamera's shadow test takes a cone hit at a negative distance (behind the shadow ray's origin) for an
    # occluder, which darkens cones' lit sides and shapes in front of cones: leave cones out of shadowed scenes.
    model, state = _random_scene(rng, world_count=3, objects=12, cones=not shadows)
    poses = _random_poses(rng, 3)
    ref_ids, ref_rgb, ref_linear = _render_newton(model, state, poses, width, height, fov_deg, shadows)
    camera = RayCastCamera.like_sensor_camera(model, width, height, fov_deg, shadows=shadows)
    ids, rgb = _render_ours(camera, state, poses)

    compared = _interior(ref_ids) & (ids == ref_ids)
    assert compared.mean() > 0.4
    err = np.abs(rgb.astype(np.int32) - ref_rgb.astype(np.int32))[compared]
    # SensorCamera truncates to bytes and we round: up to 1 level apart on every lit pixel.
    assert err.mean(axis=0).max() <= 1.0, f"mean abs error per channel {err.mean(axis=0)}"
    assert np.percentile(err, 99, axis=0).max() <= 1
    # Shadow edges are not silhouette edges: a shadow ray grazing an occluder may go either way.
    assert (err.max(axis=1) > 1).mean() <= (0.002 if shadows else 0.0)
    # Rounding SensorCamera's own linear colour gives our bytes, bar float32 ties: same shading, exact encoding.
    exact = np.all(rgb[compared] == _srgb_byte(ref_linear[compared]), axis=1)
    assert exact.mean() >= 0.99, f"{exact.mean():.2%} of pixels equal SensorCamera's linear colour rounded"


def test_lambert_shading_and_hard_shadow_match_the_formula(rng: np.random.Generator):
    """Default lighting: albedo * (ambient + (1 - ambient) * max(0, n . l)) in linear RGB, sRGB bytes out."""
    color = rng.uniform(0.2, 0.9, 3)
    ambient = float(rng.uniform(0.1, 0.6))
    # A slanted light, so that the sphere's shadow falls clear of the sphere's own image.
    azimuth, slant = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.8, 1.0)
    light_dir = np.array([slant * np.cos(azimuth), slant * np.sin(azimuth), -1.0])
    builder = newton.ModelBuilder()
    builder.add_ground_plane(color=tuple(color))
    builder.add_shape_sphere(-1, xform=wp.transform((0.0, 0.0, 0.6), wp.quat_identity()), radius=0.25)
    model = builder.finalize(device=DEVICE)
    camera = RayCastCamera(model, 48, 48, 90.0, shadows=True, light_dir=tuple(light_dir), ambient=ambient)
    poses = wp.array([wp.transform((0.0, 0.0, 1.5), wp.quat_identity())], dtype=wp.transform, device=DEVICE)
    rgb = wp.empty((1, 3, 48, 48), dtype=wp.uint8, device=DEVICE)
    ids = wp.empty((1, 48, 48), dtype=wp.int32, device=DEVICE)
    camera.render(None, poses, rgb, shape_index_out=ids)
    floor = rgb.numpy()[0].transpose(1, 2, 0)[ids.numpy()[0] == 0].astype(np.float64)

    albedo = np.where(color <= 0.04045, color / 12.92, ((color + 0.055) / 1.055) ** 2.4)
    n_dot_l = -light_dir[2] / np.linalg.norm(light_dir)
    lit = _srgb_byte(albedo * (ambient + (1.0 - ambient) * n_dot_l))
    shadowed = _srgb_byte(albedo * ambient)
    is_lit = np.all(np.abs(floor - lit) <= 1, axis=1)
    is_shadowed = np.all(np.abs(floor - shadowed) <= 1, axis=1)
    assert np.all(is_lit | is_shadowed)
    assert is_lit.sum() > 1000 and is_shadowed.sum() > 20
    assert np.mean(np.all(floor[is_lit] == lit, axis=1)) > 0.99


def test_every_output_pixel_is_written(rng: np.random.Generator):
    width, height = 24, 20
    model, state = _random_scene(rng, world_count=2, objects=6)
    poses = _random_poses(rng, 2)
    camera = RayCastCamera(model, width, height, shadows=True, depth=True)
    results = []
    for rgb_fill, depth_fill, index_fill in ((1, np.nan, -7), (254, -np.inf, 123456)):
        rgb = wp.array(np.full((2, 3, height, width), rgb_fill, np.uint8), dtype=wp.uint8, device=DEVICE)
        depth = wp.array(np.full((2, height, width), depth_fill, np.float32), dtype=wp.float32, device=DEVICE)
        ids = wp.array(np.full((2, height, width), index_fill, np.int32), dtype=wp.int32, device=DEVICE)
        camera.render(state.body_q, poses, rgb, depth, ids)
        results.append((rgb.numpy(), depth.numpy(), ids.numpy()))
    (rgb_a, depth_a, ids_a), (rgb_b, depth_b, ids_b) = results
    np.testing.assert_array_equal(rgb_a, rgb_b)
    np.testing.assert_array_equal(ids_a, ids_b)
    assert np.all(np.isfinite(depth_a))
    np.testing.assert_array_equal(depth_a, depth_b)
    assert np.all((depth_a == 0.0) == (ids_a == -1)), "depth must be 0 exactly where nothing is hit"


def test_every_pixel_tile_walks_to_the_same_image(rng: np.random.Generator):
    width, height = 24, 16
    model, state = _random_scene(rng, world_count=2, objects=6)
    poses = _random_poses(rng, 2)
    camera = RayCastCamera(model, width, height, shadows=True)
    assert camera.pixel_tile == (4, 8)
    images = []
    for tile in ((4, 8), (width, 1), (8, 4), (3, 2), (1, height), (width, height)):
        camera.pixel_tile = tile
        rgb = wp.array(rng.integers(0, 256, (2, 3, height, width), dtype=np.uint8), dtype=wp.uint8, device=DEVICE)
        ids = wp.array(rng.integers(-9, 9, (2, height, width), dtype=np.int32), dtype=wp.int32, device=DEVICE)
        camera.render(state.body_q, poses, rgb, shape_index_out=ids)
        images.append((rgb.numpy(), ids.numpy()))
    for rgb_np, ids_np in images[1:]:
        np.testing.assert_array_equal(rgb_np, images[0][0])
        np.testing.assert_array_equal(ids_np, images[0][1])
    camera.pixel_tile = (5, 4)
    with pytest.raises(ValueError, match="pixel_tile"):
        camera.render(state.body_q, poses, rgb)
    assert RayCastCamera(model, 30, 18).pixel_tile == (30, 1)  # 4x8 does not divide 30x18: rows


def test_renders_in_place_into_torch_tensor(rng: np.random.Generator):
    torch = pytest.importorskip("torch")
    model, state = _random_scene(rng, world_count=2, objects=4)
    poses = _random_poses(rng, 2)
    camera = RayCastCamera(model, 20, 16)
    tensor = torch.zeros((2, 3, 16, 20), dtype=torch.uint8, device=wp.device_to_torch(DEVICE))
    camera.render(state.body_q, poses, wp.from_torch(tensor))
    expected = wp.empty((2, 3, 16, 20), dtype=wp.uint8, device=DEVICE)
    camera.render(state.body_q, poses, expected)
    np.testing.assert_array_equal(tensor.cpu().numpy(), expected.numpy())
    assert tensor.cpu().numpy().any()


def test_shape_colour_changes_take_effect(rng: np.random.Generator):
    model, state = _random_scene(rng, world_count=1, objects=3)
    poses = _random_poses(rng, 1)
    camera = RayCastCamera(model, 16, 16)
    before, after = (wp.empty((1, 3, 16, 16), dtype=wp.uint8, device=DEVICE) for _ in range(2))
    ids = wp.empty((1, 16, 16), dtype=wp.int32, device=DEVICE)
    camera.render(state.body_q, poses, before, shape_index_out=ids)
    model.shape_color.assign(np.zeros((model.shape_count, 3), np.float32))
    camera.render(state.body_q, poses, after)
    hit = ids.numpy()[:, None] >= 0
    assert hit.any()
    assert np.all(after.numpy()[np.broadcast_to(hit, after.shape)] == 0)
    assert np.any(before.numpy()[np.broadcast_to(hit, before.shape)] > 0)


def _pinhole_model(
    camera_pose: np.ndarray, box_center: np.ndarray, half: float, sphere_center: np.ndarray, radius: float
) -> tuple[newton.Model, newton.State]:
    """A camera-facing thin square plate on a free body and a static sphere, given in the camera frame."""
    builder = newton.ModelBuilder()
    builder.add_shape_sphere(
        -1, xform=wp.transform(wp.vec3(*_to_world(camera_pose, sphere_center)), wp.quat_identity()), radius=radius
    )
    body = builder.add_body()
    builder.add_shape_box(body, hx=half, hy=half, hz=PLATE_HALF_THICKNESS)
    model = builder.finalize(device=DEVICE)
    state = model.state()
    state.body_q.assign(np.array([[*_to_world(camera_pose, box_center), *camera_pose[3:]]], np.float32))
    return model, state


def _to_world(camera_pose: np.ndarray, p_cam: np.ndarray) -> np.ndarray:
    return camera_pose[:3] + _quat_np(camera_pose[3:], p_cam)


def _pixel_rays(width: int, height: int, focal: float) -> np.ndarray:
    """Float64 camera-frame ray directions through pixel centres with unit forward component, (H, W, 3)."""
    u = (np.arange(width) + 0.5 - width / 2) / focal
    v = (height / 2 - np.arange(height) - 0.5) / focal
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv, -np.ones_like(uu)], axis=-1)


@pytest.mark.parametrize(("width", "height", "fov_deg"), [(64, 64, 75.0), (300, 300, 90.0), (80, 48, 50.0)])
def test_pinhole_geometry_and_depth(rng: np.random.Generator, width: int, height: int, fov_deg: float):
    quat = rng.normal(size=4)
    camera_pose = np.concatenate([rng.uniform(-1.0, 1.0, 3), quat / np.linalg.norm(quat)])
    distance = rng.uniform(0.8, 1.5)
    focal = 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)
    # Plate (half-side 4 % of the image width) right of and above the centre, sphere left of and below it.
    half = 0.04 * width / focal * distance
    box_center = np.array([rng.uniform(0.05, 0.2), rng.uniform(0.02, 0.1), -distance]) * [distance, distance, 1]
    sphere_center = np.array([-0.3, -0.15, -rng.uniform(0.9, 1.1)]) * distance
    radius = 0.06 * distance
    # Move the plate by a whole number of pixels (right, down): its edges keep their sub-pixel phase, so
    # sampling at pixel centres shifts the centroid by exactly that much.
    move_px = rng.integers(2, 7, 2) * rng.choice([-1, 1], 2)
    shift = np.array([move_px[0], -move_px[1], 0.0]) * (distance - PLATE_HALF_THICKNESS) / focal

    poses = wp.array([wp.transform(*np.split(camera_pose, [3]))], dtype=wp.transform, device=DEVICE)
    rays = _pixel_rays(width, height, focal)
    centroids = []
    for offset in (np.zeros(3), shift):
        model, state = _pinhole_model(camera_pose, box_center + offset, half, sphere_center, radius)
        camera = RayCastCamera(model, width, height, fov_deg, depth=True)
        assert camera.focal_px == pytest.approx(focal)
        rgb = wp.empty((1, 3, height, width), dtype=wp.uint8, device=DEVICE)
        depth = wp.empty((1, height, width), dtype=wp.float32, device=DEVICE)
        ids = wp.empty((1, height, width), dtype=wp.int32, device=DEVICE)
        camera.render(state.body_q, poses, rgb, depth, ids)
        ids_np, depth_np = ids.numpy()[0], depth.numpy()[0].astype(np.float64)

        # Plate: its front face is parallel to the image plane; predict its mask per pixel.
        face_depth = -(box_center + offset)[2] - PLATE_HALF_THICKNESS
        hit_xy = rays[..., :2] * face_depth - (box_center + offset)[:2]
        margin = half - np.abs(hit_xy).max(axis=-1)
        plate = ids_np == 1
        clear = np.abs(margin) > 0.01 * face_depth / focal
        np.testing.assert_array_equal(plate[clear], (margin > 0)[clear])
        np.testing.assert_allclose(depth_np[plate & (margin > 2.0 * face_depth / focal)], face_depth, atol=1e-4)
        ys, xs = np.nonzero(plate)
        centroids.append(np.array([xs.mean() + 0.5, ys.mean() + 0.5]))
        predicted = np.array([width / 2, height / 2]) + focal * np.array([1.0, -1.0]) * (
            (box_center + offset)[:2] / face_depth
        )
        assert np.abs(centroids[-1] - predicted).max() <= 0.5

        # Sphere: analytic float64 intersection of every pixel ray, depth along the viewing axis.
        unit = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        b = unit @ sphere_center
        disc = b * b - (sphere_center @ sphere_center - radius * radius)
        expected_depth = (b - np.sqrt(np.maximum(disc, 0.0))) * unit[..., 2] * -1.0
        inside = disc > (0.1 * radius) ** 2
        assert inside.sum() >= 4
        assert np.all(ids_np[inside] == 0)
        np.testing.assert_allclose(depth_np[inside], expected_depth[inside], atol=1e-4)
        nearest = np.unravel_index(np.argmax(np.where(inside, disc, -np.inf)), disc.shape)
        assert abs(depth_np[nearest] - expected_depth[nearest]) <= 1e-4

        assert np.all(depth_np[ids_np == -1] == 0.0)
        assert (ids_np == -1).mean() > 0.5

    moved = centroids[1] - centroids[0]
    assert np.abs(moved - move_px).max() <= 0.5, f"centroid moved {moved}, pinhole predicts {move_px}"


@pytest.mark.parametrize(("width", "height", "fov_deg"), [(64, 64, 75.0), (96, 40, 120.0)])
def test_spheres_reaching_behind_the_camera_are_not_culled(
    rng: np.random.Generator, width: int, height: int, fov_deg: float
):
    """The per-view cull bounds spheres that straddle the camera plane (the arm's links seen from the wrist) and
    culls those no forward ray meets: every pixel still shows the nearest sphere of a float64 brute-force cast."""
    quat = rng.normal(size=4)
    camera_pose = np.concatenate([rng.uniform(-1.0, 1.0, 3), quat / np.linalg.norm(quat)])
    # Camera-frame centres mostly beside the camera, from 0.3 m behind its plane to 0.6 m in front of it.
    count = 40
    radius = rng.uniform(0.03, 0.3, count)
    direction = rng.normal(size=(count, 3)) * [1.0, 1.0, 0.4]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    centers = direction * (radius + rng.uniform(0.01, 0.5, count))[:, None]
    centers[:, 2] = np.clip(centers[:, 2], -0.6, 0.3)
    keep = np.linalg.norm(centers, axis=1) > radius * 1.05
    centers, radius = centers[keep], radius[keep]

    builder = newton.ModelBuilder()
    for center, r in zip(centers, radius, strict=True):
        builder.add_shape_sphere(
            -1, xform=wp.transform(wp.vec3(*_to_world(camera_pose, center)), wp.quat_identity()), radius=float(r)
        )
    model = builder.finalize(device=DEVICE)
    camera = RayCastCamera(model, width, height, fov_deg)
    poses = wp.array([wp.transform(*np.split(camera_pose, [3]))], dtype=wp.transform, device=DEVICE)
    rgb = wp.empty((1, 3, height, width), dtype=wp.uint8, device=DEVICE)
    ids = wp.full((1, height, width), -7, dtype=wp.int32, device=DEVICE)
    camera.render(None, poses, rgb, shape_index_out=ids)
    ours = ids.numpy()[0]

    rays = _pixel_rays(width, height, camera.focal_px)
    unit = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    b = unit @ centers.T  # (H, W, spheres)
    disc = b * b - (np.sum(centers * centers, axis=1) - radius * radius)
    miss = 1.0e9
    t = np.where(disc >= 0.0, b - np.sqrt(np.maximum(disc, 0.0)), miss)
    t = np.where(t >= 0.0, t, miss)
    order = np.sort(t, axis=-1)
    expected = np.where(order[..., 0] < miss, np.argmin(t, axis=-1), -1)
    # Leave out pixels where the answer hangs on float32 rounding: a ray grazing a sphere, or two hits tied.
    grazing = np.any(np.abs(disc) < (0.02 * radius) ** 2, axis=-1)
    tied = (order[..., 1] < miss) & (order[..., 1] - order[..., 0] < 1e-4)
    clear = ~grazing & ~tied
    assert clear.mean() > 0.8
    np.testing.assert_array_equal(ours[clear], expected[clear])
    # The case the test is for: spheres reaching behind the camera plane are in the image.
    straddling = (centers[:, 2] + radius > 0.0) & (centers[:, 2] - radius < 0.0)
    assert np.isin(expected[clear], np.nonzero(straddling)[0]).sum() > 0.02 * clear.size


def test_static_model_without_bodies(rng: np.random.Generator):
    builder = newton.ModelBuilder()
    builder.add_shape_sphere(-1, radius=0.3, color=(1.0, 0.0, 0.0))
    model = builder.finalize(device=DEVICE)
    camera = RayCastCamera(model, 16, 16, fov_deg=float(rng.uniform(40.0, 90.0)))
    poses = wp.array([wp.transform((0.0, 0.0, 2.0), wp.quat_identity())], dtype=wp.transform, device=DEVICE)
    rgb = wp.empty((1, 3, 16, 16), dtype=wp.uint8, device=DEVICE)
    ids = wp.empty((1, 16, 16), dtype=wp.int32, device=DEVICE)
    camera.render(None, poses, rgb, shape_index_out=ids)
    assert ids.numpy()[0, 8, 8] == 0
    assert ids.numpy()[0, 0, 0] == -1
    red, green = rgb.numpy()[0, :2, 8, 8]
    assert red > green


def test_planes_are_one_sided():
    """Like SensorCamera (back-face culling on by default), a plane is seen only from its +Z side."""
    builder = newton.ModelBuilder()
    builder.add_ground_plane()
    builder.add_shape_sphere(-1, xform=wp.transform((0.0, 0.0, 0.5), wp.quat_identity()), radius=0.1)
    model = builder.finalize(device=DEVICE)
    camera = RayCastCamera(model, 9, 9, fov_deg=90.0)
    looking_up = wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), math.pi)
    poses = wp.array([wp.transform((0.0, 0.0, -1.0), looking_up)], dtype=wp.transform, device=DEVICE)
    rgb = wp.empty((1, 3, 9, 9), dtype=wp.uint8, device=DEVICE)
    ids = wp.empty((1, 9, 9), dtype=wp.int32, device=DEVICE)
    camera.render(None, poses, rgb, shape_index_out=ids)
    assert ids.numpy()[0, 4, 4] == 1
    assert ids.numpy()[0, 0, 0] == -1
    poses.assign([wp.transform((0.0, 0.0, 2.0), wp.quat_identity())])
    camera.render(None, poses, rgb, shape_index_out=ids)
    assert ids.numpy()[0, 4, 4] == 1
    assert ids.numpy()[0, 0, 0] == 0


def test_srgb_table_rounds_like_the_formula():
    table = raycast.srgb_encode_table().astype(np.float64)
    linear = np.linspace(0.0, 1.0, 1_000_001).astype(np.float32).astype(np.float64)
    entry = table[(linear * raycast.SRGB_LUT_BINS).astype(int)]
    from_table = entry[:, 0] + (linear >= entry[:, 1])
    encoded = np.where(linear <= 0.0031308, linear * 12.92, 1.055 * linear ** (1.0 / 2.4) - 0.055)
    exact = np.floor(encoded * 255.0 + 0.5)
    # Only where the sRGB standard's two break points (0.0031308 linear, 0.04045 encoded) disagree.
    assert (from_table != exact).mean() < 1e-5
    assert np.abs(from_table - exact).max() <= 1


def _small_model() -> newton.Model:
    builder = newton.ModelBuilder()
    builder.add_ground_plane()
    for _ in range(2):
        builder.begin_world()
        builder.add_shape_box(builder.add_body(), hx=0.1, hy=0.1, hz=0.1)
        builder.end_world()
    return builder.finalize(device=DEVICE)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"width": 0}, ValueError, "width"),
        ({"height": 5000}, ValueError, "height"),
        ({"width": 32.0}, TypeError, "width"),
        ({"fov_deg": 0.0}, ValueError, "fov_deg"),
        ({"fov_deg": 180.0}, ValueError, "fov_deg"),
        ({"light_dir": (0.0, 0.0, 0.0)}, ValueError, "light_dir"),
        ({"ambient": 1.5}, ValueError, "ambient"),
        ({"shadow_light_fraction": -0.1}, ValueError, "shadow_light_fraction"),
        ({"background": (0.0, 2.0, 0.0)}, ValueError, "background"),
    ],
)
def test_rejects_bad_construction(kwargs: dict, error: type, match: str):
    with pytest.raises(error, match=match):
        RayCastCamera(_small_model(), **kwargs)


def test_rejects_bad_render_arguments():
    model = _small_model()
    state = model.state()
    camera = RayCastCamera(model, 8, 6)
    poses = wp.array([wp.transform_identity()] * 2, dtype=wp.transform, device=DEVICE)
    rgb = wp.empty((2, 3, 6, 8), dtype=wp.uint8, device=DEVICE)
    camera.render(state.body_q, poses, rgb)
    cases = [
        ((state.body_q, poses, wp.empty((2, 6, 8, 3), dtype=wp.uint8, device=DEVICE)), ValueError, "rgb_out.*shape"),
        ((state.body_q, poses, wp.empty((2, 3, 6, 8), dtype=wp.float32, device=DEVICE)), TypeError, "rgb_out.*dtype"),
        ((state.body_q, poses, np.zeros((2, 3, 6, 8), np.uint8)), TypeError, "rgb_out.*warp array"),
        ((state.body_q, poses[:1], rgb), ValueError, "rgb_out.*shape"),  # one view: rgb_out must hold one
        ((state.body_q, wp.zeros(3, dtype=wp.transform, device=DEVICE), rgb), ValueError, "1 to 2 views"),
        ((state.body_q, wp.zeros(2, dtype=wp.vec3, device=DEVICE), rgb), TypeError, "camera_poses.*dtype"),
        ((state.body_q[:1], poses, rgb), ValueError, "body_q.*shape"),
        ((state.body_q, poses, rgb, wp.empty((2, 6, 8), dtype=wp.float32, device=DEVICE)), ValueError, "depth=False"),
    ]
    for args, error, match in cases:
        with pytest.raises(error, match=match):
            camera.render(*args)
    with pytest.raises(ValueError, match="shape_index_out.*shape"):
        camera.render(state.body_q, poses, rgb, shape_index_out=wp.empty((2, 8, 6), dtype=wp.int32, device=DEVICE))
    depth_camera = RayCastCamera(model, 8, 6, depth=True)
    with pytest.raises(ValueError, match="depth_out"):
        depth_camera.render(state.body_q, poses, rgb)
    with pytest.raises(TypeError, match="depth_out.*dtype"):
        depth_camera.render(state.body_q, poses, rgb, wp.empty((2, 6, 8), dtype=wp.float64, device=DEVICE))


def test_the_first_views_alone_render_as_in_the_full_render(rng):
    """Rendering views 0 .. V-1 of a model of more worlds gives those views of the full render, bit for bit."""
    model, state = _random_scene(rng, world_count=5, objects=4)
    camera = RayCastCamera(model, 16, 12, shadows=True)
    poses = _random_poses(rng, 5)
    full = wp.empty((5, 3, 12, 16), dtype=wp.uint8, device=DEVICE)
    camera.render(state.body_q, poses, full)
    part = wp.full((2, 3, 12, 16), 7, dtype=wp.uint8, device=DEVICE)  # poison
    camera.render(state.body_q, poses[:2], part)
    np.testing.assert_array_equal(part.numpy(), full.numpy()[:2])
    assert len(np.unique(full.numpy()[:2])) > 3  # the views show something


def test_rejects_visible_unsupported_shapes():
    tetrahedron = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    mesh = newton.Mesh(tetrahedron, np.array([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]))
    for visible in (True, False):
        builder = newton.ModelBuilder()
        builder.add_shape_box(builder.add_body(), hx=0.1, hy=0.1, hz=0.1)
        cfg = newton.ModelBuilder.ShapeConfig(is_visible=visible)
        builder.add_shape_mesh(builder.add_body(), mesh=mesh, cfg=cfg)
        model = builder.finalize(device=DEVICE)
        if visible:
            with pytest.raises(ValueError, match="MESH"):
                RayCastCamera(model)
        else:
            assert RayCastCamera(model).slot_count == 1
