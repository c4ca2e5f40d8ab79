"""Resets of the worlds whose episode ended, sampled on the device. One thread per world.

Cube placement follows the authors' task: each cube's centre is uniform in a square of half-side ``xy_range`` around
the table centre, its yaw uniform in ``[-yaw_range, yaw_range]``; the white cube is resampled until its xy distance
to the purple cube is at least ``min_separation`` (a bounded loop; the last draw is pushed out to that distance along
the line between the cubes if every draw failed). The arm returns to its default pose plus optional uniform noise.
A share ``grasped_starts`` of the episodes begins with the white cube in the closed gripper: the reset kernel
closes the fingers to the cube's side and :func:`place_in_gripper`, after forward kinematics, puts the cube between
them. A share ``stack_starts`` begins at the stack pose: the arm at one of the precomputed angles
``stack_arm_q_in`` (:mod:`monopick.sim.stack_starts`), the fingers anywhere from the cube's side to fully open, and
:func:`place_in_gripper` puts the white cube in the hand and the purple one under it, on the table.

Randomness: every (world, episode) pair gets its own Philox stream, ``wp.rand_init(seed, world + N * episode)``, so
a run is reproducible from its seed whatever order the worlds finish in.
"""

import warp as wp

from .episode import EpisodeCounters
from .layout import ARM_DOFS, WorldLayout


@wp.struct
class ResetParams:
    """Reset distribution (m, rad) and the per-world joint layout."""

    table_x: float
    table_y: float
    table_z: float
    xy_range: float
    yaw_range: float
    min_separation: float
    white_size: float
    purple_size: float
    finger_open: float
    joint_noise: float
    grasped_starts: float
    stack_starts: float
    hand_offset: float
    """Grasped and stack starts hold the white cube up to this far above the grip site [m] (``EnvConfig``)."""
    seed: int


@wp.func
def place_cube(coord: int, x: float, y: float, z: float, yaw: float, joint_q_out: wp.array(dtype=float)):
    """Write a free joint's coordinates: position, then the quaternion (x, y, z, w) of a rotation about z."""
    joint_q_out[coord + 0] = x
    joint_q_out[coord + 1] = y
    joint_q_out[coord + 2] = z
    joint_q_out[coord + 3] = 0.0
    joint_q_out[coord + 4] = 0.0
    joint_q_out[coord + 5] = wp.sin(0.5 * yaw)
    joint_q_out[coord + 6] = wp.cos(0.5 * yaw)


@wp.kernel
def reset_worlds(
    done_in: wp.array(dtype=wp.bool),
    default_robot_q_in: wp.array(dtype=float),
    stack_arm_q_in: wp.array2d(dtype=float),
    params: ResetParams,
    layout: WorldLayout,
    counters_inout: EpisodeCounters,
    first_out: wp.array(dtype=wp.bool),
    joint_q_out: wp.array(dtype=float),
    joint_qd_out: wp.array(dtype=float),
    joint_target_q_out: wp.array(dtype=float),
    joint_target_qd_out: wp.array(dtype=float),
):
    """Reset every world with ``done_in[world]``; others are left untouched but for ``first_out`` (N,), which says
    which worlds begin an episode now. ``default_robot_q_in`` holds the ARM_DOFS arm angles then the left and the
    right finger; ``joint_*`` arrays are the model's flat arrays (coords / dofs of all worlds), indexed through
    ``layout``."""
    world = wp.tid()
    first_out[world] = done_in[world]
    if not done_in[world]:
        return
    n = done_in.shape[0]
    c = counters_inout
    episode = c.episode_count[world]
    c.episode_count[world] = episode + 1
    rng = wp.rand_init(params.seed, world + n * episode)

    coord0 = world * layout.coords_per_world
    dof0 = world * layout.dofs_per_world
    for j in range(ARM_DOFS):
        q = default_robot_q_in[j] + params.joint_noise * wp.randf(rng, -1.0, 1.0)
        joint_q_out[coord0 + layout.arm_first + j] = q
        joint_target_q_out[coord0 + layout.arm_first + j] = q
    for finger in range(2):
        coord = coord0 + layout.finger_left
        if finger == 1:
            coord = coord0 + layout.finger_right
        joint_q_out[coord] = default_robot_q_in[ARM_DOFS + finger]
        joint_target_q_out[coord] = default_robot_q_in[ARM_DOFS + finger]
    for j in range(layout.dofs_per_world):
        joint_qd_out[dof0 + j] = 0.0
        joint_target_qd_out[dof0 + j] = 0.0

    r = params.xy_range
    px = params.table_x + wp.randf(rng, -r, r)
    py = params.table_y + wp.randf(rng, -r, r)
    wx = params.table_x + wp.randf(rng, -r, r)
    wy = params.table_y + wp.randf(rng, -r, r)
    for _attempt in range(64):
        if wp.length(wp.vec2(wx - px, wy - py)) >= params.min_separation:
            break
        wx = params.table_x + wp.randf(rng, -r, r)
        wy = params.table_y + wp.randf(rng, -r, r)
    sep = wp.vec2(wx - px, wy - py)
    if wp.length(sep) < params.min_separation:
        direction = wp.vec2(1.0, 0.0)
        if wp.length(sep) > 1.0e-6:
            direction = wp.normalize(sep)
        wx = px + params.min_separation * direction[0]
        wy = py + params.min_separation * direction[1]

    place_cube(
        coord0 + layout.white_coord,
        wx,
        wy,
        params.table_z + 0.5 * params.white_size,
        wp.randf(rng, -params.yaw_range, params.yaw_range),
        joint_q_out,
    )
    place_cube(
        coord0 + layout.purple_coord,
        px,
        py,
        params.table_z + 0.5 * params.purple_size,
        wp.randf(rng, -params.yaw_range, params.yaw_range),
        joint_q_out,
    )
    start_grasped = False
    start_stacked = False
    if params.grasped_starts + params.stack_starts > 0.0:  # drawn last: the draws above are a plain run's
        start = wp.randf(rng)
        start_grasped = start < params.grasped_starts
        start_stacked = not start_grasped and start < params.grasped_starts + params.stack_starts
    if start_stacked:
        pose = wp.randi(rng, 0, stack_arm_q_in.shape[0])
        for j in range(ARM_DOFS):
            joint_q_out[coord0 + layout.arm_first + j] = stack_arm_q_in[pose, j]
            joint_target_q_out[coord0 + layout.arm_first + j] = stack_arm_q_in[pose, j]
    if start_grasped or start_stacked:
        opening = 0.5 * params.white_size  # closed on the cube's side, the drive squeezing
        target = float(0.0)
        if start_stacked:  # anywhere from there to fully open, the drive holding it
            opening = wp.randf(rng, 0.5 * params.white_size, params.finger_open)
            target = opening
        for finger in range(2):
            coord = coord0 + layout.finger_left
            if finger == 1:
                coord = coord0 + layout.finger_right
            joint_q_out[coord] = opening
            joint_target_q_out[coord] = target
    c.start_grasped[world] = start_grasped or start_stacked
    c.start_stacked[world] = start_stacked
    c.settled_steps[world] = 0

    c.steps[world] = 0
    c.return_sum[world] = 0.0
    c.grasped[world] = False
    c.lifted_aligned[world] = False
    c.stacked[world] = False


@wp.kernel
def place_in_gripper(
    done_in: wp.array(dtype=wp.bool),
    params: ResetParams,
    layout: WorldLayout,
    counters_in: EpisodeCounters,
    joint_q_out: wp.array(dtype=float),
    body_q_out: wp.array(dtype=wp.transform),
    body_qd_out: wp.array(dtype=wp.spatial_vector),
):
    """For the worlds just reset with a grasped or a stack start: the white cube's free joint and body at the grip
    site, upright, its faces square to the fingers, moved up along the hand's axis by a draw from
    ``[0, hand_offset]`` (a grasp from the table holds the cube wherever the fingers closed on it), at rest; for a
    stack start the purple cube moved under it, on the table (its yaw as drawn). Runs after forward kinematics has
    placed the hand."""
    world = wp.tid()
    if not (done_in[world] and counters_in.start_grasped[world]):
        return
    base = world * layout.bodies_per_world
    grip = body_q_out[base + layout.grip_body]
    p = wp.transform_get_translation(grip)
    # the hand points down: turned half about its x axis the cube stands upright, as on the table (its quaternion
    # then reads as a table cube's, and policies that read it meet one cube, not an upside-down twin)
    q = wp.transform_get_rotation(grip) * wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), wp.pi)
    if params.hand_offset > 0.0:  # a stream of its own: the reset's draws stay those of a run without offsets
        episode = counters_in.episode_count[world] - 1
        rng = wp.rand_init(params.seed + 104729, world + done_in.shape[0] * episode)
        p = p + wp.randf(rng, 0.0, params.hand_offset) * wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
    coord = world * layout.coords_per_world + layout.white_coord
    for i in range(3):
        joint_q_out[coord + i] = p[i]
    for i in range(4):
        joint_q_out[coord + 3 + i] = q[i]
    body_q_out[base + layout.white_body] = wp.transform(p, q)
    body_qd_out[base + layout.white_body] = wp.spatial_vector()
    if counters_in.start_stacked[world]:
        coord = world * layout.coords_per_world + layout.purple_coord
        joint_q_out[coord + 0] = p[0]
        joint_q_out[coord + 1] = p[1]
        purple = body_q_out[base + layout.purple_body]
        at = wp.transform_get_translation(purple)
        body_q_out[base + layout.purple_body] = wp.transform(
            wp.vec3(p[0], p[1], at[2]), wp.transform_get_rotation(purple)
        )


@wp.kernel
def mask_articulations(
    done_in: wp.array(dtype=wp.bool), articulations_per_world: int, mask_out: wp.array(dtype=wp.bool)
):
    """Select the articulations of the worlds being reset, for forward kinematics. Shape (num_articulations,)."""
    art = wp.tid()
    mask_out[art] = done_in[art // articulations_per_world]
