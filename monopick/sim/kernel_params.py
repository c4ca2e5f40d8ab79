"""The constant structs the step kernels read, filled from an :class:`EnvConfig` (lengths in m, angles in rad)."""

from __future__ import annotations

from collections.abc import Sequence

from ..kernels.control import ControlParams, vec6
from ..kernels.episode import EpisodeParams
from ..kernels.reset import ResetParams
from ..kernels.reward import RewardParams
from .config import GRIPPER_KINDS, REWARD_KINDS, EnvConfig


def control_params(cfg: EnvConfig, arm_step_limit: Sequence[float]) -> ControlParams:
    """The control kernel's scaling and limits; ``arm_step_limit`` is each arm joint's largest step [rad]."""
    p = ControlParams()
    p.action_scale, p.step_limit = vec6(*cfg.action_scale), vec6(*arm_step_limit)
    p.damping, p.policy_dt, p.finger_open = cfg.ik_damping, cfg.policy_dt, cfg.scene.finger_open
    p.gripper_position = GRIPPER_KINDS.index(cfg.gripper)
    return p


def reward_params(cfg: EnvConfig) -> RewardParams:
    """The reward kernel's constants."""
    spec, p = cfg.scene, RewardParams()
    p.white_size, p.purple_size, p.table_z = spec.white_size, spec.purple_size, spec.table_center[2]
    p.alpha, p.gamma, p.lift_clip = cfg.reward_alpha, cfg.reward_gamma, cfg.lift_clip
    p.stack_xy_tol, p.stack_z_tol = cfg.stack_xy_tol, cfg.stack_z_tol
    p.w_dis, p.w_lif, p.w_ali, p.w_sta = cfg.reward_weights
    p.grasp_distance, p.finger_open = cfg.hold_distance, spec.finger_open
    p.release_distance = cfg.release_distance
    p.kind = REWARD_KINDS.index(cfg.reward)
    return p


def episode_params(cfg: EnvConfig) -> EpisodeParams:
    """The episode kernel's thresholds."""
    p = EpisodeParams()
    p.hold_distance, p.lift_min, p.align_z_band = cfg.hold_distance, cfg.lift_min, cfg.align_z_band
    p.release_distance, p.max_body_speed, p.max_steps = cfg.release_distance, cfg.max_body_speed, cfg.episode_length
    p.success_bonus_rate = success_bonus_rate(cfg)
    p.settle_steps, p.settle_speed = cfg.success_settle_steps, cfg.settle_speed
    return p


def step_reward_bound(cfg: EnvConfig) -> float:
    """The supremum of one step's Algorithm 3 reward: ``w_dis + w_lif * lift_clip + w_ali + w_sta`` (29.6 with the
    authors' weights), each weight taken as 0 where it is negative.

    Every term is at most its clip (``r_dis``, ``r_ali``, ``r_sta`` 1, ``r_lif`` ``lift_clip``), and at the stack
    pose they approach their clips together: ``r_sta = clip(D_ae, 0, 1)`` is paid there whether or not the episode
    counts the stack (the hand short of ``release_distance``, the cube still settling, the purple cube knocked
    over), so it reaches 1 with the hand a metre off; ``r_dis = max(r_dis, r_ali, r_sta)`` is then 1 too; ``r_ali``
    tends to 1 at the exact pose (float32 rounds it to 1 within nanometres); the lift there is about 1, i.e.
    ``lift_clip`` for ``lift_clip <= 1 + stack_z_tol / S_b`` (the paper's 1, the authors' 0.7). For a larger clip
    the sum is still an upper bound, no longer reached."""
    w_dis, w_lif, w_ali, w_sta = (max(w, 0.0) for w in cfg.reward_weights)
    return w_dis + w_lif * cfg.lift_clip + w_ali + w_sta


def success_bonus_rate(cfg: EnvConfig) -> float:
    """What the stacking step pays per step left (itself counted) with ``cfg.success_bonus``: twice
    :func:`step_reward_bound`, one bound for each step a policy could still wait and one for the own reward of a
    stacking step later; 0 without the bonus. Why twice is enough, for any discount: :mod:`monopick.kernels.episode`."""
    return 2.0 * step_reward_bound(cfg) if cfg.success_bonus else 0.0


def reset_params(cfg: EnvConfig) -> ResetParams:
    """The reset kernel's distribution."""
    spec, p = cfg.scene, ResetParams()
    p.table_x, p.table_y, p.table_z = spec.table_center
    p.xy_range, p.yaw_range, p.min_separation = cfg.cube_xy_range, cfg.cube_yaw_range, cfg.min_cube_separation
    p.white_size, p.purple_size, p.joint_noise = spec.white_size, spec.purple_size, cfg.joint_noise
    p.finger_open = spec.finger_open
    p.grasped_starts, p.stack_starts, p.seed = cfg.grasped_starts, cfg.stack_starts, cfg.seed
    p.hand_offset = cfg.start_hand_offset
    return p
