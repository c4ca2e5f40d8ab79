"""Episode bookkeeping after each policy step: phase flags, success, time limit, physics health. One thread per world.

Phase flags (sticky within an episode; ``S_a``/``S_b`` cube sides, ``z_t`` table top, ``e`` the grip site):

- **held** (this step): the white-cube centre is within ``hold_distance`` of ``e`` and the cube's bottom is at least
  ``lift_min`` above the table, i.e. it is off the table between the fingers.
- **grasped**: held at some step of this episode.
- **lifted_aligned**: held at some step while centred over the purple cube (xy error < ``stack_xy_tol``) with its
  bottom between ``stack_z_tol`` below and ``align_z_band`` above the purple cube's top.
- **stacked**: the stack pose of Algorithm 3 (xy error < ``stack_xy_tol``, height error < ``stack_z_tol``) is
  reached with the gripper let go (``D_ae > release_distance``) and the purple cube still resting on the table.
  The episode terminates on that step.

A world is unhealthy when any of its body poses is not finite or a body moves faster than ``max_body_speed``;
it is truncated and counted in ``physics_resets``.
"""

import warp as wp

from .reward import RewardParams, stack_pose_reached


@wp.struct
class EpisodeParams:
    """Thresholds of the phase flags (m, m/s) and the time limit (policy steps)."""

    hold_distance: float
    lift_min: float
    align_z_band: float
    release_distance: float
    max_body_speed: float
    max_steps: int


@wp.kernel
def update_episodes(
    body_q_in: wp.array(dtype=wp.transform),
    body_qd_in: wp.array(dtype=wp.spatial_vector),
    reward_in: wp.array(dtype=float),
    bodies_per_world: int,
    white_body: int,
    purple_body: int,
    grip_body: int,
    reward_params: RewardParams,
    params: EpisodeParams,
    steps_inout: wp.array(dtype=wp.int32),
    return_inout: wp.array(dtype=float),
    grasped_inout: wp.array(dtype=wp.bool),
    lifted_aligned_inout: wp.array(dtype=wp.bool),
    stacked_inout: wp.array(dtype=wp.bool),
    physics_resets_inout: wp.array(dtype=wp.int32),
    terminated_out: wp.array(dtype=wp.bool),
    truncated_out: wp.array(dtype=wp.bool),
    done_out: wp.array(dtype=wp.bool),
    episode_steps_out: wp.array(dtype=wp.int32),
    episode_return_out: wp.array(dtype=float),
    grasped_out: wp.array(dtype=wp.bool),
    lifted_aligned_out: wp.array(dtype=wp.bool),
    stacked_out: wp.array(dtype=wp.bool),
):
    """Advance each world's episode by one step. ``*_inout`` persist across steps; ``*_out`` are this step's report
    (for a world that finishes now they describe the finished episode). All arrays have shape (N,)."""
    world = wp.tid()
    base = world * bodies_per_world

    healthy = bool(True)
    for b in range(bodies_per_world):
        x = body_q_in[base + b]
        v = body_qd_in[base + b]
        p = wp.transform_get_translation(x)
        if (
            not (wp.isfinite(p) and wp.isfinite(wp.transform_get_rotation(x)) and wp.isfinite(v))
            or wp.length(wp.spatial_top(v)) > params.max_body_speed
        ):
            healthy = False

    p_a = wp.transform_get_translation(body_q_in[base + white_body])
    p_b = wp.transform_get_translation(body_q_in[base + purple_body])
    p_e = wp.transform_get_translation(body_q_in[base + grip_body])
    rp = reward_params
    d_ae = wp.length(p_a - p_e)
    white_bottom = p_a[2] - 0.5 * rp.white_size - rp.table_z
    held = d_ae < params.hold_distance and white_bottom > params.lift_min

    dx = p_a[0] - p_b[0]
    dy = p_a[1] - p_b[1]
    above_purple = white_bottom - rp.purple_size
    aligned = wp.sqrt(dx * dx + dy * dy) < rp.stack_xy_tol
    aligned = aligned and above_purple > -rp.stack_z_tol and above_purple < params.align_z_band
    purple_on_table = wp.abs(p_b[2] - rp.table_z - 0.5 * rp.purple_size) < rp.stack_z_tol
    success = stack_pose_reached(p_a, p_b, rp) and d_ae > params.release_distance and purple_on_table

    grasped = grasped_inout[world] or held
    lifted_aligned = lifted_aligned_inout[world] or (held and aligned)
    stacked = stacked_inout[world] or success
    steps = steps_inout[world] + 1
    ret = return_inout[world] + reward_in[world]

    terminated = success and healthy
    truncated = (not terminated) and (steps >= params.max_steps or not healthy)
    if not healthy:
        physics_resets_inout[world] = physics_resets_inout[world] + 1

    terminated_out[world] = terminated
    truncated_out[world] = truncated
    done_out[world] = terminated or truncated
    episode_steps_out[world] = steps
    episode_return_out[world] = ret
    grasped_out[world] = grasped
    lifted_aligned_out[world] = lifted_aligned
    stacked_out[world] = stacked

    steps_inout[world] = steps
    return_inout[world] = ret
    grasped_inout[world] = grasped
    lifted_aligned_inout[world] = lifted_aligned
    stacked_inout[world] = stacked
