"""A scripted pick-and-stack expert: the proof that physics, controller and success flags work, and the teacher
that DAgger distils into the eye-in-hand policy.

It reads ``obs["state"]`` (and ``obs["first"]``) and answers in the policy's action space. Its one memory is the
finger yaw it latches at each episode's first step (from the hand's yaw then, a function of the scene, not of the
episode so far); every other decision is a function of the current state, so a student that imitates it meets one
answer per observation and scene. Per env, the first rule that holds wins:

========== ===================================================== ============================== ========
situation  test on the state                                     target of the grip site        gripper
========== ===================================================== ============================== ========
stacked    white cube resting on the purple one                  stay until open, then rise     open
in hand    cube at the grip centre, fingers closed on its width  lift, carry, down a funnel       closed
at cube    grip centre at the cube centre, fingers not shut      the white cube's centre        closed
missed     fingers shut on nothing                               rise                           open
approach   otherwise                                             a funnel over the white cube   open
========== ===================================================== ============================== ========

The approach funnel aims ``min(funnel_slope * (xy error + yaw error * yaw_slope), approach_height)`` above the cube's
centre: the hand comes down only as it lines up, and a cube knocked aside or dropped is approached again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..kernels.observe import STATE_SLICES
from ..sim.env import PickPlaceEnv
from ..sim.kinematics import downward_grip, finger_yaw, quat_to_matrix, rotation_error, yaw_of


@dataclass
class ExpertConfig:
    """Gains and waypoints of :class:`ScriptedExpert` (m, rad, policy steps)."""

    approach_height: float = 0.10
    """Highest point of the approach funnel above the white cube's centre (also the retreat height)."""
    funnel_slope: float = 2.0
    """Height of the funnel per metre of misalignment."""
    yaw_slope: float = 0.1
    """Metres of misalignment one radian of finger-yaw error counts as."""
    carry_clearance: float = 0.05
    """Extra height above the stacking pose while carrying."""
    place_gap: float = 0.004
    """The white cube is let go this far above resting on the purple one."""
    grasp_radius: float = 0.012
    """Open fingers start closing once the grip centre is this close to the white cube's centre (closing ones go on
    within ``hold_radius``)."""
    hold_radius: float = 0.03
    """The cube counts as in the hand while its centre is this close to the grip centre (and the fingers are shut
    on its width)."""
    align_tolerance: float = 0.006
    """xy error of the held cube over the purple one below which it is lowered onto it; above, it is held
    ``funnel_slope`` times the excess higher (at most ``carry_clearance``)."""
    stack_tolerance: tuple[float, float] = (0.01, 0.006)
    """(xy, z) error of the white cube's rest pose on the purple one that counts as placed."""
    gain: float = 0.3
    """Fraction of the remaining error asked for per step."""
    max_speed: float = 0.025
    """Largest grip-site move per step (1.5 m/s at 60 Hz)."""
    carry_speed: float = 0.015
    """Largest move per step while the cube is in the hand."""
    slow_speed: float = 0.005
    """Largest move per step near a cube (the last ``slow_zone`` of a descent)."""
    slow_zone: float = 0.03
    """Height above the white cube (or above the stacking pose) below which moves are slow."""
    max_in_hand_offset: float = 0.02
    """Largest correction for the held cube sitting off the grip centre."""


class ScriptedExpert:
    """Batched scripted policy: ``actions = expert(obs)`` with actions float32 (N, 7) in [-1, 1]."""

    def __init__(self, env: PickPlaceEnv, cfg: ExpertConfig | None = None) -> None:
        self.env = env
        self.cfg = cfg or ExpertConfig()
        n, dev = env.num_envs, env.device
        self.reference_yaw = torch.zeros(n, device=dev)
        spec = env.cfg.scene
        self.white_size = spec.white_size
        self.stack_height = 0.5 * (spec.white_size + spec.purple_size)
        self.pos_scale, self.rot_scale = env.action_scale[:3], env.action_scale[3:]
        self.up = torch.tensor((0.0, 0.0, 1.0), device=dev)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The finger-yaw reference of every env (for an exact resume of training that queries the expert)."""
        return {"reference_yaw": self.reference_yaw}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.reference_yaw.copy_(state["reference_yaw"])

    def __call__(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        state = obs["state"]
        s = STATE_SLICES
        white, purple, grip = state[:, s["white_pos"]], state[:, s["purple_pos"]], state[:, s["grip_pos"]]
        opening = state[:, s["fingers"]].sum(1)
        grip_rot = quat_to_matrix(state[:, s["grip_quat"]])
        cfg, up = self.cfg, self.up

        # Fingers across the white cube: its yaw plus the multiple of 90 deg nearest the finger axis the hand had at
        # the episode's first step (a function of the scene, unlike the current hand's yaw).
        current_yaw = finger_yaw(grip_rot)
        self.reference_yaw = torch.where(obs["first"], current_yaw, self.reference_yaw)
        cube_yaw = yaw_of(state[:, s["white_quat"]])
        quarter = math.pi / 2
        across = cube_yaw + quarter * torch.round((self.reference_yaw - cube_yaw) / quarter)

        to_cube = white - grip
        cube_distance = to_cube.norm(dim=1, keepdim=True)
        rest_on_purple = purple + up * self.stack_height
        off_rest = white - rest_on_purple
        off_rest_xy = off_rest[:, :2].norm(dim=1)
        stacked = (off_rest_xy < cfg.stack_tolerance[0]) & (off_rest[:, 2].abs() < cfg.stack_tolerance[1])
        shut_on_cube = (opening > 0.5 * self.white_size) & (opening < 0.95 * self.white_size)
        in_hand = ~stacked & (cube_distance.squeeze(1) < cfg.hold_radius) & shut_on_cube
        opened = opening > 1.75 * self.white_size
        reach = torch.where(opened, cfg.grasp_radius, cfg.hold_radius)
        at_cube = ~stacked & ~in_hand & (cube_distance.squeeze(1) < reach) & (opening > 0.5 * self.white_size)
        missed = ~stacked & ~in_hand & ~at_cube & (opening < 0.5 * self.white_size)

        # Approach: a funnel that lowers the target as the hand lines up over the cube.
        yaw_error = torch.remainder(current_yaw - across + math.pi, 2 * math.pi).sub(math.pi).abs()
        misalignment = to_cube[:, :2].norm(dim=1) + cfg.yaw_slope * yaw_error
        funnel = (cfg.funnel_slope * misalignment).clamp(max=cfg.approach_height).unsqueeze(1)
        target = white + up * funnel
        # In hand: aim the held cube (not the grip site) so a cube off-centre in the hand still lands; the correction
        # is bounded so a slipping cube cannot send the arm after it.
        in_hand_offset = -to_cube * torch.clamp(cfg.max_in_hand_offset / cube_distance.clamp_min(1e-9), max=1.0)
        # Over the purple cube the held one comes down a funnel of its xy error, as on the approach: the height asked
        # for is continuous in the error, so a student that sees the error only roughly (the held cube hides the
        # purple one) is not told "down" and "back up" in turn on either side of a threshold, and hovers.
        descent = (cfg.funnel_slope * (off_rest_xy - cfg.align_tolerance)).clamp(0.0, cfg.carry_clearance)
        place = rest_on_purple + up * (cfg.place_gap + descent.unsqueeze(1)) + in_hand_offset
        over_purple = descent < cfg.carry_clearance
        high_enough = white[:, 2] > rest_on_purple[:, 2] + 0.5 * cfg.carry_clearance
        lift = torch.cat((grip[:, :2], place[:, 2:]), 1)
        carrying = torch.where((over_purple | high_enough).unsqueeze(1), place, lift)
        target = torch.where(in_hand.unsqueeze(1), carrying, target)
        # Stacked: hold still while the fingers open, then rise; missed: rise while opening.
        rise = white + up * cfg.approach_height
        target = torch.where(at_cube.unsqueeze(1), white, target)
        target = torch.where((stacked & ~opened).unsqueeze(1), grip, target)
        target = torch.where((stacked & opened).unsqueeze(1), rise, target)
        target = torch.where(missed.unsqueeze(1), torch.cat((grip[:, :2], rise[:, 2:]), 1), target)

        error = target - grip
        near_cube = (to_cube[:, :2].norm(dim=1) < 2.0 * cfg.grasp_radius) & (-to_cube[:, 2] < cfg.slow_zone)
        near_place = in_hand & (descent < cfg.slow_zone) & (white[:, 2] < rest_on_purple[:, 2] + cfg.slow_zone)
        just_gripped = in_hand & (white[:, 2] < 0.5 * self.white_size + cfg.slow_zone)
        speed = torch.where(in_hand, cfg.carry_speed, cfg.max_speed)
        speed = torch.where((near_cube & ~in_hand) | near_place | just_gripped, cfg.slow_speed, speed).unsqueeze(1)
        step = error * cfg.gain
        step = step * torch.clamp(speed / step.norm(dim=1, keepdim=True).clamp_min(1e-9), max=1.0)
        hand_yaw = torch.where(in_hand | stacked, current_yaw, across)
        rot_error = rotation_error(downward_grip(hand_yaw), grip_rot)

        actions = torch.empty(state.shape[0], 7, device=state.device)
        actions[:, :3] = step / self.pos_scale
        actions[:, 3:6] = (rot_error * cfg.gain * 2.0 / self.rot_scale).clamp(-0.2, 0.2)
        actions[:, 6] = torch.where(in_hand | at_cube, -1.0, 1.0)
        return actions.clamp(-1.0, 1.0)
