"""Newton's joint arrays <-> MuJoCo's ``qpos`` / ``qvel`` / ``ctrl`` rows, one thread per world, for the MuJoCo C
backend (:class:`monopick.sim.physics.MuJoCoCPhysics`).

Newton lays a world's joints out as MuJoCo does (checked against Newton's own conversion when the backend is
built), with two differences, both at the cubes' free joints (parent and child frames at the body origin, centre of
mass at the origin, so the body pose *is* the joint pose):

- the orientation quaternion is ``x, y, z, w`` in Newton and ``w, x, y, z`` in MuJoCo;
- the angular velocity is in the world frame in Newton and in the body frame in MuJoCo (the linear velocity is the
  body origin's, in the world frame, in both).

The drives: actuator ``a`` of MuJoCo's model reads Newton's position target of coordinate ``ctrl_coord[a]`` or, for
a velocity actuator, its velocity target of dof ``ctrl_dof[a]`` (Newton keeps position targets per coordinate and
velocity targets per dof).
"""

import warp as wp


@wp.kernel
def newton_to_mujoco(
    joint_q_in: wp.array(dtype=float),
    joint_qd_in: wp.array(dtype=float),
    target_q_in: wp.array(dtype=float),
    target_qd_in: wp.array(dtype=float),
    free_coords: wp.array(dtype=int),
    free_dofs: wp.array(dtype=int),
    ctrl_coord: wp.array(dtype=int),
    ctrl_dof: wp.array(dtype=int),
    ctrl_velocity: wp.array(dtype=wp.bool),
    qpos_out: wp.array2d(dtype=wp.float64),
    qvel_out: wp.array2d(dtype=wp.float64),
    ctrl_out: wp.array2d(dtype=wp.float64),
):
    """Each world's Newton coordinates, velocities and drive targets as MuJoCo's (N, nq), (N, nv), (N, nu) rows."""
    world = wp.tid()
    nq, nv, nu = qpos_out.shape[1], qvel_out.shape[1], ctrl_out.shape[1]
    for i in range(nq):
        qpos_out[world, i] = wp.float64(joint_q_in[world * nq + i])
    for i in range(nv):
        qvel_out[world, i] = wp.float64(joint_qd_in[world * nv + i])
    for j in range(free_coords.shape[0]):
        c, d = world * nq + free_coords[j], world * nv + free_dofs[j]
        rot = wp.quat(joint_q_in[c + 3], joint_q_in[c + 4], joint_q_in[c + 5], joint_q_in[c + 6])
        qpos_out[world, free_coords[j] + 3] = wp.float64(rot[3])
        qpos_out[world, free_coords[j] + 4] = wp.float64(rot[0])
        qpos_out[world, free_coords[j] + 5] = wp.float64(rot[1])
        qpos_out[world, free_coords[j] + 6] = wp.float64(rot[2])
        w_body = wp.quat_rotate_inv(rot, wp.vec3(joint_qd_in[d + 3], joint_qd_in[d + 4], joint_qd_in[d + 5]))
        for k in range(3):
            qvel_out[world, free_dofs[j] + 3 + k] = wp.float64(w_body[k])
    for a in range(nu):
        if ctrl_velocity[a]:
            ctrl_out[world, a] = wp.float64(target_qd_in[world * nv + ctrl_dof[a]])
        else:
            ctrl_out[world, a] = wp.float64(target_q_in[world * nq + ctrl_coord[a]])


@wp.kernel
def mujoco_to_newton(
    qpos_in: wp.array2d(dtype=wp.float64),
    qvel_in: wp.array2d(dtype=wp.float64),
    free_coords: wp.array(dtype=int),
    free_dofs: wp.array(dtype=int),
    joint_q_out: wp.array(dtype=float),
    joint_qd_out: wp.array(dtype=float),
):
    """The inverse of :func:`newton_to_mujoco` for the coordinates and velocities."""
    world = wp.tid()
    nq, nv = qpos_in.shape[1], qvel_in.shape[1]
    for i in range(nq):
        joint_q_out[world * nq + i] = float(qpos_in[world, i])
    for i in range(nv):
        joint_qd_out[world * nv + i] = float(qvel_in[world, i])
    for j in range(free_coords.shape[0]):
        c, d, first = world * nq + free_coords[j], world * nv + free_dofs[j], free_coords[j]
        rot = wp.quat(
            float(qpos_in[world, first + 4]),
            float(qpos_in[world, first + 5]),
            float(qpos_in[world, first + 6]),
            float(qpos_in[world, first + 3]),
        )
        for k in range(4):
            joint_q_out[c + 3 + k] = rot[k]
        dof = free_dofs[j] + 3
        w_world = wp.quat_rotate(
            rot, wp.vec3(float(qvel_in[world, dof]), float(qvel_in[world, dof + 1]), float(qvel_in[world, dof + 2]))
        )
        for k in range(3):
            joint_qd_out[d + 3 + k] = w_world[k]
