"""The paper's reward (Algorithm 3) as a Warp kernel, one thread per world.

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


@wp.struct
class RewardTerms:
    """The reward kernel's outputs, each float32 (N,)."""

    reward: wp.array(dtype=float)
    r_dis: wp.array(dtype=float)
    r_lif: wp.array(dtype=float)
    r_ali: wp.array(dtype=float)
    r_sta: wp.array(dtype=float)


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


@wp.kernel
def compute_reward(
    body_q_in: wp.array(dtype=wp.transform),
    layout: WorldLayout,
    params: RewardParams,
    terms_out: RewardTerms,
):
    """Reward terms of every world from the body poses (one thread per world)."""
    world = wp.tid()
    terms = algorithm3(
        body_position(body_q_in, world, layout.white_body, layout),
        body_position(body_q_in, world, layout.purple_body, layout),
        body_position(body_q_in, world, layout.left_tip_body, layout),
        body_position(body_q_in, world, layout.right_tip_body, layout),
        body_position(body_q_in, world, layout.grip_body, layout),
        params,
    )
    write_terms(world, terms, params, terms_out)


@wp.kernel
def reward_of_points(points_in: wp.array2d(dtype=wp.vec3), params: RewardParams, terms_out: RewardTerms):
    """Reward terms from the points ``a, b, c, d, e`` of each world (``points_in`` (N, 5)), for differentiation:
    the same Algorithm 3 as :func:`compute_reward` without the body lookup."""
    world = wp.tid()
    terms = algorithm3(
        points_in[world, 0], points_in[world, 1], points_in[world, 2], points_in[world, 3], points_in[world, 4], params
    )
    write_terms(world, terms, params, terms_out)
