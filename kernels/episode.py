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

Success bonus (``EnvConfig.success_bonus``, Algorithm 3 only): a stack ends the episode, so under the paper's reward
alone a policy that hovers at the stack pose until the time limit (hand backed off less than ``release_distance``,
or the gripper still closed) collects more than one that stacks. With the bonus the stacking step ``t`` (of
``T = max_steps``, counted from 1) also pays ``success_bonus_rate`` ``b = 2 S`` for each of the ``T - t + 1`` steps
from it to the limit, itself included. ``S`` bounds every step's reward, which lies in ``[0, S]``
(:func:`monopick.sim.kernel_params.step_reward_bound`: 29.6 with the authors' weights), and the stacking step's own
reward ``R_t`` is > 0 (``r_sta = D_ae > release_distance`` there). So, for any discount ``gamma`` in (0, 1] (1: the
undiscounted return), of two continuations of the same history up to step ``t - 1`` the one that stacks at ``t``
returns more than

- one that never stacks: that one collects at most ``S`` on each of the steps ``t .. T``, ``S (T - t + 1)``, less
  than ``R_t + b (T - t + 1)``;
- one that stacks at a later step ``t + n``: at most ``S`` on each of the ``n`` steps it waits and on its stacking
  step, plus its bonus ``b (T - t - n + 1)``: ``b (T - t + 1) - S (n - 1)`` at most, again less.

Discounting only shrinks later rewards, all >= 0, and the bonus is paid at once, so neither bound grows
with ``gamma < 1``. Nothing is promised between continuations that part before either stacks (what each earns before
stacking counts as well). The bonus needs the settled success test (``settle_steps`` k >= 1, which
``EnvConfig.validate`` requires with it), so a cube tossed through the stack band collects nothing; k = 1 still
counts a cube slower than ``settle_speed`` at the top of a throw, while k >= 2 rules out any free flight, whose
velocity changes by ``g policy_dt`` (0.16 m/s at 60 Hz) > 2 ``settle_speed`` per step.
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
    """Paid on a successful step per step left before the time limit, that step included (0: the paper's reward
    alone; ``monopick.sim.kernel_params.success_bonus_rate``)."""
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
    """The current episode began with the white cube in the gripper (a grasped or a stack start)."""
    start_stacked: wp.array(dtype=wp.bool)
    """... and at the stack pose (a stack start)."""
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
    start_stacked: wp.array(dtype=wp.bool)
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
        # steps counts this step: a policy that does not stack could still collect max_steps - steps + 1 steps
        reward = reward + params.success_bonus_rate * float(params.max_steps - steps + 1)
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
    r.start_stacked[world] = c.start_stacked[world]
    write_state(world, body_q_in, joint_q_in, layout, grasping_in[world], r.final_state)
