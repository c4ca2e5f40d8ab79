"""Arm poses for stack starts: the white cube in the hand, resting just above the purple cube.

A share ``EnvConfig.stack_starts`` of the episodes begins at the stack pose, the fingers anywhere from shut on the
white cube to fully open: the last moves of the task (let go, back off) without the ones before, a start-state
curriculum set from the state, as grasped starts are. The hand must then be low over the table, where no joint
noise around the default pose reaches, so the env solves once, at construction, the arm angles of ``count`` grip
poses drawn over the cubes' reset area (the stack height, the hand pointing down, the finger axis turned by the
cube yaw range), and each stack start takes one of them (:func:`monopick.kernels.reset.reset_worlds`); the reset
then puts the white cube in the hand and the purple cube under it (:func:`monopick.kernels.reset.place_in_gripper`).
"""

from __future__ import annotations

import torch

from .config import EnvConfig
from .kinematics import GripKinematics, downward_grip, finger_yaw, rotation_error

STACK_START_GAP = 0.003
"""The white cube starts this far above resting on the purple one [m], so the two do not start in contact."""


def stack_start_arm_poses(cfg: EnvConfig, count: int = 1024, iterations: int = 200) -> torch.Tensor:
    """Arm angles float32 (count, 6) [rad] that put the grip site over the reset area at the stack height.

    Damped least squares from the scene's default arm pose in float64 on the CPU (once per env: it needs no device).
    Targets: xy uniform within ``cfg.cube_xy_range`` of the table centre, z the white cube's centre resting on the
    purple cube plus :data:`STACK_START_GAP`, the hand pointing down, its finger yaw the default pose's plus uniform
    noise within ``cfg.cube_yaw_range``; seeded by ``cfg.seed``. Poses the solver did not reach within 1 mm and
    0.01 rad are dropped; ``RuntimeError`` if more than half are."""
    spec = cfg.scene
    generator = torch.Generator().manual_seed(int(cfg.seed) + 7919)
    kinematics = GripKinematics("cpu", torch.float64)
    q = torch.tensor(spec.default_arm_q, dtype=torch.float64).reshape(1, 6).repeat(count, 1)
    _, rotation, _ = kinematics.pose_and_jacobian(q[:1])
    default_yaw = finger_yaw(rotation[0])

    def uniform(half_width: float) -> torch.Tensor:
        return (2.0 * torch.rand(count, generator=generator, dtype=torch.float64) - 1.0) * half_width

    x, y, z = spec.table_center
    target_position = torch.stack(
        (
            x + uniform(cfg.cube_xy_range),
            y + uniform(cfg.cube_xy_range),
            torch.full((count,), z + spec.purple_size + 0.5 * spec.white_size + STACK_START_GAP, dtype=torch.float64),
        ),
        dim=1,
    )
    target_rotation = downward_grip(default_yaw + uniform(cfg.cube_yaw_range))
    damping = torch.eye(6, dtype=torch.float64) * cfg.ik_damping**2
    for _ in range(iterations):
        position, rotation, jacobian = kinematics.pose_and_jacobian(q)
        error = torch.cat((target_position - position, rotation_error(target_rotation, rotation)), dim=1)
        step = jacobian.transpose(1, 2) @ torch.linalg.solve(
            jacobian @ jacobian.transpose(1, 2) + damping, error[..., None]
        )
        q = q + step[..., 0].clamp(-0.1, 0.1)  # small steps: the solver follows one branch from the default pose
    position, rotation, _ = kinematics.pose_and_jacobian(q)
    reached = ((target_position - position).norm(dim=1) < 1e-3) & (
        rotation_error(target_rotation, rotation).norm(dim=1) < 1e-2
    )
    if int(reached.sum()) < count // 2:
        raise RuntimeError(
            f"stack starts: IK reached {int(reached.sum())} of {count} grip poses over the reset area "
            f"(cube_xy_range={cfg.cube_xy_range}); a smaller range or another default arm pose may do"
        )
    return q[reached].to(torch.float32)
