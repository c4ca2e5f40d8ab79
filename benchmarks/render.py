"""Throughput of RayCastCamera against Newton's SensorCamera on the same states and camera poses.

Prints one JSON line per (num_envs, size) and a markdown table at the end. Both renderers draw colour for every
world once per frame; Newton's frame also refits its shape BVH (it must, whenever bodies move), reported
separately. Warm-up frames are excluded; each repeat synchronises the device, runs a batch of frames,
synchronises again and takes the wall time; the median repeat is reported.

    python -m benchmarks.render                                        # CPU defaults, about a minute
    python -m benchmarks.render --num-envs 256 1024 4096 16384 --sizes 64 128   # GPU sweep
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable

import newton
import numpy as np
import warp as wp
from newton.sensors import SensorCamera

from benchmarks.common import median_seconds
from kernels import raycast
from monopick.render.camera import look_at
from monopick.render.raycaster import RayCastCamera, tile_divides
from monopick.sim.config import resolve_device


def standin_scene(
    num_envs: int, device: wp.context.Device
) -> tuple[newton.Model, newton.State, np.ndarray, np.ndarray]:
    """An arm-like scene: ground plane, table, a 21-link chain of capsules/cylinders/boxes, two cubes.

    Returns the model, a state with per-world jittered poses, and each world's camera position and look-at
    target [m], shape ``(num_envs, 3)`` each: side-on, arm and table in view.
    """
    rng = np.random.default_rng(0)
    world = newton.ModelBuilder()
    world.add_shape_box(
        -1,
        xform=wp.transform((0.0, 0.8, -0.025), wp.quat_identity()),
        hx=0.4,
        hy=0.4,
        hz=0.025,
        color=(0.55, 0.38, 0.22),
    )
    for link in range(21):
        body = world.add_body()
        color = (0.62, 0.66, 0.72) if link < 18 else (0.15, 0.15, 0.15)
        if link % 3 == 0:
            world.add_shape_capsule(body, radius=0.05, half_height=0.06, color=color)
        elif link % 3 == 1:
            world.add_shape_cylinder(body, radius=0.045, half_height=0.05, color=color)
        else:
            world.add_shape_box(body, hx=0.03, hy=0.04, hz=0.05, color=color)
    for half, color in ((0.02, (0.9, 0.9, 0.9)), (0.0375, (1.0, 0.0, 1.0))):
        world.add_shape_box(world.add_body(), hx=half, hy=half, hz=half, color=color)
    builder = newton.ModelBuilder()
    builder.replicate(world, num_envs)
    builder.add_ground_plane(height=-0.75, color=(0.3, 0.32, 0.35))
    model = builder.finalize(device=device)
    state = model.state()

    bodies_per_world = 23
    q = np.zeros((num_envs, bodies_per_world, 7), dtype=np.float32)
    s = np.linspace(0.0, 1.0, 21)
    # The chain arcs from the base up and over towards the table, jittered per world.
    jitter = rng.normal(0.0, 0.03, (num_envs, 1, 3))
    q[:, :21, 0] = 0.1 * np.sin(3.0 * s)
    q[:, :21, 1] = 0.6 * s
    q[:, :21, 2] = 0.7 * np.sin(np.pi * s) * (1.0 - 0.4 * s)
    q[:, :21, :3] += jitter * s[None, :, None]
    q[:, 21, :3] = [0.0, 0.7, 0.02]
    q[:, 22, :3] = [0.0, 0.9, 0.0375]
    q[:, 21:, :2] += rng.uniform(-0.1, 0.1, (num_envs, 2, 2))
    quat = rng.normal(size=(num_envs, bodies_per_world, 4))
    q[..., 3:] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    q[:, 21:, 3:] = [0.0, 0.0, 0.0, 1.0]
    state.body_q.assign(q.reshape(-1, 7))
    targets = np.tile([0.0, 0.55, 0.15], (num_envs, 1))
    return model, state, targets + [0.8, -0.3, 0.5], targets


def monopick_scene(
    num_envs: int, device: wp.context.Device
) -> tuple[newton.Model, newton.State, np.ndarray, np.ndarray]:
    """The project's own scene (``monopick.sim.scene.build_scene``) at its initial state, seen from above the table
    like an eye-in-hand camera: camera positions and targets as for :func:`standin_scene`."""
    try:
        from monopick.sim.scene import build_scene  # noqa: PLC0415
    except ImportError as exc:
        raise SystemExit(f"--scene monopick needs monopick.sim.scene.build_scene: {exc}") from exc
    model, _ = build_scene(num_envs, device=str(device))
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    targets = np.tile([0.0, 0.8, 0.0], (num_envs, 1))
    return model, state, targets + [0.0, -0.25, 0.45], targets


def camera_poses(eyes: np.ndarray, targets: np.ndarray, device: wp.context.Device) -> wp.array:
    """One camera per world at ``eyes`` jittered by 5 cm, looking at ``targets``."""
    rng = np.random.default_rng(1)
    eyes = eyes + rng.normal(0.0, 0.05, eyes.shape)
    return wp.array([look_at(e, t) for e, t in zip(eyes, targets, strict=True)], dtype=wp.transform, device=device)


def time_frames(frame: Callable[[], None], device: wp.context.Device, repeats: int, warmup: int) -> float:
    """Median wall time of one frame [s] over ``repeats`` batches, each long enough (~50 ms) to time reliably."""
    for _ in range(warmup):
        frame()
    single = median_seconds(frame, device, steps=1, warmup=0, repeats=1)
    batch = max(1, min(100, math.ceil(0.05 / max(single, 1e-6))))
    return median_seconds(frame, device, steps=batch, warmup=0, repeats=repeats) / batch


def kernel_times(frame: Callable[[], None], frames: int = 20) -> dict[str, float]:
    """Mean GPU time per frame of each kernel ``frame`` launches [ms] (CUDA activity timing; CUDA devices only)."""
    frame()
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    for _ in range(frames):
        frame()
    totals: dict[str, float] = {}
    for result in wp.timing_end():
        name = result.name.removeprefix("forward kernel ")
        totals[name] = totals.get(name, 0.0) + result.elapsed / frames
    return totals


def bench(args: argparse.Namespace, num_envs: int, size: int, device: wp.context.Device) -> dict:
    build = monopick_scene if args.scene == "monopick" else standin_scene
    model, state, eyes, targets = build(num_envs, device)
    poses = camera_poses(eyes, targets, device)
    row = {"device": str(device), "scene": args.scene, "num_envs": num_envs, "size": size, "shadows": args.shadows}
    row["fast_math"] = args.fast_math

    camera = RayCastCamera.like_sensor_camera(model, size, size, args.fov, shadows=args.shadows)
    rgb = wp.empty((num_envs, 3, size, size), dtype=wp.uint8, device=device)
    row["slots_per_world"] = camera.slot_count / num_envs
    # Every tuning asked for is timed ("tunings"); the row's figure is the camera's default tuning if it was among
    # them, else the first.
    default = (camera.pixel_tile, camera.block_dim)
    tunings = []
    tiles = [t for t in args.tiles or [camera.pixel_tile] if tile_divides(t, size, size)]
    if not tiles:
        raise SystemExit(f"none of the tiles {args.tiles} divides {size}x{size}")
    for tile in tiles:
        for block_dim in args.block_dims or [camera.block_dim]:
            camera.pixel_tile, camera.block_dim = tile, block_dim
            ms = 1e3 * time_frames(lambda: camera.render(state.body_q, poses, rgb), device, args.repeats, args.warmup)
            is_default = (tile, block_dim) == default
            tunings.append({"tile": f"{tile[0]}x{tile[1]}", "block_dim": block_dim, "ms": ms, "default": is_default})
    chosen = next((t for t in tunings if t["default"]), tunings[0])
    seconds = 1e-3 * chosen["ms"]
    row.update(tile=chosen["tile"], block_dim=chosen["block_dim"])
    row["ours_ms"] = chosen["ms"]
    row["ours_images_per_s"] = num_envs / seconds
    row["ours_bytes_per_s"] = rgb.capacity / seconds
    if len(tunings) > 1:
        row["tunings"] = tunings
    camera.pixel_tile, camera.block_dim = default
    if args.kernel_times:
        row["ours_kernel_ms"] = kernel_times(lambda: camera.render(state.body_q, poses, rgb))

    if not args.no_newton:
        sensor = SensorCamera(model)
        sensor.create_default_light(enable_shadows=args.shadows)
        config = SensorCamera.RenderConfig(enable_shadows=args.shadows)
        # Square images: the vertical field of view SensorCamera takes equals the horizontal one.
        rays = SensorCamera.compute_camera_rays_pinhole(size, size, camera_fov=math.radians(args.fov), device=device)
        color = sensor.allocate_image_color(num_envs, size, size)

        def render_only() -> None:
            sensor.update(state, poses, rays, color_image=color, render_config=config)

        def refit_and_render() -> None:
            model.bvh_refit_shapes(state)
            render_only()

        render_s = time_frames(render_only, device, args.repeats, args.warmup)
        frame_s = time_frames(refit_and_render, device, args.repeats, args.warmup)
        row["newton_ms"] = 1e3 * frame_s
        row["newton_render_only_ms"] = 1e3 * render_s
        row["newton_images_per_s"] = num_envs / frame_s
        row["newton_bytes_per_s"] = color.capacity / frame_s
        row["speedup"] = frame_s / seconds
        if args.kernel_times:
            row["newton_kernel_ms"] = kernel_times(refit_and_render)
    return row


def markdown(rows: list[dict]) -> str:
    lines = [
        "| device | N | size | tile | block | ours ms | ours img/s | ours GB/s | Newton ms (refit+render) "
        "| Newton render ms | Newton img/s | speed-up |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        newton_cols = (
            f"{r['newton_ms']:.3f} | {r['newton_render_only_ms']:.3f} | {r['newton_images_per_s']:,.0f} | "
            f"{r['speedup']:.2f}x"
            if "newton_ms" in r
            else "- | - | - | -"
        )
        lines.append(
            f"| {r['device']} | {r['num_envs']} | {r['size']} | {r['tile']} | {r['block_dim']} | {r['ours_ms']:.3f} | "
            f"{r['ours_images_per_s']:,.0f} | "
            f"{r['ours_bytes_per_s'] / 1e9:.3f} | {newton_cols} |"
        )
    tuned = [(r, t) for r in rows for t in r.get("tunings", [])]
    if tuned:
        lines += [
            "",
            "| device | N | size | tile | block | ours ms | ours img/s |",
            "|---|---:|---:|---|---:|---:|---:|",
        ]
        for r, t in tuned:
            mark = " (default)" if t["default"] else ""
            lines.append(
                f"| {r['device']} | {r['num_envs']} | {r['size']} | {t['tile']}{mark} | {t['block_dim']} | "
                f"{t['ms']:.3f} | {r['num_envs'] / (1e-3 * t['ms']):,.0f} |"
            )
    profiled = [r for r in rows if "ours_kernel_ms" in r]
    if profiled:
        lines += ["", "| device | N | size | renderer | kernel | GPU ms per frame |", "|---|---:|---:|---|---|---:|"]
        for r in profiled:
            for who in ("ours", "newton"):
                for name, ms in r.get(f"{who}_kernel_ms", {}).items():
                    lines.append(f"| {r['device']} | {r['num_envs']} | {r['size']} | {who} | {name} | {ms:.4f} |")
    return "\n".join(lines)


def _tile(text: str) -> tuple[int, int]:
    """``"8x4"`` -> ``(8, 4)``."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a tile is WIDTHxHEIGHT in pixels, e.g. 8x4; got {text!r}") from None
    return width, height


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 4, 16], help="worlds (= views) per frame")
    parser.add_argument("--sizes", type=int, nargs="+", default=[64], help="square image side [px]")
    parser.add_argument("--fov", type=float, default=75.0, help="horizontal field of view [deg]")
    parser.add_argument("--scene", choices=["standin", "monopick"], default="standin")
    parser.add_argument("--shadows", action="store_true", help="cast shadow rays in both renderers")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--no-newton", action="store_true", help="time RayCastCamera only")
    parser.add_argument(
        "--tiles",
        type=_tile,
        nargs="+",
        help="pixel tiles WxH of ours to time, those that divide the image (default: the camera's own)",
    )
    parser.add_argument(
        "--block-dims", type=int, nargs="+", help="GPU block sizes of ours to time (default: the camera's own)"
    )
    parser.add_argument(
        "--fast-math", action="store_true", help="compile our kernels with CUDA fast math (approximate div and sqrt)"
    )
    parser.add_argument(
        "--kernel-times",
        action="store_true",
        help="also report each kernel's GPU time per frame, ours and Newton's (CUDA devices only)",
    )
    parser.add_argument("--device", default=None, help="warp device; default cuda:0 if present, else cpu")
    args = parser.parse_args()

    wp.config.quiet = True
    if args.fast_math:
        wp.set_module_options({"fast_math": True}, module=raycast)
    device = wp.get_device(resolve_device(args.device))
    if args.kernel_times and not device.is_cuda:
        raise SystemExit(f"--kernel-times needs a CUDA device (CUDA activity timing); got {device}")
    rows = []
    for size in args.sizes:
        for num_envs in args.num_envs:
            row = bench(args, num_envs, size, device)
            print(json.dumps(row), flush=True)
            rows.append(row)
    print()
    print(markdown(rows))


if __name__ == "__main__":
    main()
