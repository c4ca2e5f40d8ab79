"""The differentiable camera: images (colour and depth) as torch functions of body poses, camera poses and shape
colours, batched over worlds, with soft silhouettes (:mod:`monopick.kernels.soft_raycast` says how).

    camera = SoftCamera(env.camera.camera)                     # the env's ray caster: same scene, size, lights
    body_q = wp.to_torch(env.state.body_q).view(N, -1, 7).clone().requires_grad_()
    rgb, depth = camera.render(body_q, camera_poses, edge_px=1.0)   # linear RGB (N, 3, H, W), depth (N, H, W)
    loss = (to_srgb(rgb) - target).square().mean(); loss.backward()  # body_q.grad, camera_poses.grad ...

``edge_px`` is the width ``w`` of the soft edge in pixels: coverage is 1/2 on a silhouette, symmetric about it and
smooth, 0.18 for a ray passing ``w`` pixels outside it (0.82 as far inside), 0 and 1 from ``4 w`` on
(:mod:`monopick.kernels.soft_raycast` gives the formula); as ``w`` goes to 0 the image becomes the hard camera's.
Gradients flow to ``body_q`` (through each shape's world pose), to ``camera_poses`` and to ``colors``; not to
shape sizes, lights or the background. Shape world poses are composed in torch from ``body_q`` and each shape's
pose on its body, so a camera pose that is itself a function (a mount offset on a link, say) differentiates too.
"""

from __future__ import annotations

import math

import newton
import numpy as np
import torch
import warp as wp

from ..kernels import soft_raycast as soft
from ..render.raycaster import RayCastCamera
from .bridge import TapedOp, apply
from .transforms import transform_mul


def srgb_to_linear(c: torch.Tensor) -> torch.Tensor:
    """sRGB values in [0, 1] to linear RGB (Newton's colour convention)."""
    c = c.clamp(0.0, 1.0)
    return torch.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def to_srgb(linear: torch.Tensor) -> torch.Tensor:
    """Linear RGB to sRGB values in [0, 1] (the hard camera's bytes / 255, unrounded); differentiable."""
    c = linear.clamp(1e-7, 1.0)
    return torch.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1.0 / 2.4) - 0.055)


def _unit_rotation(pose: torch.Tensor) -> torch.Tensor:
    """Poses (..., 7) with unit quaternions, float32: the kernels rotate by unit quaternions, and the normalisation
    here carries the gradient of a quaternion's length (none) correctly."""
    pose = pose.to(torch.float32)
    return torch.cat((pose[..., :3], pose[..., 3:] / pose[..., 3:].norm(dim=-1, keepdim=True)), dim=-1)


class _SoftRender(TapedOp):
    name = "SoftCamera.render"
    inputs = {"camera_poses": wp.transform, "shape_poses": wp.transform, "colors": wp.vec3}
    differentiable = frozenset(inputs)

    def __init__(self, camera: SoftCamera, edge_px: float) -> None:
        self.camera, self.edge_px = camera, edge_px

    def outputs(self, inputs):
        n, (h, w) = inputs["camera_poses"].shape[0], (self.camera.height, self.camera.width)
        device = inputs["camera_poses"].device
        rgb = torch.empty(n, 3, h, w, device=device)
        return {"rgb": (rgb, wp.float32), "depth": (torch.empty(n, h, w, device=device), wp.float32)}

    def record(self, views, outputs):
        c = self.camera
        n, h, w = views["camera_poses"].shape[0], c.height, c.width
        layers = [wp.empty((n, h, w, soft.LAYERS), dtype=dtype) for dtype in (wp.int32, float, float)]
        # The layers are constants of the gradient (module doc of soft_raycast): computed off the tape.
        wp.launch(
            soft.soft_layers,
            dim=(n, h * w),
            inputs=[
                views["camera_poses"], views["shape_poses"], c.types, c.sizes, 1.0 / c.focal_px,
                c.margin_px(self.edge_px), w,
            ],
            outputs=layers,
            record_tape=False,
        )  # fmt: skip
        wp.launch(
            soft.soft_shade,
            dim=(n, h * w),
            inputs=[
                views["camera_poses"], views["shape_poses"], views["colors"], c.types, c.sizes, *layers,
                1.0 / c.focal_px, self.edge_px, c.margin_px(self.edge_px),
                c.up, c.ambient_sky, c.ambient_ground, c.to_light, c.light_color, c.background,
            ],
            outputs=[outputs["rgb"], outputs["depth"]],
        )  # fmt: skip


class SoftCamera:
    """A differentiable twin of a :class:`RayCastCamera`: the same model, image size, field of view and lights.

    Args:
        hard: the ray caster to mirror (``env.camera.camera`` for the env's own camera).
    """

    def __init__(self, hard: RayCastCamera) -> None:
        model = hard.model
        self.model, self.device = model, hard.device
        self.width, self.height, self.focal_px = hard.width, hard.height, hard.focal_px
        self.world_count = model.world_count
        visible = (model.shape_flags.numpy() & int(newton.ShapeFlags.VISIBLE)) != 0
        shape_world = model.shape_world.numpy()
        per_world = [
            np.flatnonzero(visible & ((shape_world == w) | (shape_world == -1))) for w in range(self.world_count)
        ]
        if len({len(s) for s in per_world}) != 1:
            raise ValueError("SoftCamera needs every world to hold the same number of visible shapes")
        shapes = np.stack(per_world)  # (N, S) model shape indices, world's own first, then the global ones
        types = model.shape_type.numpy()[shapes[0]]
        if not (types == model.shape_type.numpy()[shapes]).all():
            raise ValueError("SoftCamera needs the same shapes, in the same order, in every world")
        torch_device = wp.device_to_torch(hard.device)
        self.shape_body = torch.as_tensor(model.shape_body.numpy()[shapes], device=torch_device)  # (N, S), -1: world
        self.shape_local = torch.as_tensor(model.shape_transform.numpy()[shapes], device=torch_device)  # (N, S, 7)
        self.types = wp.array(types.astype(np.int32), dtype=wp.int32, device=hard.device)
        self.sizes = wp.array(model.shape_scale.numpy()[shapes[0]], dtype=wp.vec3, device=hard.device)
        self.base_colors = srgb_to_linear(torch.as_tensor(model.shape_color.numpy()[shapes], device=torch_device))
        self.up, self.ambient_sky, self.ambient_ground = hard.up, hard.ambient_sky, hard.ambient_ground
        self.to_light, self.light_color = hard.to_light, hard.light_color
        bg = np.array([hard.background[i] for i in range(3)], dtype=np.float64) / 255.0
        self.background = wp.vec3(*srgb_to_linear(torch.tensor(bg)).tolist())

    @staticmethod
    def margin_px(edge_px: float) -> float:
        """How far [px] outside a silhouette a shape still counts as covering (exp(-16): nothing left)."""
        return 4.0 * edge_px

    def shape_poses(self, body_q: torch.Tensor) -> torch.Tensor:
        """World poses (N, S, 7) of every world's visible shapes from body poses ``body_q`` (N, B, 7), world frame,
        Newton's per-model body order split by world; differentiable."""
        n = self.shape_body.shape[0]
        flat = body_q.reshape(-1, 7)
        if flat.shape[0] != self.model.body_count:
            raise ValueError(f"body_q holds {flat.shape[0]} body poses, the model {self.model.body_count}")
        on_body = self.shape_body >= 0
        world = self.shape_local
        moved = transform_mul(flat[self.shape_body.clamp_min(0)], self.shape_local)
        return torch.where(on_body[..., None], moved, world).reshape(n, -1, 7)

    def render(
        self,
        body_q: torch.Tensor,
        camera_poses: torch.Tensor,
        colors: torch.Tensor | None = None,
        edge_px: float = 1.0,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Linear RGB (V, 3, H, W) and depth along the viewing axis (V, H, W) [m, 0 where nothing covers] of worlds
        0 .. V-1, V = ``len(camera_poses)``.

        Args:
            body_q: (N, B, 7) (or (N * B, 7)) world-frame body poses [m], position then quaternion x, y, z, w.
            camera_poses: (V, 7) world-frame camera poses; a camera looks along its -z, +y up.
            colors: (N, S, 3) linear-RGB shape albedo (default: the model's colours, linearised).
            edge_px: soft edge width [px], > 0.
        """
        if not edge_px > 0.0 or not math.isfinite(edge_px):
            raise ValueError(f"edge_px must be a positive number of pixels, got {edge_px!r}")
        views = camera_poses.shape[0]
        if camera_poses.shape != (views, 7) or not 1 <= views <= self.world_count:
            raise ValueError(
                f"camera_poses must be (V, 7) with 1 <= V <= {self.world_count}, got {tuple(camera_poses.shape)}"
            )
        poses = self.shape_poses(body_q)[:views]
        colors = self.base_colors if colors is None else colors
        rgb, depth = apply(
            _SoftRender(self, float(edge_px)),
            camera_poses=_unit_rotation(camera_poses).contiguous(),
            shape_poses=_unit_rotation(poses).contiguous(),
            colors=colors[:views].to(torch.float32).contiguous(),
        )
        return rgb, depth
