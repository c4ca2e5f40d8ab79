"""Policy actions to joint drive targets: damped-least-squares differential IK, one thread per world.

For world ``w`` with grip-site Jacobian ``J`` (6 x 6, linear rows first, base frame, from pytorch-kinematics) and
action ``a`` (7 numbers, clipped to [-1, 1]):

- twist ``x = a[0:6] * action_scale`` (m, rad per policy step), non-finite entries taken as 0 (and the step counted);
- arm step ``dq = J^T (J J^T + damping^2 I)^-1 x``, each joint's step clipped to ``step_limit`` (its velocity limit
  times the policy period);
- position targets ``q + dq`` and velocity targets ``dq / policy_dt`` for the arm's drives;
- the fingers: ``gripper_position`` 0 (binary, the paper's) opens both to ``finger_open`` when ``a[6] >= 0``, else
  (NaN included) closes them to 0; 1 (position) sets each to ``finger_open * (clip(a[6]) + 1) / 2`` (NaN: 0).

The 6 x 6 system is solved by Cholesky in registers: a batched LAPACK call costs more than the whole solve here.
"""

import warp as wp

from .layout import ARM_DOFS, WorldLayout

mat66 = wp.types.matrix(shape=(6, 6), dtype=float)
vec6 = wp.types.vector(length=6, dtype=float)


@wp.func
def solve_spd6(a: mat66, b: vec6) -> vec6:
    """``a^-1 b`` for a symmetric positive definite 6 x 6 ``a``."""
    low = mat66()
    for j in range(6):
        diag = a[j, j]
        for k in range(j):
            diag -= low[j, k] * low[j, k]
        low[j, j] = wp.sqrt(wp.max(diag, 1.0e-12))
        for i in range(j + 1, 6):
            off = a[i, j]
            for k in range(j):
                off -= low[i, k] * low[j, k]
            low[i, j] = off / low[j, j]
    y = vec6()
    for i in range(6):
        v = b[i]
        for k in range(i):
            v -= low[i, k] * y[k]
        y[i] = v / low[i, i]
    x = vec6()
    for ii in range(6):
        i = 5 - ii
        v = y[i]
        for k in range(i + 1, 6):
            v -= low[k, i] * x[k]
        x[i] = v / low[i, i]
    return x


@wp.struct
class ControlParams:
    """Action scaling and drive limits."""

    action_scale: vec6
    step_limit: vec6
    damping: float
    policy_dt: float
    finger_open: float
    gripper_position: int
    """0: the binary gripper of the paper; 1: the finger target follows the action (``EnvConfig.gripper``)."""


@wp.kernel
def actions_to_targets(
    actions_in: wp.array2d(dtype=float),
    jacobian_in: wp.array3d(dtype=float),
    joint_q_in: wp.array(dtype=float),
    params: ControlParams,
    layout: WorldLayout,
    nonfinite_inout: wp.array(dtype=wp.int32),
    joint_target_q_out: wp.array(dtype=float),
    joint_target_qd_out: wp.array(dtype=float),
):
    """``actions_in`` (N, 7), ``jacobian_in`` (N, 6, 6) at ``joint_q_in``; joint arrays are Newton's flat per-model
    arrays, indexed through ``layout``. ``nonfinite_inout`` (N,) counts the steps whose actions held NaN or inf."""
    world = wp.tid()
    jac = mat66()
    twist = vec6()
    finite = wp.isfinite(actions_in[world, 6])
    for i in range(6):
        a = actions_in[world, i]
        if not wp.isfinite(a):  # never feed NaN to the drives: the entry acts as 0, and the step is counted
            a = 0.0
            finite = False
        twist[i] = wp.clamp(a, -1.0, 1.0) * params.action_scale[i]
        for j in range(ARM_DOFS):
            jac[i, j] = jacobian_in[world, i, j]
    jjt = jac * wp.transpose(jac)
    for i in range(6):
        jjt[i, i] = jjt[i, i] + params.damping * params.damping
    step = wp.transpose(jac) * solve_spd6(jjt, twist)

    coord0 = world * layout.coords_per_world
    dof0 = world * layout.dofs_per_world
    for j in range(ARM_DOFS):
        dq = wp.clamp(step[j], -params.step_limit[j], params.step_limit[j])
        joint_target_q_out[coord0 + layout.arm_first + j] = joint_q_in[coord0 + layout.arm_first + j] + dq
        joint_target_qd_out[dof0 + layout.arm_first + j] = dq / params.policy_dt
    if not finite:
        nonfinite_inout[world] = nonfinite_inout[world] + 1
    grip = actions_in[world, 6]
    opening = float(0.0)
    if params.gripper_position == 1:
        if wp.isfinite(grip):
            opening = params.finger_open * 0.5 * (wp.clamp(grip, -1.0, 1.0) + 1.0)
    elif grip >= 0.0:
        opening = params.finger_open
    joint_target_q_out[coord0 + layout.finger_left] = opening
    joint_target_q_out[coord0 + layout.finger_right] = opening
