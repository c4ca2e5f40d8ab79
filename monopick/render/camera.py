"""Cameras for the environment: one interface, two back ends, and the third-person view beside the table.

- ``"warp"`` (default): :class:`monopick.render.raycaster.RayCastCamera`, our ray caster specialised for this scene.
- ``"newton"``: Newton's :class:`newton.sensors.SensorCamera`, kept as the reference.

Both write uint8 (N, 3, H, W) images in place into a buffer the caller owns (a torch tensor seen through
``wp.from_torch``), looking along the camera frame's -z axis with +y up. :class:`ThirdPersonView` is the one
third-person view that episode videos and evaluation's failure GIFs show.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import newton
import numpy as np
import torch
import warp as wp
from newton.sensors import SensorCamera

from ..kernels.look import ViewLook
from .raycaster import RayCastCamera


def look_at(eye: Sequence[float], target: Sequence[float]) -> wp.transform:
    """Camera pose at ``eye`` whose -Z axis points at ``target``, +Y as close to world +Z as possible."""
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    rot = np.stack([right, np.cross(right, forward), -forward], axis=1)
    return wp.transform(wp.vec3(*eye), wp.quat_from_matrix(wp.mat33(*rot.ravel())))


@wp.kernel
def unpack_rgba(packed_in: wp.array3d(dtype=wp.uint32), rgb_out: wp.array4d(dtype=wp.uint8)):
    """Packed ``R | G<<8 | B<<16 | A<<24`` (N, H, W) into channel-first uint8 (N, 3, H, W)."""
    view, row, col = wp.tid()
    p = packed_in[view, row, col]
    rgb_out[view, 0, row, col] = wp.uint8(p & wp.uint32(0xFF))
    rgb_out[view, 1, row, col] = wp.uint8((p >> wp.uint32(8)) & wp.uint32(0xFF))
    rgb_out[view, 2, row, col] = wp.uint8((p >> wp.uint32(16)) & wp.uint32(0xFF))


class NewtonCamera:
    """Newton's ray-traced SensorCamera behind the environment's camera interface (the reference renderer)."""

    def __init__(self, model: newton.Model, width: int, height: int, fov_deg: float) -> None:
        self.model = model
        self.sensor = SensorCamera(model)
        self.sensor.create_default_light(enable_shadows=False)
        vertical_fov = 2.0 * math.atan(math.tan(math.radians(fov_deg) / 2.0) * height / width)
        self.rays = SensorCamera.compute_camera_rays_pinhole(
            width, height, camera_fov=vertical_fov, device=model.device
        )
        self.packed = self.sensor.allocate_image_color(model.world_count, width, height)

    def render(
        self, state: newton.State, camera_poses: wp.array, rgb_out: wp.array, depth_out: wp.array | None = None
    ) -> None:
        """Render every world's view into ``rgb_out`` (N, 3, H, W) uint8; ``camera_poses`` (N,) world transforms."""
        # The sensor ray-casts against the model's shape BVH, which follows the bodies only when refitted.
        self.model.bvh_refit_shapes(state)
        self.sensor.update(state, camera_poses, self.rays, color_image=self.packed)
        wp.launch(unpack_rgba, dim=self.packed.shape, inputs=[self.packed], outputs=[rgb_out], device=self.model.device)


class WarpCamera:
    """Our ray caster (:mod:`monopick.render.raycaster`) behind the same interface, with optional depth and shadows."""

    def __init__(
        self, model: newton.Model, width: int, height: int, fov_deg: float, depth: bool = False, shadows: bool = False
    ) -> None:
        self.camera = RayCastCamera(model, width=width, height=height, fov_deg=fov_deg, depth=depth, shadows=shadows)

    def render(
        self, state: newton.State, camera_poses: wp.array, rgb_out: wp.array, depth_out: wp.array | None = None,
        look: ViewLook | None = None,
    ) -> None:  # fmt: skip
        """Render every world's view into ``rgb_out`` (N, 3, H, W) uint8 and, if given, ``depth_out`` (N, H, W);
        ``look``: per-view perturbations (:mod:`monopick.render.appearance`)."""
        self.camera.render(state.body_q, camera_poses, rgb_out, depth_out, look=look)


def make_camera(
    name: str, model: newton.Model, width: int, height: int, fov_deg: float, depth: bool = False, shadows: bool = False
) -> NewtonCamera | WarpCamera:
    """The camera back end called ``name`` (``EnvConfig.renderer``: ``"warp"`` or ``"newton"``); depth and shadows
    need ``"warp"``."""
    if name == "newton":
        if depth or shadows:
            raise ValueError("the 'newton' renderer here renders colour only, without shadows")
        return NewtonCamera(model, width, height, fov_deg)
    if name == "warp":
        return WarpCamera(model, width, height, fov_deg, depth=depth, shadows=shadows)
    if name == "none":
        raise ValueError("renderer 'none' builds no camera: choose 'warp' or 'newton' to render images")
    raise ValueError(f"unknown renderer {name!r}; choose 'warp' or 'newton'")


THIRD_PERSON_FOV_DEG = 60.0
"""Horizontal field of view of the third-person view [deg]."""


def third_person_pose(table_center: Sequence[float]) -> wp.transform:
    """A fixed camera beside the table whose top is centred at ``table_center`` (x, y, z) [m], seeing the arm, the
    table top and both cubes (the paper's Figures 1, 4)."""
    tx, ty, _ = table_center
    return look_at((tx + 1.0, ty - 0.2, 0.75), (tx - 0.05, ty - 0.3, 0.2))


class ThirdPersonView:
    """The first ``views`` worlds seen from :func:`third_person_pose` at :data:`THIRD_PERSON_FOV_DEG`, ``size`` px
    square, by the back end ``renderer`` (with shadows where it casts them: ``"warp"``).

    Attributes:
        frames: uint8 (views, 3, size, size) on the model's device, rewritten by every :meth:`render`.
    """

    def __init__(
        self, model: newton.Model, table_center: Sequence[float], views: int, size: int, renderer: str = "warp"
    ) -> None:
        shadows = renderer == "warp"
        self.camera = make_camera(renderer, model, size, size, THIRD_PERSON_FOV_DEG, shadows=shadows)
        self.poses = wp.array([third_person_pose(table_center)] * views, dtype=wp.transform, device=model.device)
        self.frames = torch.zeros(views, 3, size, size, dtype=torch.uint8, device=wp.device_to_torch(model.device))
        self._frames_out = wp.from_torch(self.frames)

    def render(self, state: newton.State) -> torch.Tensor:
        """Render ``state`` into :attr:`frames` and return it."""
        self.camera.render(state, self.poses, self._frames_out)
        return self.frames
