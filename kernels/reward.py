"""The rewards as a Warp kernel, one thread per world: the paper's (Algorithm 3, ``EnvConfig.reward="paper"``) and a
staged one (``"staged"``, :func:`staged_reward`, docs/rewards.md). The paper's four terms are computed and reported
(``info["r_dis"]`` ...) under either.

Points (world = robot-base frame, metres): ``a`` white-cube centre, ``b`` purple-cube centre, ``c`` and ``d`` the two
finger tips, ``e`` the grip-site centre (CPE). ``S_a`` and ``S_b`` are the cube sides, ``z_t`` the table-top height.

- ``r_dis = 1 - tanh(alpha * (D_ac + D_ad + 3 D_ae))``
- ``lifted = clip((z_a - z_t - S_a/2) / S_b, 0, lift_clip)``, ``r_lif = lifted``
- ``r_ali = 1 - tanh(gamma * |p_a - p_b - (0, 0, (S_a + S_b)/2)|)`` if ``lifted > 0.5`` else 0;
  ``r_dis = max(r_dis, r_ali)``
- ``r_sta = clip(D_ae, 0, 1)`` if ``|xy_a - xy_b| < stack_xy_tol`` and ``|z_a - z_t - S_b - S_a/2| < stack_z_tol``
  else 0; ``r_dis = max(r_dis, r_sta)``
- ``R = w_dis r_dis + w_lif r_lif + w_ali r_ali + w_sta r_sta``

The paper writes the align target as ``z_a - z_b + (S_a + S_b)/2``; the white cube sits on the purple one when
``z_a = z_b + (S_a + S_b)/2``, so the kernel uses the difference that vanishes there (the authors' code does too).
"""

import warp as wp

from .layout import WorldLayout, body_position


@wp.struct
class RewardParams:
    """Constants of Algorithm 3 (lengths in m, gains in 1/m)."""

    white_size: float
    purple_size: float
    table_z: float
    alpha: float
    gamma: float
    lift_clip: float
    stack_xy_tol: float
    stack_z_tol: float
    w_dis: float
    w_lif: float
    w_ali: float
    w_sta: float
    grasp_distance: float
    """Grasping: the white-cube centre is at most this far from the grip site [m] ..."""
    finger_open: float
    """... and the fingers (each 0 .. finger_open [m]) are closed on it."""
    release_distance: float
    """A stack counts once the grip site is this far from the white cube [m] (``EnvConfig.release_distance``)."""
    kind: int
    """Which reward: 0 Algorithm 3, 1 the staged reward (:func:`staged_reward`); the index of its name in
    ``monopick.sim.config.REWARD_KINDS``."""


GRASP_GAP_SLACK = wp.constant(0.004)
"""The finger gap of a grasp is at most the cube side plus this [m] (open fingers leave 8 cm) ..."""
GRASP_GAP_SQUEEZE = wp.constant(0.02)
"""... and at least the cube side minus this (a firm grasp sinks each finger up to ~7 mm into MuJoCo's soft
contact); closed fingers with nothing between them leave no gap."""


@wp.struct
class RewardTerms:
    """The reward kernel's outputs, each (N,): float32 but for ``grasping`` (bool)."""

    reward: wp.array(dtype=float)
    r_dis: wp.array(dtype=float)
    r_lif: wp.array(dtype=float)
    r_ali: wp.array(dtype=float)
    r_sta: wp.array(dtype=float)
    grasping: wp.array(dtype=wp.bool)


@wp.func
def grasp_test(p_a: wp.vec3, p_e: wp.vec3, finger_left: float, finger_right: float, p: RewardParams) -> bool:
    """The fingers hold the white cube this step: its centre near the grip site and the finger gap (the two finger
    joints' sum) about the cube's side, lifted or not. The one definition of "grasping" (reward, state, info)."""
    gap = finger_left + finger_right
    near = wp.length(p_a - p_e) < p.grasp_distance
    return near and gap < p.white_size + GRASP_GAP_SLACK and gap > p.white_size - GRASP_GAP_SQUEEZE


@wp.func
def release_fraction(finger_left: float, finger_right: float, p: RewardParams) -> float:
    """How far the fingers are open beyond the white cube's side: 0 closed on it, 1 fully open."""
    gap = finger_left + finger_right
    return wp.clamp((gap - p.white_size) / (2.0 * p.finger_open - p.white_size), 0.0, 1.0)


@wp.func
def lift_fraction(p_a: wp.vec3, p: RewardParams) -> float:
    """Height of the white cube's bottom above the table in purple-cube sides, clipped to [0, lift_clip]."""
    return wp.clamp((p_a[2] - p.table_z - 0.5 * p.white_size) / p.purple_size, 0.0, p.lift_clip)


@wp.func
def stack_pose_reached(p_a: wp.vec3, p_b: wp.vec3, p: RewardParams) -> bool:
    """White cube centred over the purple one (xy) at the height of resting on it (z), per Algorithm 3 line 11."""
    dx = p_a[0] - p_b[0]
    dy = p_a[1] - p_b[1]
    z_err = p_a[2] - p.table_z - p.purple_size - 0.5 * p.white_size
    return wp.sqrt(dx * dx + dy * dy) < p.stack_xy_tol and wp.abs(z_err) < p.stack_z_tol


@wp.func
def algorithm3(p_a: wp.vec3, p_b: wp.vec3, p_c: wp.vec3, p_d: wp.vec3, p_e: wp.vec3, params: RewardParams) -> wp.vec4:
    """The terms ``(r_dis, r_lif, r_ali, r_sta)`` of the module doc for the points a .. e."""
    d_ae = wp.length(p_a - p_e)
    r_dis = 1.0 - wp.tanh(params.alpha * (wp.length(p_a - p_c) + wp.length(p_a - p_d) + 3.0 * d_ae))
    lifted = lift_fraction(p_a, params)
    r_ali = float(0.0)
    if lifted > 0.5:
        stack_offset = wp.vec3(0.0, 0.0, 0.5 * (params.white_size + params.purple_size))
        r_ali = 1.0 - wp.tanh(params.gamma * wp.length(p_a - p_b - stack_offset))
    r_dis = wp.max(r_dis, r_ali)
    r_sta = float(0.0)
    if stack_pose_reached(p_a, p_b, params):
        r_sta = wp.clamp(d_ae, 0.0, 1.0)
    r_dis = wp.max(r_dis, r_sta)
    return wp.vec4(r_dis, lifted, r_ali, r_sta)


@wp.func
def weighted_reward(terms: wp.vec4, params: RewardParams) -> float:
    """``R = w_dis r_dis + w_lif r_lif + w_ali r_ali + w_sta r_sta``."""
    return params.w_dis * terms[0] + params.w_lif * terms[1] + params.w_ali * terms[2] + params.w_sta * terms[3]


@wp.func
def write_terms(world: int, terms: wp.vec4, params: RewardParams, terms_out: RewardTerms):
    terms_out.r_dis[world] = terms[0]
    terms_out.r_lif[world] = terms[1]
    terms_out.r_ali[world] = terms[2]
    terms_out.r_sta[world] = terms[3]
    terms_out.reward[world] = weighted_reward(terms, params)


STAGED_REACH_GAIN = wp.constant(0.5)
"""Gain of the staged reach term over the paper's distance sum [1/m]: gentle, so the hand still feels the cube from
its start half a metre away (issue #23 measured 0.5 as the setting that grasped most)."""
STAGED_CARRY_GAIN = wp.constant(3.0)
"""Gains of the carry term over the held cube's distance to its stack pose [1/m]: the gentle one guides across the
table (it still slopes 30 cm away) ..."""
STAGED_CARRY_FINE_GAIN = wp.constant(10.0)
"""... and the sharp one into the stack tolerance (1 cm in height): with the gentle gain alone the last 2 cm pay
0.06 of a stage, less than the noise of the returns, and PPO carried grasped starts over the purple cube in 94 % of
them without ever lowering them into the place stage."""
STAGED_REST_GAIN = wp.constant(10.0)
"""Gain of the rest term over the placed cube's speed [s/m]."""


@wp.func
def staged_reward(
    p_a: wp.vec3,
    p_b: wp.vec3,
    tips: float,
    p_e: wp.vec3,
    grasping: bool,
    released: float,
    white_speed: float,
    p: RewardParams,
) -> float:
    """The staged reward of one step, in [-1, 0]: progress ``s`` in [0, 6] minus its maximum, over 6.

    - reach (not grasping): ``s = 1 - tanh(0.5 (D_ac + D_ad + 3 D_ae))`` in [0, 1] (``tips`` is
      ``D_ac + D_ad``, the finger tips' distances to the white cube);
    - carry (grasping): ``s = 3 - (tanh(3 |p_a - g|) + tanh(10 |p_a - g|)) / 2`` in [2, 3], ``g`` the white cube's
      centre when it rests on the purple one (lifting and aligning are one distance);
    - place (the stack pose of Algorithm 3 reached, held or not):
      ``s = 4 + (released + clip(D_ae / release_distance, 0, 1)) / 2 + 1 - tanh(10 v_a)`` in [4, 6]: open the
      fingers (:func:`release_fraction`), back the hand off to where the episode counts the stack (``D_ae``), and
      keep the cube still (``v_a`` its speed [m/s]); ``s = 6`` is exactly the episode's success test, held.

    Every step costs ``(6 - s) / 6``; only the stack, which ends the episode, stops the cost, so stacking sooner is
    always the better return and no stage pays for waiting in it."""
    s = 1.0 - wp.tanh(STAGED_REACH_GAIN * (tips + 3.0 * wp.length(p_a - p_e)))
    if grasping:
        goal = p_b + wp.vec3(0.0, 0.0, 0.5 * (p.white_size + p.purple_size))
        d = wp.length(p_a - goal)
        s = 3.0 - 0.5 * (wp.tanh(STAGED_CARRY_GAIN * d) + wp.tanh(STAGED_CARRY_FINE_GAIN * d))
    if stack_pose_reached(p_a, p_b, p):
        backed_off = wp.clamp(wp.length(p_a - p_e) / p.release_distance, 0.0, 1.0)
        s = 5.0 + 0.5 * (released + backed_off) - wp.tanh(STAGED_REST_GAIN * white_speed)
    return (s - 6.0) / 6.0


@wp.func
def worst_step_reward(p: RewardParams) -> float:
    """The least one step can pay: 0 under Algorithm 3 (every term >= 0), -1 under the staged reward."""
    if p.kind == 1:
        return -1.0
    return 0.0


@wp.kernel
def compute_reward(
    body_q_in: wp.array(dtype=wp.transform),
    body_qd_in: wp.array(dtype=wp.spatial_vector),
    joint_q_in: wp.array(dtype=float),
    layout: WorldLayout,
    params: RewardParams,
    terms_out: RewardTerms,
):
    """Reward terms, the reward and the grasp test of every world from the body poses and finger joints."""
    world = wp.tid()
    p_a = body_position(body_q_in, world, layout.white_body, layout)
    p_b = body_position(body_q_in, world, layout.purple_body, layout)
    p_c = body_position(body_q_in, world, layout.left_tip_body, layout)
    p_d = body_position(body_q_in, world, layout.right_tip_body, layout)
    p_e = body_position(body_q_in, world, layout.grip_body, layout)
    terms = algorithm3(p_a, p_b, p_c, p_d, p_e, params)
    write_terms(world, terms, params, terms_out)
    coord0 = world * layout.coords_per_world
    left, right = joint_q_in[coord0 + layout.finger_left], joint_q_in[coord0 + layout.finger_right]
    grasping = grasp_test(p_a, p_e, left, right, params)
    terms_out.grasping[world] = grasping
    if params.kind == 1:
        white_speed = wp.length(wp.spatial_top(body_qd_in[world * layout.bodies_per_world + layout.white_body]))
        released = release_fraction(left, right, params)
        tips = wp.length(p_a - p_c) + wp.length(p_a - p_d)
        terms_out.reward[world] = staged_reward(p_a, p_b, tips, p_e, grasping, released, white_speed, params)


@wp.kernel
def reward_of_points(points_in: wp.array2d(dtype=wp.vec3), params: RewardParams, terms_out: RewardTerms):
    """Reward terms from the points ``a, b, c, d, e`` of each world (``points_in`` (N, 5)), for differentiation:
    the same Algorithm 3 as :func:`compute_reward` without the body lookup."""
    world = wp.tid()
    terms = algorithm3(
        points_in[world, 0], points_in[world, 1], points_in[world, 2], points_in[world, 3], points_in[world, 4], params
    )
    write_terms(world, terms, params, terms_out)
