"""Observation assembly from the simulation state, one thread per world, written into torch-owned buffers.

Privileged state vector (float32, length :data:`STATE_DIM`, world = robot-base frame; positions in m,
quaternions x, y, z, w; finger openings in m):

====== ============================================
0:3    white-cube centre
3:7    white-cube orientation, canonical (below)
7:10   purple-cube centre
10:14  purple-cube orientation, canonical
14:17  grip-site centre (CPE)
17:21  grip-site orientation
21:23  finger joint positions (left, right)
23     grasping: 1 while the fingers hold the white cube (:func:`~monopick.kernels.reward.grasp_test`), else 0
====== ============================================

A cube looks and collides the same after any of the 24 rotations that map it onto itself, so its raw quaternion
carries a label the physics cannot see: a cube rolled a quarter turn in the hand reads unlike one handed upright.
The state gives instead the one of the 24 equivalent orientations nearest the identity, with ``w >= 0``
(:func:`canonical_cube_quat`): the raw quaternion for an upright cube within +-45 deg of yaw, as every reset draws.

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
def cube_face_turn(face: int) -> wp.quat:
    """The turn taking a cube's z axis to each of its six faces' directions (+z, -y, -z, +y, +x, -x)."""
    if face == 0:
        return wp.quat_identity()
    if face < 4:
        return wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), float(face) * 0.5 * wp.pi)
    return wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), wp.where(face == 4, 0.5 * wp.pi, -0.5 * wp.pi))


@wp.func
def canonical_cube_quat(q: wp.quat) -> wp.quat:
    """Of the 24 orientations ``q * s`` a cube cannot tell from ``q`` (``s`` a face turn then quarter turns
    about z), the one nearest the identity (the largest ``|w|``; ``q`` itself on a tie), sign set to ``w >= 0``."""
    best = q
    for face in range(6):
        for quarter in range(4):
            s = cube_face_turn(face) * wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), float(quarter) * 0.5 * wp.pi)
            candidate = q * s
            if wp.abs(candidate[3]) > wp.abs(best[3]):
                best = candidate
    if best[3] < 0.0:
        best = -best
    return best


@wp.func
def write_pose(world: int, col: int, x: wp.transform, cube: bool, state_out: wp.array2d(dtype=float)):
    p = wp.transform_get_translation(x)
    q = wp.transform_get_rotation(x)
    if cube:
        q = canonical_cube_quat(q)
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
    write_pose(world, 0, body_q_in[base + layout.white_body], True, state_out)
    write_pose(world, 7, body_q_in[base + layout.purple_body], True, state_out)
    write_pose(world, 14, body_q_in[base + layout.grip_body], False, state_out)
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
