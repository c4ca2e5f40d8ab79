"""Observation assembly from the simulation state, one thread per world, written into torch-owned buffers.

Privileged state vector (float32, length :data:`STATE_DIM`, world = robot-base frame; positions in m,
quaternions x, y, z, w; finger openings in m):

====== ============================================
0:3    white-cube centre
3:7    white-cube orientation
7:10   purple-cube centre
10:14  purple-cube orientation
14:17  grip-site centre (CPE)
17:21  grip-site orientation
21:23  finger joint positions (left, right)
23     grasping: 1 while the fingers hold the white cube (:func:`~monopick.kernels.reward.grasp_test`), else 0
====== ============================================

The layout only grows at its end: a policy trained on the first K entries reads those (``ActorCritic``).
"""

import warp as wp

from .layout import WorldLayout
from .reward import RewardParams, grasp_test

STATE_DIM = 24
STATE_SLICES = {
    "white_pos": slice(0, 3),
    "white_quat": slice(3, 7),
    "purple_pos": slice(7, 10),
    "purple_quat": slice(10, 14),
    "grip_pos": slice(14, 17),
    "grip_quat": slice(17, 21),
    "fingers": slice(21, 23),
    "grasping": slice(23, 24),
}


@wp.func
def write_pose(world: int, col: int, x: wp.transform, state_out: wp.array2d(dtype=float)):
    p = wp.transform_get_translation(x)
    q = wp.transform_get_rotation(x)
    for i in range(3):
        state_out[world, col + i] = p[i]
    for i in range(4):
        state_out[world, col + 3 + i] = q[i]


@wp.func
def write_state(
    world: int,
    body_q_in: wp.array(dtype=wp.transform),
    joint_q_in: wp.array(dtype=float),
    layout: WorldLayout,
    grasping: bool,
    state_out: wp.array2d(dtype=float),
):
    """Row ``world`` of the privileged state (N, STATE_DIM), laid out as the module doc says."""
    base = world * layout.bodies_per_world
    write_pose(world, 0, body_q_in[base + layout.white_body], state_out)
    write_pose(world, 7, body_q_in[base + layout.purple_body], state_out)
    write_pose(world, 14, body_q_in[base + layout.grip_body], state_out)
    coord0 = world * layout.coords_per_world
    state_out[world, 21] = joint_q_in[coord0 + layout.finger_left]
    state_out[world, 22] = joint_q_in[coord0 + layout.finger_right]
    state_out[world, 23] = wp.where(grasping, 1.0, 0.0)


@wp.kernel
def gather_observations(
    body_q_in: wp.array(dtype=wp.transform),
    joint_q_in: wp.array(dtype=float),
    layout: WorldLayout,
    reward_params: RewardParams,
    state_out: wp.array2d(dtype=float),
    camera_pose_out: wp.array(dtype=wp.transform),
):
    """Fill ``state_out`` (N, STATE_DIM) and the camera poses (N,) in the world frame."""
    world = wp.tid()
    base, coord0 = world * layout.bodies_per_world, world * layout.coords_per_world
    grasping = grasp_test(
        wp.transform_get_translation(body_q_in[base + layout.white_body]),
        wp.transform_get_translation(body_q_in[base + layout.grip_body]),
        joint_q_in[coord0 + layout.finger_left],
        joint_q_in[coord0 + layout.finger_right],
        reward_params,
    )
    write_state(world, body_q_in, joint_q_in, layout, grasping, state_out)
    camera_pose_out[world] = body_q_in[world * layout.bodies_per_world + layout.camera_body]
