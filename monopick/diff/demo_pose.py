"""Demo 1: the white cube's pose from an eye-in-hand image. Each world's camera hovers 20 cm above its white
cube, a few cm off centre, looking down at it as the wrist camera does before a grasp (the arm stays at its start
pose, out of view); the hard camera's image is the target. Starting from a perturbed guess of the cube's position
on the table (x, y) and yaw, the soft camera's image is matched to the target by gradient descent (the soft edge
narrows from 1 to 0.25 px over three stages), against a (1+1)-ES given as many forward renders. The cube rests on
the table, so its height is known; its yaw is recovered modulo 90 deg (a cube looks the same turned by a quarter).
"""

from __future__ import annotations

import math

import torch
import warp as wp

from ..render.camera import look_at
from ..sim.config import EnvConfig
from ..sim.env import PickPlaceEnv
from .camera import SoftCamera, to_srgb
from .search import Problem
from .transforms import quat_mul, yaw_quat

EDGES_PX = (1.0, 0.5, 0.25)
TOLERANCE_M, TOLERANCE_DEG = 0.005, 2.0


def _yaw(quat: torch.Tensor) -> torch.Tensor:
    """Yaw [rad] of quaternions (..., 4) x, y, z, w of nearly upright bodies."""
    x, y, z, w = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _quarter_turn_error(yaw: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """|yaw - truth| modulo a quarter turn [rad], in [0, pi/4]."""
    d = torch.remainder(yaw - truth + math.pi / 4, math.pi / 2) - math.pi / 4
    return d.abs()


def pose_problem(
    num_envs: int, seed: int, device: str, image_size: int = 128, height_m: float = 0.2,
    max_offset_m: float = 0.015, max_yaw_deg: float = 10.0,
) -> tuple[Problem, dict]:  # fmt: skip
    """The problem (parameters per world: x [m], y [m], yaw [rad] of the white cube) and what the figure shows."""
    env = PickPlaceEnv(EnvConfig(num_envs=num_envs, device=device, seed=seed, image_size=image_size))
    env.reset()
    hard = env.camera.camera
    generator = torch.Generator().manual_seed(seed + 1)
    body_q = wp.to_torch(env.state.body_q).view(num_envs, -1, 7).clone()
    white = env.index.white
    cube = body_q[:, white, :3].cpu().double()
    lateral = (torch.rand(num_envs, 2, generator=generator, dtype=torch.float64) - 0.5) * 0.06
    eyes = cube + torch.cat((lateral, torch.full((num_envs, 1), height_m, dtype=torch.float64)), dim=1)
    poses = [list(look_at(e.tolist(), c.tolist())) for e, c in zip(eyes, cube, strict=True)]
    camera_poses = torch.tensor(poses, dtype=torch.float32, device=body_q.device)
    target_bytes = torch.empty(num_envs, 3, image_size, image_size, dtype=torch.uint8, device=body_q.device)
    hard.render(env.state.body_q, wp.from_torch(camera_poses, dtype=wp.transform), wp.from_torch(target_bytes))
    target = target_bytes.float() / 255.0  # (N, 3, H, W) sRGB, the hard camera's bytes
    camera = SoftCamera(hard)
    truth = torch.stack((body_q[:, white, 0], body_q[:, white, 1], _yaw(body_q[:, white, 3:])), dim=1)
    tilt = quat_mul(yaw_quat(-truth[:, 2]), body_q[:, white, 3:])  # what is left of its rotation once unyawed
    # The guess touches the table without the contact's depth (0.1 mm): where two shapes overlap, the soft camera
    # keeps a hard sliver (the ray meets the buried part just behind the table), a jump in the loss for nothing.
    resting_z = torch.full((num_envs, 1), env.cfg.scene.table_center[2] + 0.5 * env.cfg.scene.white_size + 1e-5,
                           device=body_q.device)  # fmt: skip

    angle = 2 * math.pi * torch.rand(num_envs, generator=generator)
    radius = max_offset_m * (0.5 + 0.5 * torch.rand(num_envs, generator=generator))
    yaw_offset = math.radians(max_yaw_deg) * (2 * torch.rand(num_envs, generator=generator) - 1)
    offset = torch.stack((radius * torch.cos(angle), radius * torch.sin(angle), yaw_offset), dim=1)
    initial = truth.cpu() + offset

    def render(params: torch.Tensor, edge_px: float) -> torch.Tensor:
        params = params.to(body_q.device)
        pose = torch.cat((params[:, :2], resting_z, quat_mul(yaw_quat(params[:, 2]), tilt)), dim=1)
        bodies = torch.cat((body_q[:, :white], pose[:, None], body_q[:, white + 1 :]), dim=1)
        rgb, _ = camera.render(bodies, camera_poses, edge_px=edge_px)
        return to_srgb(rgb)

    def loss(params: torch.Tensor, stage: int) -> torch.Tensor:
        return (render(params, EDGES_PX[stage]) - target).square().mean(dim=(1, 2, 3)).cpu() * 100.0

    def errors(params: torch.Tensor) -> dict[str, torch.Tensor]:
        t = truth.cpu()
        return {
            "position_mm": 1e3 * (params[:, :2] - t[:, :2]).norm(dim=1),
            "yaw_deg": torch.rad2deg(_quarter_turn_error(params[:, 2], t[:, 2])),
        }

    def success(params: torch.Tensor) -> torch.Tensor:
        e = errors(params)
        return (e["position_mm"] < 1e3 * TOLERANCE_M) & (e["yaw_deg"] < TOLERANCE_DEG)

    scale = torch.tensor([max_offset_m, max_offset_m, math.radians(max_yaw_deg)])
    problem = Problem("pose", loss, initial, scale, errors, success, stages=len(EDGES_PX))
    figure = {"target": target.cpu(), "render": render, "truth": truth.cpu()}
    return problem, figure
