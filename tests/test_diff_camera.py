"""The differentiable camera: it becomes the hard camera as the edge narrows, and its gradients (poses, camera,
colours) agree with central finite differences on random scenes; the torch bridge refuses what it cannot do."""

import math

import newton
import numpy as np
import pytest
import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv
from monopick.diff.bridge import TapedOp, apply
from monopick.diff.camera import SoftCamera, to_srgb
from monopick.render.camera import look_at
from monopick.render.raycaster import RayCastCamera


def test_the_soft_image_becomes_the_hard_one_as_the_edge_narrows(rng):
    env = PickPlaceEnv(EnvConfig(num_envs=3, device="cpu", image_size=32, seed=int(rng.integers(1000))))
    hard = env.reset()["rgb"].float()
    camera = SoftCamera(env.camera.camera)
    body_q = wp.to_torch(env.state.body_q).view(3, -1, 7)
    poses = body_q[:, env.index.camera]
    off = []
    for edge in (1.0, 0.1, 0.01):
        rgb, _ = camera.render(body_q, poses, edge_px=edge)
        off.append(float(((to_srgb(rgb) * 255 - hard).abs().amax(1) > 1.5).float().mean()))
    assert off[0] > off[1] > off[2] and off[2] < 0.01, off  # only pixels ever closer to a silhouette differ
    rgb, depth = camera.render(body_q, poses, edge_px=1.0)
    assert depth.shape == (3, 32, 32) and (depth > 0.05).float().mean() > 0.9


def test_coverage_one_edge_width_off_a_silhouette_is_the_documented_0_18_and_0_82(rng):
    """A white sphere under ambient light alone over black: a pixel's linear value is its coverage. At a ray that
    passes ``w`` pixels outside the silhouette (``m`` from a dense float64 search of ``min_t sdf / t``), coverage
    is ``(exp(-1) - exp(-16)) / (1 - exp(-16)) / 2 = 0.18``, 0.82 as far inside, and 0 and 1 from ``4 w`` on."""
    radius, distance, size = rng.uniform(0.05, 0.15), rng.uniform(0.8, 1.2), 48
    builder = newton.ModelBuilder()
    builder.begin_world()
    builder.add_shape_sphere(builder.add_body(), radius=radius, color=(1.0, 1.0, 1.0))
    builder.end_world()
    model = builder.finalize(device="cpu")
    hard = RayCastCamera(model, size, size, fov_deg=40.0, ambient=1.0, light_color=0.0, background=(0.0, 0.0, 0.0))
    camera = SoftCamera(hard)
    body_q = torch.tensor([[0.0, 0, 0, 0, 0, 0, 1]])
    pose = torch.tensor([list(look_at((0, 1e-9, distance), (0, 0, 0)))])  # a hair off +z: look_at needs a sideways
    t = np.linspace(0.5 * distance, 1.5 * distance, 400001)
    row = size // 2

    def gap_px(col: int) -> float:
        d = np.array([(col + 0.5 - size / 2), -(row + 0.5 - size / 2), -hard.focal_px])
        d /= np.linalg.norm(d)
        sdf = np.linalg.norm(t[:, None] * d - [0.0, 0.0, -distance], axis=1) - radius
        return float((sdf / t).min() * hard.focal_px / -d[2])

    gaps = np.array([gap_px(col) for col in range(size)])
    at_w = 0.5 * (math.exp(-1) - math.exp(-16)) / (1 - math.exp(-16))
    for side, expected in ((1.0, at_w), (-1.0, 1.0 - at_w)):
        col = int(np.argmin(np.abs(gaps - 2.0 * side)))
        for widths, coverage in ((1.0, expected), (4.0, 0.5 - 0.5 * side)):
            rgb, _ = camera.render(body_q, pose, edge_px=abs(gaps[col]) / widths)
            assert float(rgb[0, 0, row, col]) == pytest.approx(coverage, abs=2e-3), (side, widths)
    assert at_w == pytest.approx(0.18, abs=0.005)


def _random_scene(rng, worlds: int = 2, kinds=("box", "sphere", "capsule", "cylinder")):
    """Soft primitives on free bodies at random poses over a hard ground plane, with a camera looking at them. They
    never interpenetrate: where two surfaces cross, the nearest one changes without a silhouette (a jump that no
    soft edge smooths)."""
    builder = newton.ModelBuilder()
    builder.add_ground_plane(color=(0.4, 0.5, 0.3))
    for _ in range(worlds):
        builder.begin_world()
        for kind in kinds:
            body = builder.add_body()
            size = rng.uniform(0.03, 0.07, 3)
            color = tuple(rng.uniform(0.2, 1.0, 3))
            if kind == "box":
                builder.add_shape_box(body, hx=size[0], hy=size[1], hz=size[2], color=color)
            elif kind == "sphere":
                builder.add_shape_sphere(body, radius=size[0], color=color)
            elif kind == "capsule":
                builder.add_shape_capsule(body, radius=size[0] * 0.6, half_height=size[1], color=color)
            else:
                builder.add_shape_cylinder(body, radius=size[0], half_height=size[1], color=color)
        builder.end_world()
    model = builder.finalize(device="cpu")
    body_q = torch.zeros(model.body_count, 7)
    corners = torch.tensor([[-0.15, -0.15, 0.2], [0.15, -0.15, 0.2], [-0.15, 0.15, 0.2], [0.15, 0.15, 0.2]])
    jitter = torch.as_tensor(rng.uniform(-0.02, 0.02, (model.body_count, 3)), dtype=torch.float32)
    body_q[:, :3] = corners[: len(kinds)].repeat(worlds, 1) + jitter  # 30 cm apart, each within 13 cm of its centre
    quat = torch.as_tensor(rng.normal(size=(model.body_count, 4)), dtype=torch.float32)
    body_q[:, 3:] = quat / quat.norm(dim=1, keepdim=True)
    eyes = [rng.uniform([-0.2, -0.2, 0.55], [0.2, 0.2, 0.65]) for _ in range(worlds)]
    cams = torch.tensor([list(look_at(e, (0.0, 0.0, 0.15))) for e in eyes], dtype=torch.float32)
    return model, body_q.view(worlds, -1, 7), cams


def directional_check(loss_of, params: list[torch.Tensor], rng, h: float = 1e-3, tries: int = 6) -> list[float]:
    """Errors of the analytic directional derivative of ``loss_of(*params)`` against a central difference of step
    ``h`` along random unit directions, relative to the larger of the difference and 2 % of the gradient's norm
    (the float32 renders carry ~1e-7 of rounding: a smaller step drowns in it, and a direction along which the
    loss hardly changes says nothing)."""
    leaves = [p.detach().clone().requires_grad_(True) for p in params]
    loss_of(*leaves).backward()
    scale = torch.sqrt(sum((leaf.grad.double() ** 2).sum() for leaf in leaves)).item()
    errors = []
    for _ in range(tries):
        directions = [torch.as_tensor(rng.normal(size=p.shape), dtype=torch.float32) for p in params]
        norm = torch.sqrt(sum((v * v).sum() for v in directions))
        directions = [v / norm for v in directions]
        analytic = sum((leaf.grad * v).sum() for leaf, v in zip(leaves, directions, strict=True)).item()
        plus = loss_of(*(p + h * v for p, v in zip(params, directions, strict=True))).item()
        minus = loss_of(*(p - h * v for p, v in zip(params, directions, strict=True))).item()
        numeric = (plus - minus) / (2 * h)
        errors.append(abs(analytic - numeric) / max(abs(numeric), 0.02 * scale))
    return errors


def test_gradients_match_central_differences_and_a_wrong_one_is_caught(rng):
    """Silhouettes, occlusion and colours of every soft primitive: the directional derivative of a weighted image
    sum along random directions of all inputs (body poses, camera poses, colours). Lit by ambient light alone, so
    that a box's faces share one colour and its creases (jumps in the hard image too) stay out of the way."""
    model, body_q, cams = _random_scene(rng)
    camera = SoftCamera(RayCastCamera(model, 48, 40, fov_deg=60.0, ambient=1.0, light_color=0.0))
    weights = torch.as_tensor(rng.uniform(0, 1, (2, 3, 40, 48)), dtype=torch.float64)
    colors = camera.base_colors.clone()

    def loss_of(bq, cam, col):  # summed in float64: float32 sums would drown a small step in rounding
        rgb, _ = camera.render(bq, cam, colors=col, edge_px=1.0)
        return (rgb.double() * weights).sum()

    errors = sorted(directional_check(loss_of, [body_q, cams, colors], rng, tries=8))
    # Coverage inside a silhouette follows the distance to its nearest edge, which has a ridge (a kink) where the
    # nearest edge changes, in the middle of a silhouette narrower than twice the margin: a step that straddles one
    # sees a slope the gradient has on neither side, so a few directions in eight may be off by several %.
    assert errors[3] < 0.02 and errors[5] < 0.06, errors
    bq = body_q.clone().requires_grad_(True)
    loss_of(bq, cams, colors).backward()
    assert bq.grad.abs().sum() > 0 and torch.isfinite(bq.grad).all()

    def wrong_loss_of(bq, cam, col):  # the same loss with a gradient 20 % too large
        return loss_of(*(x + 0.2 * (x - x.detach()) for x in (bq, cam, col)))

    assert sorted(directional_check(wrong_loss_of, [body_q, cams, colors], rng, tries=8))[3] > 0.02  # it can fail


@pytest.mark.parametrize("kinds", [("sphere", "capsule", "box"), ("box",) * 4], ids=["curved-and-box", "boxes"])
def test_shaded_pixels_differentiate_as_central_differences_say(rng, kinds):
    """Shading too (a directional light): pixel by pixel, the derivative of the colour along a random direction of
    the body poses, camera poses and colours against a central difference of 3e-4. A lit image has points where it
    is not smooth (the Lambert kink where a surface turns from the light; a curved surface's normal just inside its
    silhouette, which turns like the square root of the distance in), and a step that straddles one sees a slope the
    gradient has on neither side: 95 % of the pixels that change must agree within 2 %, and a wrong gradient fails.
    (A box's light at a near miss taken where the search left ``t*``, not where ``t*`` moves, failed this on 5 of
    12 scenes of boxes.)"""
    model, body_q, cams = _random_scene(rng, kinds=kinds)
    camera = SoftCamera(RayCastCamera(model, 24, 20, fov_deg=60.0))
    params = [body_q, cams, camera.base_colors.clone()]
    directions = [torch.as_tensor(rng.normal(size=p.shape), dtype=torch.float32) for p in params]
    norm = torch.sqrt(sum((v * v).sum() for v in directions))
    directions = [v / norm for v in directions]
    h = 3e-4

    def render(*inputs):
        return camera.render(inputs[0], inputs[1], colors=inputs[2], edge_px=1.5)[0].double()

    plus = render(*(p + h * v for p, v in zip(params, directions, strict=True)))
    minus = render(*(p - h * v for p, v in zip(params, directions, strict=True)))
    numeric = ((plus - minus) / (2 * h)).flatten()
    changing = (numeric.abs() > 0.05).nonzero().flatten()
    picked = changing[torch.as_tensor(rng.permutation(len(changing))[:40])]
    agree = wrong = 0
    for pixel in picked.tolist():  # one forward per pixel: the bridge replays a tape once
        leaves = [p.clone().requires_grad_(True) for p in params]
        grads = torch.autograd.grad(render(*leaves).flatten()[pixel], leaves)
        analytic = sum((g.double() * v.double()).sum() for g, v in zip(grads, directions, strict=True)).item()
        agree += abs(analytic - numeric[pixel].item()) < 0.02 * abs(numeric[pixel].item()) + 1e-3
        wrong += abs(1.2 * analytic - numeric[pixel].item()) < 0.02 * abs(numeric[pixel].item()) + 1e-3
    assert len(picked) >= 20 and agree >= 0.95 * len(picked) and wrong < 0.5 * len(picked), (agree, wrong, len(picked))


def test_colour_gradients_are_exact_and_the_bridge_refuses_what_it_cannot_do(rng):
    model, body_q, cams = _random_scene(rng)
    camera = SoftCamera(RayCastCamera(model, 16, 12, fov_deg=60.0))
    colors = camera.base_colors.clone().requires_grad_(True)
    rgb, _ = camera.render(body_q, cams, colors=colors, edge_px=1.0)
    rgb.sum().backward(retain_graph=True)
    grad = colors.grad.clone()
    with torch.no_grad():  # the image is linear in the colours: a finite step of any size agrees
        step = torch.zeros_like(colors)
        step[0, 1, 2] = 0.3
        bumped, _ = camera.render(body_q, cams, colors=colors + step, edge_px=1.0)
    assert float(bumped.sum() - rgb.sum()) == pytest.approx(0.3 * float(grad[0, 1, 2]), rel=1e-4)
    with pytest.raises(RuntimeError, match="backward ran twice"):
        rgb.sum().backward()
    cams = cams.clone().requires_grad_(True)
    rgb, _ = camera.render(body_q, cams)
    with torch.no_grad():
        cams.add_(0.01)  # edited in place before the backward: its gradient would be of another pose
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        rgb.sum().backward()
    with pytest.raises(ValueError, match="edge_px"):
        camera.render(body_q, cams.detach(), edge_px=0.0)


class _Twice(TapedOp):
    name = "twice"
    inputs = {"x": wp.float32, "k": wp.float32}
    differentiable = frozenset({"x"})

    def outputs(self, inputs):
        return {"y": (torch.empty_like(inputs["x"]), wp.float32)}

    def record(self, views, outputs):
        wp.launch(_twice, dim=views["x"].shape[0], inputs=[views["x"]], outputs=[outputs["y"]])
        self.seen = views


@wp.kernel
def _twice(x: wp.array(dtype=float), y: wp.array(dtype=float)):
    i = wp.tid()
    y[i] = 2.0 * x[i] * x[i]


def test_the_bridge_reads_inputs_in_place_and_lands_gradients_in_grad():
    op = _Twice()
    x = torch.tensor([1.0, -2.0, 3.0], requires_grad=True)
    (y,) = apply(op, x=x, k=torch.zeros(1))
    assert op.seen["x"].ptr == x.data_ptr()  # a view of the torch tensor, not a copy
    y.sum().backward()
    torch.testing.assert_close(x.grad, 4.0 * x.detach())
    with pytest.raises(ValueError, match=r"no gradient with respect to \['k'\]"):
        apply(op, x=x, k=torch.zeros(1, requires_grad=True))
    with pytest.raises(TypeError, match="missing"):
        apply(op, x=x)
