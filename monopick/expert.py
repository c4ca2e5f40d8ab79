"""A scripted pick-and-stack expert: the proof that physics, controller and success flags work.

It reads only ``obs["state"]`` and answers in the policy's action space. Every env runs its own copy of the phase
machine below, batched in torch; an env whose episode just started (``env.episode_step == 0``) starts over.

======== ============================================================== ======================================
phase    target of the grip site                                        leaves when
======== ============================================================== ======================================
APPROACH ``approach_height`` above the white cube, fingers across it,   within ``tolerance`` (position, yaw)
         gripper open
DESCEND  the white cube's centre                                        within ``tolerance``
GRASP    stay, gripper closing                                          after ``grasp_steps``
LIFT     straight up to ``carry_clearance`` above the stacking height   within ``tolerance`` (height)
CARRY    the white cube ``carry_clearance`` above its stacking pose     within ``tolerance`` (xy)
PLACE    the white cube at its stacking pose (+ ``place_gap``)          within ``tolerance``
RELEASE  stay, gripper opening                                          after ``release_steps``
RETREAT  ``approach_height`` above the white cube                       never
======== ============================================================== ======================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .env import PickPlaceEnv
from .kernels.observe import STATE_SLICES
from .kinematics import quat_to_matrix, rotation_error

APPROACH, DESCEND, GRASP, LIFT, CARRY, PLACE, RELEASE, RETREAT = range(8)
PHASE_NAMES = ("approach", "descend", "grasp", "lift", "carry", "place", "release", "retreat")


@dataclass
class ExpertConfig:
    """Gains and waypoints of :class:`ScriptedExpert` (m, rad, policy steps)."""

    approach_height: float = 0.10
    """Height above the white cube's centre from which the gripper descends."""
    carry_clearance: float = 0.05
    """Extra height above the stacking pose while carrying."""
    place_gap: float = 0.004
    """The white cube is let go this far above resting on the purple one."""
    tolerance: float = 0.006
    """Position error that ends a move phase."""
    yaw_tolerance: float = 0.05
    """Yaw error that ends the approach."""
    gain: float = 0.3
    """Fraction of the remaining error asked for per step."""
    max_speed: float = 0.025
    """Largest grip-site move per step (1.5 m/s at 60 Hz)."""
    carry_speed: float = 0.015
    """Largest move per step while carrying the cube sideways."""
    max_in_hand_offset: float = 0.02
    """Largest correction for the held cube sitting off the grip centre."""
    slow_speed: float = 0.005
    """Largest move per step when descending onto a cube."""
    grasp_steps: int = 10
    release_steps: int = 10


def yaw_of(quat_xyzw: torch.Tensor) -> torch.Tensor:
    """Rotation about z [rad] of quaternions (..., 4) stored x, y, z, w."""
    x, y, z, w = quat_xyzw.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def downward_grip(finger_yaw: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (N, 3, 3) of a hand pointing down (z to -z) with its finger axis (y) at ``finger_yaw``."""
    c, s = torch.cos(finger_yaw), torch.sin(finger_yaw)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    x_axis = torch.stack((-s, c, zero), -1)
    y_axis = torch.stack((c, s, zero), -1)
    z_axis = torch.stack((zero, zero, -one), -1)
    return torch.stack((x_axis, y_axis, z_axis), -1)


class ScriptedExpert:
    """Batched scripted policy: ``actions = expert(obs)`` with actions float32 (N, 7) in [-1, 1]."""

    def __init__(self, env: PickPlaceEnv, cfg: ExpertConfig | None = None) -> None:
        self.env = env
        self.cfg = cfg or ExpertConfig()
        n, dev = env.num_envs, env.device
        self.phase = torch.zeros(n, dtype=torch.long, device=dev)
        self.phase_steps = torch.zeros(n, dtype=torch.long, device=dev)
        self.grip_yaw = torch.zeros(n, device=dev)
        spec = env.cfg.scene
        self.stack_height = 0.5 * (spec.white_size + spec.purple_size)
        self.pos_scale, self.rot_scale = env.action_scale[:3], env.action_scale[3:]
        self.up = torch.tensor((0.0, 0.0, 1.0), device=dev)

    def __call__(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        state = obs["state"]
        s = STATE_SLICES
        white, purple, grip = state[:, s["white_pos"]], state[:, s["purple_pos"]], state[:, s["grip_pos"]]
        grip_rot = quat_to_matrix(state[:, s["grip_quat"]])
        cfg = self.cfg

        started = self.env.episode_step == 0
        self.phase = torch.where(started, APPROACH, self.phase)
        self.phase_steps = torch.where(started, 0, self.phase_steps)
        # Fingers across the white cube: its yaw plus the multiple of 90 deg nearest the hand's current finger axis.
        current_yaw = torch.atan2(grip_rot[:, 1, 1], grip_rot[:, 0, 1])
        cube_yaw = yaw_of(state[:, s["white_quat"]])
        quarter = math.pi / 2
        nearest = cube_yaw + quarter * torch.round((current_yaw - cube_yaw) / quarter)
        self.grip_yaw = torch.where(self.phase <= DESCEND, nearest, self.grip_yaw)

        up = self.up
        # Lift, carry and place aim the held cube, not the grip site, so a cube that sits off-centre in the hand
        # still lands; the correction is bounded so a dropped cube cannot send the arm after it.
        in_hand = grip - white
        in_hand = in_hand * torch.clamp(
            cfg.max_in_hand_offset / in_hand.norm(dim=1, keepdim=True).clamp_min(1e-9), max=1.0
        )
        stack_pose = purple + up * (self.stack_height + cfg.place_gap) + in_hand
        carry_pose = stack_pose + up * cfg.carry_clearance
        lift_pose = torch.cat((grip[:, :2], carry_pose[:, 2:]), 1)
        targets = torch.stack(
            (
                white + up * cfg.approach_height,  # APPROACH
                white,  # DESCEND
                grip,  # GRASP
                lift_pose,  # LIFT
                carry_pose,  # CARRY
                stack_pose,  # PLACE
                grip,  # RELEASE
                white + up * cfg.approach_height,  # RETREAT
            ),
            1,
        )
        target = targets.gather(1, self.phase.view(-1, 1, 1).expand(-1, 1, 3)).squeeze(1)
        error = target - grip
        rot_error = rotation_error(downward_grip(self.grip_yaw), grip_rot)

        distance = error.norm(dim=1)
        xy_distance = error[:, :2].norm(dim=1)
        phase_steps = self.phase_steps + 1
        advance = torch.zeros_like(started)
        advance |= (self.phase == APPROACH) & (distance < cfg.tolerance) & (rot_error.norm(dim=1) < cfg.yaw_tolerance)
        advance |= (self.phase == DESCEND) & (distance < cfg.tolerance)
        advance |= (self.phase == GRASP) & (phase_steps >= cfg.grasp_steps)
        advance |= (self.phase == LIFT) & (error[:, 2].abs() < cfg.tolerance)
        advance |= (self.phase == CARRY) & (xy_distance < cfg.tolerance)
        advance |= (self.phase == PLACE) & (distance < cfg.tolerance)
        advance |= (self.phase == RELEASE) & (phase_steps >= cfg.release_steps)
        advance &= self.phase < RETREAT
        self.phase = self.phase + advance.long()
        self.phase_steps = torch.where(advance, 0, phase_steps)

        slow = (self.phase == DESCEND) | (self.phase == PLACE)
        speed = torch.where(self.phase == CARRY, cfg.carry_speed, cfg.max_speed)
        speed = torch.where(slow, cfg.slow_speed, speed).unsqueeze(1)
        step = error * cfg.gain
        step = step * torch.clamp(speed / step.norm(dim=1, keepdim=True).clamp_min(1e-9), max=1.0)
        actions = torch.empty(state.shape[0], 7, device=state.device)
        actions[:, :3] = step / self.pos_scale
        actions[:, 3:6] = (rot_error * cfg.gain * 2.0 / self.rot_scale).clamp(-0.2, 0.2)
        closed = (self.phase >= GRASP) & (self.phase <= PLACE)
        actions[:, 6] = torch.where(closed, -1.0, 1.0)
        return actions.clamp(-1.0, 1.0)
