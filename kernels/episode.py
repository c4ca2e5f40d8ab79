"""Episode bookkeeping after each policy step: phase flags, success, time limit, physics health. One thread per world.

Phase flags (sticky within an episode; ``S_a``/``S_b`` cube sides, ``z_t`` table top, ``e`` the grip site):

- **held** (this step): the white-cube centre is within ``hold_distance`` of ``e`` and the cube's bottom is at least
  ``lift_min`` above the table, i.e. it is off the table between the fingers.
- **grasped**: held at some step of this episode.
- **lifted_aligned**: held at some step while centred over the purple cube (xy error < ``stack_xy_tol``) with its
  bottom between ``stack_z_tol`` below and ``align_z_band`` above the purple cube's top.
- **stacked**: the stack pose of Algorithm 3 (xy error < ``stack_xy_tol``, height error < ``stack_z_tol``) is
  reached with the gripper let go (``D_ae > release_distance``) and the purple cube still resting on the table;
  with ``settle_steps`` k >= 1 that must hold, the white cube slower than ``settle_speed``, for k steps in a row
  (a settled stack, not a cube tossed through the band). The episode terminates on that step.

A world is unhealthy when any of its body poses is not finite or a body moves faster than ``max_body_speed``;
it is truncated, counted in ``physics_resets``, and its step pays the least a step can (0 under the paper's reward,
-1 under the staged one), whatever the reward kernel made of its poses.

Success bonus (``EnvConfig.success_bonus``): a stack ends the episode, so under the paper's reward a policy that
hovers aligned over the purple cube until the time limit collects more than one that stacks. With the bonus the
successful step also pays ``success_bonus_rate`` (the most a step short of a stack pays, ``w_dis + w_lif + w_ali``)
for every step left before the limit, so stacking, and stacking sooner, is worth more than any waiting.
"""

import warp as wp

from .layout import WorldLayout, body_position
from .observe import write_state
from .reward import RewardParams, stack_pose_reached, worst_step_reward


@wp.struct
class EpisodeParams:
    """Thresholds of the phase flags (m, m/s) and the time limit (policy steps)."""

    hold_distance: float
    lift_min: float
    align_z_band: float
    release_distance: float
    max_body_speed: float
    max_steps: int
    success_bonus_rate: float
    """Paid on a successful step, per step left before the time limit (0: the paper's reward alone)."""
    settle_steps: int
    """Steps in a row a stack must hold (0 or 1: the step that reaches it)."""
    settle_speed: float


@wp.struct
class EpisodeCounters:
    """Per-world bookkeeping that persists across steps, each (N,); the reset kernel restarts it."""

    steps: wp.array(dtype=wp.int32)
    """Policy steps taken in the current episode."""
    return_sum: wp.array(dtype=float)
    """Reward summed over the current episode."""
    grasped: wp.array(dtype=wp.bool)
    lifted_aligned: wp.array(dtype=wp.bool)
    stacked: wp.array(dtype=wp.bool)
    episode_count: wp.array(dtype=wp.int32)
    """Episodes begun in this world (it numbers the reset's random stream)."""
    physics_resets: wp.array(dtype=wp.int32)
    """Episodes of this world ended by blown-up physics, over the env's life."""
    start_grasped: wp.array(dtype=wp.bool)
    """The current episode began with the white cube in the gripper."""
    settled_steps: wp.array(dtype=wp.int32)
    """Steps in a row the stack has held (with ``settle_steps``)."""


@wp.struct
class StepReport:
    """What one step reports per world, each (N,) unless said. For a world whose episode ends now, the episode
    entries describe the finished episode."""

    terminated: wp.array(dtype=wp.bool)
    truncated: wp.array(dtype=wp.bool)
    done: wp.array(dtype=wp.bool)
    """``terminated or truncated``: the reset kernel resets these worlds."""
    episode_steps: wp.array(dtype=wp.int32)
    episode_return: wp.array(dtype=float)
    held: wp.array(dtype=wp.bool)
    """The white cube is held after this step's physics (module doc): the one held test, also evaluation's."""
    grasped: wp.array(dtype=wp.bool)
    lifted_aligned: wp.array(dtype=wp.bool)
    stacked: wp.array(dtype=wp.bool)
    start_grasped: wp.array(dtype=wp.bool)
    final_state: wp.array2d(dtype=float)
    """(N, STATE_DIM) privileged state after this step's physics, before any reset."""


@wp.kernel
def update_episodes(
    body_q_in: wp.array(dtype=wp.transform),
    body_qd_in: wp.array(dtype=wp.spatial_vector),
    joint_q_in: wp.array(dtype=float),
    layout: WorldLayout,
    grasping_in: wp.array(dtype=wp.bool),
    reward_params: RewardParams,
    params: EpisodeParams,
    reward_inout: wp.array(dtype=float),
    counters_inout: EpisodeCounters,
    report_out: StepReport,
):
    """Advance each world's episode by one step (one thread per world)."""
    world = wp.tid()
    base = world * layout.bodies_per_world

    healthy = bool(True)
    for b in range(layout.bodies_per_world):
        x = body_q_in[base + b]
        v = body_qd_in[base + b]
        p = wp.transform_get_translation(x)
        if (
            not (wp.isfinite(p) and wp.isfinite(wp.transform_get_rotation(x)) and wp.isfinite(v))
            or wp.length(wp.spatial_top(v)) > params.max_body_speed
        ):
            healthy = False

    p_a = body_position(body_q_in, world, layout.white_body, layout)
    p_b = body_position(body_q_in, world, layout.purple_body, layout)
    p_e = body_position(body_q_in, world, layout.grip_body, layout)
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

    c = counters_inout
    if params.settle_steps > 0:
        white_speed = wp.length(wp.spatial_top(body_qd_in[base + layout.white_body]))
        settled = int(0)
        if success and white_speed < params.settle_speed:
            settled = c.settled_steps[world] + 1
        c.settled_steps[world] = settled
        success = settled >= params.settle_steps
    grasped = c.grasped[world] or held
    lifted_aligned = c.lifted_aligned[world] or (held and aligned)
    stacked = c.stacked[world] or success
    steps = c.steps[world] + 1
    terminated = success and healthy
    truncated = (not terminated) and (steps >= params.max_steps or not healthy)
    reward = reward_inout[world]
    if not healthy:
        # The poses are not finite or not physical, so neither is the reward computed from them: pay the least
        # a step can pay, so no policy gains by breaking the physics (and no NaN reaches the learner).
        reward = worst_step_reward(rp)
        reward_inout[world] = reward
    if terminated:
        reward = reward + params.success_bonus_rate * float(params.max_steps - steps)
        reward_inout[world] = reward
    ret = c.return_sum[world] + reward

    if not healthy:
        c.physics_resets[world] = c.physics_resets[world] + 1
    c.steps[world] = steps
    c.return_sum[world] = ret
    c.grasped[world] = grasped
    c.lifted_aligned[world] = lifted_aligned
    c.stacked[world] = stacked

    r = report_out
    r.terminated[world] = terminated
    r.truncated[world] = truncated
    r.done[world] = terminated or truncated
    r.episode_steps[world] = steps
    r.episode_return[world] = ret
    r.held[world] = held
    r.grasped[world] = grasped
    r.lifted_aligned[world] = lifted_aligned
    r.stacked[world] = stacked
    r.start_grasped[world] = c.start_grasped[world]
    write_state(world, body_q_in, joint_q_in, layout, grasping_in[world], r.final_state)
