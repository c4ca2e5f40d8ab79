"""Demo 2: camera-mount calibration. The eye-in-hand camera sits on the last wrist link (``wrist_3_link``) at a mount
offset and rotation. Each world's arm takes ``views`` joint configurations near its start pose; the hard camera's
images there, with the true mount, are the targets. From a guess off by up to 1 cm and 2 deg, the mount (the same
in every view of a world) is recovered by gradient descent on the soft images' loss over all views (the soft edge
narrowing from 1 to 0.1 px), against a (1+1)-ES given as many forward renders.

The mount is parametrised around the guess: ``M = M_guess * (t, exp(r))`` with ``t`` [m] and the rotation vector
``r`` [rad] in the mount's own frame; the errors are against the true mount.
"""

from __future__ import annotations

import math

import torch
import warp as wp

from ..config import EnvConfig
from ..env import PickPlaceEnv
from .camera import SoftCamera, to_srgb
from .search import Problem
from .transforms import axis_angle_quat, quat_angle, quat_rotate, transform_mul

EDGES_PX = (1.0, 0.5, 0.25, 0.1)
"""Soft edge of each stage [px]. The loss against the hard targets is least a millimetre or two off the true mount
at a 0.25 px edge (the blurred silhouettes' bias); a last stage at 0.1 px removes most of it."""
TOLERANCE_MM, TOLERANCE_DEG = 2.0, 0.2


def _inverse(pose: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid transforms (..., 7) with unit quaternions."""
    q_inv = torch.cat((-pose[..., 3:6], pose[..., 6:]), dim=-1)
    return torch.cat((quat_rotate(q_inv, -pose[..., :3]), q_inv), dim=-1)


def mount_problem(
    num_envs: int, seed: int, device: str, image_size: int = 96, views: int = 4, joint_noise_rad: float = 0.3,
    max_offset_m: float = 0.01, max_angle_deg: float = 2.0,
) -> tuple[Problem, dict]:  # fmt: skip
    """The problem (parameters per world: the mount correction ``t`` [m], ``r`` [rad]) and what the figure shows."""
    env = PickPlaceEnv(EnvConfig(num_envs=num_envs, device=device, seed=seed, image_size=image_size))
    env.reset()
    # world 0's bodies come first, so its index is the per-world one
    wrist = next(i for i, label in enumerate(env.model.body_label) if label.endswith("/wrist_3_link"))
    generator = torch.Generator().manual_seed(seed + 2)
    arm = slice(env.index.arm_dofs[0], env.index.arm_dofs[-1] + 1)
    start = env.joint_q[:, arm].clone()
    bodies, targets = [], []
    for view in range(views):
        noise = joint_noise_rad * (2 * torch.rand(start.shape, generator=generator) - 1) if view else 0.0
        env.joint_q[:, arm] = start + torch.as_tensor(noise, dtype=start.dtype).to(start.device)
        obs = env.forward()
        bodies.append(wp.to_torch(env.state.body_q).view(num_envs, -1, 7).clone())
        targets.append(obs["rgb"].float() / 255.0)
    env.joint_q[:, arm] = start
    env.forward()
    true_mount = transform_mul(_inverse(bodies[0][:, wrist]), bodies[0][:, env.index.camera]).cpu()

    direction = torch.nn.functional.normalize(torch.randn(num_envs, 3, generator=generator), dim=1)
    offset = direction * max_offset_m * (0.5 + 0.5 * torch.rand(num_envs, 1, generator=generator))
    axis = torch.nn.functional.normalize(torch.randn(num_envs, 3, generator=generator), dim=1)
    angle = math.radians(max_angle_deg) * (0.5 + 0.5 * torch.rand(num_envs, 1, generator=generator))
    guess = transform_mul(true_mount, torch.cat((offset, axis_angle_quat(axis * angle)), dim=1))
    camera = SoftCamera(env.camera.camera)

    def mount_of(params: torch.Tensor) -> torch.Tensor:
        return transform_mul(guess, torch.cat((params[:, :3], axis_angle_quat(params[:, 3:])), dim=1))

    def render(params: torch.Tensor, edge_px: float) -> list[torch.Tensor]:
        mount = mount_of(params).to(bodies[0].device)
        return [to_srgb(camera.render(b, transform_mul(b[:, wrist], mount), edge_px=edge_px)[0]) for b in bodies]

    def loss(params: torch.Tensor, stage: int) -> torch.Tensor:
        images = render(params, EDGES_PX[stage])
        return sum((i - t).square().mean(dim=(1, 2, 3)) for i, t in zip(images, targets, strict=True)).cpu() * 100.0

    def errors(params: torch.Tensor) -> dict[str, torch.Tensor]:
        mount = mount_of(params)
        return {
            "offset_mm": 1e3 * (mount[:, :3] - true_mount[:, :3]).norm(dim=1),
            "angle_deg": torch.rad2deg(quat_angle(mount[:, 3:], true_mount[:, 3:])),
        }

    def success(params: torch.Tensor) -> torch.Tensor:
        e = errors(params)
        return (e["offset_mm"] < TOLERANCE_MM) & (e["angle_deg"] < TOLERANCE_DEG)

    scale = torch.tensor([max_offset_m] * 3 + [math.radians(max_angle_deg)] * 3)
    problem = Problem("mount", loss, torch.zeros(num_envs, 6), scale, errors, success, stages=len(EDGES_PX))
    figure = {"target": targets[0].cpu(), "render": lambda p, edge: render(p, edge)[0]}
    return problem, figure
