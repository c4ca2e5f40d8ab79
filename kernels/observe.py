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
====== ============================================
"""

import warp as wp

STATE_DIM = 23
STATE_SLICES = {
    "white_pos": slice(0, 3),
    "white_quat": slice(3, 7),
    "purple_pos": slice(7, 10),
    "purple_quat": slice(10, 14),
    "grip_pos": slice(14, 17),
    "grip_quat": slice(17, 21),
    "fingers": slice(21, 23),
}


@wp.func
def write_pose(row: int, col: int, x: wp.transform, state_out: wp.array2d(dtype=float)):
    p = wp.transform_get_translation(x)
    q = wp.transform_get_rotation(x)
    for i in range(3):
        state_out[row, col + i] = p[i]
    for i in range(4):
        state_out[row, col + 3 + i] = q[i]


@wp.kernel
def gather_observations(
    body_q_in: wp.array(dtype=wp.transform),
    joint_q_in: wp.array(dtype=float),
    bodies_per_world: int,
    coords_per_world: int,
    white_body: int,
    purple_body: int,
    grip_body: int,
    camera_body: int,
    finger_coord_0: int,
    finger_coord_1: int,
    state_out: wp.array2d(dtype=float),
    camera_pose_out: wp.array(dtype=wp.transform),
):
    """Fill ``state_out`` (N, STATE_DIM) and the camera poses (N,) in the world frame."""
    world = wp.tid()
    base = world * bodies_per_world
    write_pose(world, 0, body_q_in[base + white_body], state_out)
    write_pose(world, 7, body_q_in[base + purple_body], state_out)
    write_pose(world, 14, body_q_in[base + grip_body], state_out)
    coord0 = world * coords_per_world
    state_out[world, 21] = joint_q_in[coord0 + finger_coord_0]
    state_out[world, 22] = joint_q_in[coord0 + finger_coord_1]
    camera_pose_out[world] = body_q_in[base + camera_body]
