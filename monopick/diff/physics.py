"""Differentiable cube physics: the white cube on the table, N worlds, stepped by Newton's ``SolverSemiImplicit``
under a ``wp.Tape``, as a torch function of the initial state, the applied forces and the physical parameters.

    physics = CubePhysics(num_worlds=64, device="cpu")
    poses = physics.rollout(pose0, velocity0, forces, mass, friction, stiffness)   # (R, N, 7), differentiable
    loss = (poses[-1, :, 0] - target).square().sum(); loss.backward()              # mass.grad, friction.grad ...

What is differentiable here, and what is not:

- the cube's motion on the table under SemiImplicit's penalty contact (normal stiffness ``ke``, damping ``kd``,
  viscous friction ``kf`` capped at Coulomb ``mu`` times the normal force), with respect to the initial pose and
  velocity, the force and torque applied at its centre in every substep, its mass (inertia scaled with it), the
  friction coefficient and the contact stiffness. Contacts are found once, at the start of a rollout, and kept (a
  cube sliding flat keeps its four bottom corners on the table; one that tips over or leaves the table is not
  modelled): broad and narrow phase give no gradient, and the contact normals are constants (Newton's "frozen
  normals");
- not the env's physics: :class:`monopick.PickPlaceEnv` steps MuJoCo-Warp, which Warp cannot differentiate, and
  not the arm. ``benchmarks/grad_physics.py`` measures how far these trajectories are from MuJoCo-Warp's.

Stable settings (explicit penalty contact on a 38 g cube): substeps of 1 ms, ``ke`` 2500 N/m, ``kd`` 2 N s/m,
``kf`` 5 N s/m per contact; at 1/600 s the resting cube rocks and gradients stop agreeing with finite differences
(``docs/diff_physics.md`` gives the horizons).
"""

from __future__ import annotations

import newton
import numpy as np
import torch
import warp as wp

from ..sim.scene_spec import SceneSpec
from .bridge import TapedOp, apply


@wp.kernel
def set_parameters(
    mass_in: wp.array(dtype=float),
    friction_in: wp.array(dtype=float),
    stiffness_in: wp.array(dtype=float),
    unit_inertia_in: wp.array(dtype=wp.mat33),
    cube_body_in: wp.array(dtype=wp.int32),
    table_shape_in: wp.array(dtype=wp.int32),
    cube_shape_in: wp.array(dtype=wp.int32),
    body_mass_out: wp.array(dtype=float),
    body_inv_mass_out: wp.array(dtype=float),
    body_inertia_out: wp.array(dtype=wp.mat33),
    body_inv_inertia_out: wp.array(dtype=wp.mat33),
    shape_mu_out: wp.array(dtype=float),
    shape_ke_out: wp.array(dtype=float),
):
    """World ``w``'s cube mass (inertia ``mass * unit_inertia``) and the friction and stiffness of its two shapes
    (contacts average a pair's values, so both take the same)."""
    w = wp.tid()
    m = mass_in[w]
    body = cube_body_in[w]
    body_mass_out[body] = m
    body_inv_mass_out[body] = 1.0 / m
    body_inertia_out[body] = unit_inertia_in[w] * m
    body_inv_inertia_out[body] = wp.inverse(unit_inertia_in[w]) * (1.0 / m)
    for shape in range(2):
        s = table_shape_in[w]
        if shape == 1:
            s = cube_shape_in[w]
        shape_mu_out[s] = friction_in[w]
        shape_ke_out[s] = stiffness_in[w]


@wp.kernel
def set_state(
    pose_in: wp.array(dtype=wp.transform),
    velocity_in: wp.array(dtype=wp.spatial_vector),
    cube_body_in: wp.array(dtype=wp.int32),
    body_q_out: wp.array(dtype=wp.transform),
    body_qd_out: wp.array(dtype=wp.spatial_vector),
):
    w = wp.tid()
    body_q_out[cube_body_in[w]] = pose_in[w]
    body_qd_out[cube_body_in[w]] = velocity_in[w]


@wp.kernel
def apply_forces(
    forces_in: wp.array2d(dtype=wp.spatial_vector),
    step: int,
    cube_body_in: wp.array(dtype=wp.int32),
    body_f_out: wp.array(dtype=wp.spatial_vector),
):
    w = wp.tid()
    body_f_out[cube_body_in[w]] = forces_in[step, w]


@wp.kernel
def record_poses(
    body_q_in: wp.array(dtype=wp.transform),
    row: int,
    cube_body_in: wp.array(dtype=wp.int32),
    poses_out: wp.array2d(dtype=wp.transform),
):
    w = wp.tid()
    poses_out[row, w] = body_q_in[cube_body_in[w]]


class _Rollout(TapedOp):
    name = "CubePhysics.rollout"
    inputs = {
        "pose0": wp.transform,
        "velocity0": wp.spatial_vector,
        "forces": wp.spatial_vector,
        "mass": wp.float32,
        "friction": wp.float32,
        "stiffness": wp.float32,
    }
    differentiable = frozenset(inputs)

    def __init__(self, physics: CubePhysics, steps: int, record_every: int) -> None:
        self.physics, self.steps, self.record_every = physics, steps, record_every
        physics.rollouts += 1
        self.number = physics.rollouts

    def before_backward(self) -> None:
        if self.physics.rollouts != self.number:
            raise RuntimeError(
                "CubePhysics.rollout: a later rollout rewrote the model's mass, friction and stiffness, which this "
                "one's backward reads; call backward before the next rollout (or use one CubePhysics per rollout)"
            )

    def outputs(self, inputs):
        rows = self.steps // self.record_every + 1
        poses = torch.empty(rows, self.physics.num_worlds, 7, device=inputs["pose0"].device)
        return {"poses": (poses, wp.transform)}

    def record(self, views, outputs):
        p, n, model = self.physics, self.physics.num_worlds, self.physics.model
        wp.launch(
            set_parameters,
            dim=n,
            inputs=[views["mass"], views["friction"], views["stiffness"], p.unit_inertia, p.cube_body,
                    p.table_shape, p.cube_shape],
            outputs=[model.body_mass, model.body_inv_mass, model.body_inertia, model.body_inv_inertia,
                     model.shape_material_mu, model.shape_material_ke],
        )  # fmt: skip
        # One state per substep: the tape replays each step against the state it read (warp issue #1350).
        states = [model.state(requires_grad=True) for _ in range(self.steps + 1)]
        wp.launch(
            set_state,
            dim=n,
            inputs=[views["pose0"], views["velocity0"], p.cube_body],
            outputs=[states[0].body_q, states[0].body_qd],
        )
        contacts = p.pipeline.contacts()
        p.pipeline.collide(states[0], contacts)
        control = model.control()
        for t in range(self.steps):
            if t % self.record_every == 0:
                wp.launch(record_poses, dim=n, inputs=[states[t].body_q, t // self.record_every, p.cube_body],
                          outputs=[outputs["poses"]])  # fmt: skip
            states[t].clear_forces()
            wp.launch(apply_forces, dim=n, inputs=[views["forces"], t, p.cube_body], outputs=[states[t].body_f])
            p.solver.step(states[t], states[t + 1], control, contacts, p.dt)
        if self.steps % self.record_every == 0:
            wp.launch(record_poses, dim=n, inputs=[states[-1].body_q, self.steps // self.record_every, p.cube_body],
                      outputs=[outputs["poses"]])  # fmt: skip
        self.states, self.contacts = states, contacts  # the tape reads them in the backward


def cube_on_table(spec: SceneSpec, kd: float = 2.0, kf: float = 5.0) -> newton.ModelBuilder:
    """One world: the table (a static box, top at z = 0, centred at the origin) and the white cube (a free body)
    resting at its centre; contact settings as :class:`CubePhysics` documents."""
    world = newton.ModelBuilder()
    cfg = newton.ModelBuilder.ShapeConfig(density=spec.cube_density, ke=2.5e3, kd=kd, kf=kf, mu=spec.friction)
    half_table = 0.5 * spec.table_size
    world.add_shape_box(-1, xform=wp.transform((0.0, 0.0, -0.5 * spec.table_thickness), wp.quat_identity()),
                        hx=half_table, hy=half_table, hz=0.5 * spec.table_thickness, cfg=cfg)  # fmt: skip
    half = 0.5 * spec.white_size
    body = world.add_body(xform=wp.transform((0.0, 0.0, half), wp.quat_identity()))
    world.add_shape_box(body, hx=half, hy=half, hz=half, cfg=cfg)
    return world


class CubePhysics:
    """``num_worlds`` copies of the table and the white cube (``spec``'s sizes and density), differentiable.

    Args:
        num_worlds: N.
        device: Warp / torch device.
        spec: the table's and the white cube's sizes and the cube's density. The table is centred at the origin with
            its top at z = 0 (small coordinates keep float32 positions precise).
        dt: substep [s].
        kd, kf: contact damping [N s/m] and viscous friction slope [N s/m] (module doc).
    """

    def __init__(
        self, num_worlds: int, device: str = "cpu", spec: SceneSpec | None = None, dt: float = 1e-3,
        kd: float = 2.0, kf: float = 5.0,
    ) -> None:  # fmt: skip
        spec = spec or SceneSpec()
        self.num_worlds, self.dt, self.spec = num_worlds, dt, spec
        self.device = wp.get_device(device)
        builder = newton.ModelBuilder()
        builder.replicate(cube_on_table(spec, kd, kf), num_worlds)
        self.model = builder.finalize(device=self.device, requires_grad=True)
        shape_body = self.model.shape_body.numpy()
        self.cube_body = wp.array(np.arange(num_worlds, dtype=np.int32), dtype=wp.int32, device=self.device)
        cube_shapes = np.array([np.flatnonzero(shape_body == w)[0] for w in range(num_worlds)], dtype=np.int32)
        shape_world = self.model.shape_world.numpy()
        tables = np.array([np.flatnonzero((shape_world == w) & (shape_body == -1))[0] for w in range(num_worlds)])
        self.cube_shape = wp.array(cube_shapes, dtype=wp.int32, device=self.device)
        self.table_shape = wp.array(tables.astype(np.int32), dtype=wp.int32, device=self.device)
        mass = self.model.body_mass.numpy()[:num_worlds]
        inertia = self.model.body_inertia.numpy()[:num_worlds] / mass[:, None, None]
        self.unit_inertia = wp.array(inertia.astype(np.float32), dtype=wp.mat33, device=self.device)
        self.default_mass = float(mass[0])
        self.solver = newton.solvers.SolverSemiImplicit(self.model)
        self.rollouts = 0
        self.pipeline = newton.CollisionPipeline(
            self.model, broad_phase="explicit", requires_grad=True, rigid_contact_max=16 * num_worlds
        )

    def resting_pose(self) -> torch.Tensor:
        """(N, 7) the cube touching the table at its centre, the pose a rollout usually starts from."""
        pose = torch.tensor([0.0, 0.0, 0.5 * self.spec.white_size, 0.0, 0.0, 0.0, 1.0])
        return pose.repeat(self.num_worlds, 1).to(wp.device_to_torch(self.device))

    def rollout(
        self,
        pose0: torch.Tensor,
        velocity0: torch.Tensor,
        forces: torch.Tensor,
        mass: torch.Tensor,
        friction: torch.Tensor,
        stiffness: torch.Tensor,
        record_every: int = 1,
    ) -> torch.Tensor:
        """The cube's poses (R, N, 7), R = T // record_every + 1 (the first is ``pose0``), world frame [m].

        Args:
            pose0: (N, 7) initial pose, position then quaternion x, y, z, w.
            velocity0: (N, 6) initial linear [m/s] then angular [rad/s] velocity, world frame.
            forces: (T, N, 6) force [N] then torque [N m] applied at the cube's centre in each of T substeps.
            mass: (N,) [kg]; friction: (N,) Coulomb coefficient; stiffness: (N,) contact ``ke`` [N/m].
        """
        steps = forces.shape[0]
        n = self.num_worlds
        shapes = {"pose0": (n, 7), "velocity0": (n, 6), "forces": (steps, n, 6), "mass": (n,), "friction": (n,),
                  "stiffness": (n,)}  # fmt: skip
        given = {"pose0": pose0, "velocity0": velocity0, "forces": forces, "mass": mass, "friction": friction,
                 "stiffness": stiffness}  # fmt: skip
        for name, tensor in given.items():
            if tuple(tensor.shape) != shapes[name]:
                raise ValueError(f"{name} must have shape {shapes[name]}, got {tuple(tensor.shape)}")
        if steps < 1 or record_every < 1:
            raise ValueError(f"a rollout needs >= 1 substep and record_every >= 1, got {steps}, {record_every}")
        if not bool((mass > 0).all()):
            raise ValueError("mass must be positive")
        inputs = {name: tensor.to(torch.float32).contiguous() for name, tensor in given.items()}
        with wp.ScopedDevice(self.device):
            (poses,) = apply(_Rollout(self, steps, record_every), **inputs)
        return poses
