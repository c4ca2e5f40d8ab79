"""Physics of the environment: Newton's model, state and control stepped by MuJoCo, on one of two backends
(``EnvConfig.physics_backend``):

- ``"mujoco-warp"`` (:class:`Physics`): Newton's MuJoCo-Warp solver, all worlds in one batch on the Warp device. On
  a GPU the substeps are captured once as a CUDA graph and replayed, so a policy step's physics costs one launch.
- ``"mujoco-c"`` (:class:`MuJoCoCPhysics`, CPU only): the same MuJoCo model (Newton's conversion of one world)
  stepped by MuJoCo's C library, one ``MjData`` per world, on CPU threads. On a CPU, MuJoCo-Warp pays a kernel
  launch per stage of every substep and runs each on one core; the C library pays neither.

One policy step is ``substeps`` solver steps of ``policy_dt / substeps`` each, in place on one Newton state.
"""

from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor

import mujoco
import mujoco_warp
import newton
import numpy as np
import torch
import warp as wp
from newton.solvers import SolverMuJoCo

from ..kernels.mujoco_coords import mujoco_to_newton, newton_to_mujoco
from .config import PHYSICS_BACKENDS

GRASP_FRICTION_C = 3.0
"""Friction at which the scripted expert's grasps hold under MuJoCo C (they slip at the scene's default 1)."""
"""``EnvConfig.physics_backend`` values: :class:`Physics` and :class:`MuJoCoCPhysics`."""


def newton_arrays(state: newton.State, control: newton.Control) -> dict[str, wp.array]:
    """Newton's state and drive targets by name, the part of a physics step's inputs both backends share."""
    arrays = {f"state.{k}": getattr(state, k) for k in ("joint_q", "joint_qd", "body_q", "body_qd")}
    arrays.update({f"control.{k}": getattr(control, k) for k in ("joint_target_q", "joint_target_qd")})
    return arrays


def make_solver(
    model: newton.Model, use_mujoco_cpu: bool = False, iterations: int = 20, ls_iterations: int = 10,
    integrator: str = "implicitfast", cone: str = "elliptic", separate_worlds: bool | None = None,
) -> SolverMuJoCo:  # fmt: skip
    """Newton's MuJoCo solver as this scene needs it: elliptic friction cones with a high impedance ratio hold a
    grasp without slip; contact and constraint budgets per world fit two cubes, two fingers and the table. The
    keyword settings are :class:`monopick.EnvConfig`'s ``solver_*`` fields."""
    solver = SolverMuJoCo(
        model,
        use_mujoco_cpu=use_mujoco_cpu,
        solver="newton",
        integrator=integrator,
        cone=cone,
        impratio=10.0,
        iterations=iterations,
        ls_iterations=ls_iterations,
        nconmax=64,
        njmax=256,
        separate_worlds=separate_worlds,
    )
    if solver.mjw_model is not None:
        # The solver and its line search sometimes stop at their iteration limits while a grasp is squeezed or
        # random actions jam the fingers; the solution is still used (the expert stacks 150/150) and a printf per
        # world and step would bury every log. Both are counted instead, in info["solver_overflow"].
        limits = mujoco_warp.OverflowType.LS_ITERATIONS | mujoco_warp.OverflowType.ITERATIONS
        solver.mjw_model.opt.warn_overflow &= ~int(limits)
    return solver


class Physics:
    """``model``'s state and control, advanced by :meth:`step` one policy step at a time.

    Args:
        model: the finalized scene (:func:`monopick.sim.scene.build_scene`).
        policy_dt: duration of one policy step [s].
        substeps: solver steps per policy step.
        solver_settings: keyword arguments of :func:`make_solver`.
    """

    def __init__(self, model: newton.Model, policy_dt: float, substeps: int, **solver_settings) -> None:
        self.model = model
        self.solver = make_solver(model, **solver_settings)
        # put_data leaves this one uninitialised: its slots past the live contacts, never read, would carry each
        # process's stray memory into checkpoints, which then differ between two runs of one config
        self.solver.mjw_data.contact.geomcollisionid.zero_()
        self.overflow = self.solver.mjw_data.overflow
        """(N,) int32: each world's MuJoCo-Warp overflows (``mujoco_warp.OverflowType`` bits) ORed over its life."""
        self.state = model.state()
        self.control = model.control()
        self.substeps = substeps
        self.substep_dt = policy_dt / substeps
        self._graph = self._capture() if model.device.is_cuda else None

    def _simulate(self) -> None:
        for _ in range(self.substeps):
            self.solver.step(self.state, self.state, self.control, None, self.substep_dt)

    def _capture(self) -> wp.Graph:
        self._simulate()  # loads every kernel module before capture; the env resets the state afterwards
        # CUDA cannot capture on the legacy default stream, which torch's current stream (the env's launches run
        # there) usually is: capture on a stream of our own, entered after the work queued before it
        with wp.ScopedStream(wp.Stream(self.model.device)), wp.ScopedCapture(device=self.model.device) as capture:
            self._simulate()
        return capture.graph

    def step(self) -> None:
        """Advance the state by one policy step under the current control targets."""
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._simulate()

    def arrays(self) -> dict[str, wp.array]:
        """Every device array the next :meth:`step` reads, by name: Newton's state and drive targets and the
        solver's own data (warm starts included); for checkpoints."""
        arrays = newton_arrays(self.state, self.control)

        def collect(prefix: str, obj: object, depth: int = 0) -> None:
            for key, value in vars(obj).items():
                if isinstance(value, wp.array):
                    arrays[f"{prefix}.{key}"] = value
                elif depth < 2 and hasattr(value, "__dict__") and type(value).__module__.startswith("mujoco_warp"):
                    collect(f"{prefix}.{key}", value, depth + 1)

        collect("solver", self.solver.mjw_data)
        return arrays


class MuJoCoCPhysics:
    """:class:`Physics` on MuJoCo's C library: the same interface (``state``, ``control``, :meth:`step`,
    :meth:`arrays`, ``overflow``), the CPU only.

    Newton converts one world into MuJoCo's model (``SolverMuJoCo(use_mujoco_cpu=True)``: the same bodies, contacts,
    drives, gravity compensation and solver options as MuJoCo-Warp's); every world steps its own ``MjData`` from
    Newton's state, and writes its coordinates back into it; forward kinematics then gives the body poses. The
    solver's warm starts persist per world, as in MuJoCo-Warp. A world whose step MuJoCo finds unstable (it resets
    such a world itself) comes back with non-finite coordinates, so the env truncates and counts it like any
    blown-up world.

    **Experimental**: on the same model MuJoCo C and MuJoCo-Warp agree step for step until the fingers squeeze the
    white cube, and then part: at the scene's friction 1, MuJoCo C lets a firm grasp slip and spin the cube out of
    the fingers within a few steps (Newton's own ``use_mujoco_cpu=True`` solver does the same), so the scripted
    expert, tuned on MuJoCo-Warp, stacks nothing. At friction 3 (``scene.friction``, the ``ppo-state`` presets) it
    stacks on both backends (benchmarks/RESULTS.md).

    Args:
        threads: CPU threads stepping the worlds (MuJoCo releases Python's lock while it steps); 0: torch's.
    """

    warned = False

    def __init__(
        self, model: newton.Model, policy_dt: float, substeps: int, threads: int = 0, **solver_settings
    ) -> None:
        if model.device.is_cuda:
            raise ValueError("the mujoco-c physics backend runs on the CPU; use mujoco-warp on a GPU")
        # MuJoCo takes the larger friction of two touching geoms: the scene's (fingers, cubes) beside the floor's 1
        if not MuJoCoCPhysics.warned and float(model.shape_material_mu.numpy().max()) < GRASP_FRICTION_C:
            MuJoCoCPhysics.warned = True
            warnings.warn(
                f"physics_backend='mujoco-c' holds grasps of this scene only at friction >= {GRASP_FRICTION_C} "
                "(--env scene.friction=3; see MuJoCoCPhysics)", stacklevel=3,
            )  # fmt: skip
        self.model = model
        self.substeps = substeps
        self.substep_dt = policy_dt / substeps
        self.state = model.state()
        self.control = model.control()
        template = make_solver(model, use_mujoco_cpu=True, separate_worlds=True, **solver_settings)
        self.mj_model = template.mj_model
        self.mj_model.opt.timestep = self.substep_dt
        n, m = model.world_count, self.mj_model
        layout = self._layout(model, m)
        self._free_coords, self._free_dofs, self._ctrl_coord, self._ctrl_dof, self._ctrl_velocity = layout
        f64 = wp.float64
        self.qpos = wp.zeros((n, m.nq), dtype=f64, device="cpu")
        self.qvel = wp.zeros((n, m.nv), dtype=f64, device="cpu")
        self.ctrl = wp.zeros((n, m.nu), dtype=f64, device="cpu")
        self.warmstart = wp.zeros((n, m.nv), dtype=f64, device="cpu")
        """(N, nv): each world's solver warm start (``MjData.qacc_warmstart``), part of the checkpointed state."""
        self.overflow = wp.zeros(n, dtype=wp.int32, device="cpu")
        """(N,) int32, always 0: MuJoCo C grows its buffers instead of overflowing them."""
        self._check_layout(template)
        self._datas = [mujoco.MjData(m) for _ in range(n)]
        self._views = (self.qpos.numpy(), self.qvel.numpy(), self.ctrl.numpy(), self.warmstart.numpy())
        threads = min(threads or torch.get_num_threads(), n)
        self._chunks = np.array_split(np.arange(n), threads)
        self._pool = ThreadPoolExecutor(threads) if threads > 1 else None

    @staticmethod
    def _layout(model: newton.Model, m: mujoco.MjModel) -> tuple[wp.array, ...]:
        """Free joints' first coordinate and dof in a world, and each actuator's joint (coordinate, dof) and kind."""
        free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if m.nq != model.joint_coord_count // model.world_count or m.nv != model.joint_dof_count // model.world_count:
            raise RuntimeError("mujoco-c backend: MuJoCo's model has other coordinates than a Newton world")
        if np.abs(m.body_ipos[m.jnt_bodyid[free]]).max(initial=0.0) > 1e-9:
            raise RuntimeError("mujoco-c backend: free bodies are expected to have their centre of mass at the origin")
        if np.any(m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
            raise RuntimeError("mujoco-c backend: only joint actuators are mapped")
        ctrl_joint = m.actuator_trnid[:, 0]
        # A position drive pulls towards its target (bias -kp q); a velocity drive's bias is -kd qdot alone.
        ctrl_velocity = m.actuator_biasprm[:, 1] == 0.0
        as_wp = lambda values, dtype: wp.array(np.asarray(values), dtype=dtype, device="cpu")  # noqa: E731
        return (
            as_wp(m.jnt_qposadr[free], int), as_wp(m.jnt_dofadr[free], int),
            as_wp(m.jnt_qposadr[ctrl_joint], int), as_wp(m.jnt_dofadr[ctrl_joint], int), as_wp(ctrl_velocity, wp.bool),
        )  # fmt: skip

    def _check_layout(self, template: SolverMuJoCo) -> None:
        """Each MuJoCo joint sits at its Newton joint's coordinate, and the cubes' free joints convert to MuJoCo's
        rest pose (``qpos0``, the bodies' initial poses) by this backend's conventions."""
        model, m = self.model, self.mj_model
        moving = [j for j in range(model.joint_count // model.world_count) if model.joint_dof_dim.numpy()[j].sum()]
        starts, labels = model.joint_q_start.numpy(), model.joint_label
        newton_at = {int(starts[j]): labels[j].rsplit("/", 1)[-1] for j in moving}
        for j in range(m.njnt):
            if not m.joint(j).name.endswith(newton_at.get(int(m.jnt_qposadr[j]), "\0")):
                raise RuntimeError(f"mujoco-c backend: MuJoCo joint {m.joint(j).name!r} is not at its Newton joint")
        self._to_mujoco()
        free_coords = self._free_coords.numpy()
        cube_coords = np.concatenate([np.arange(c, c + 7) for c in free_coords])
        if not np.allclose(self.qpos.numpy()[0, cube_coords], m.qpos0[cube_coords], atol=1e-6):
            raise RuntimeError("mujoco-c backend: the free joints do not convert to MuJoCo's qpos")

    def _to_mujoco(self) -> None:
        s, c = self.state, self.control
        wp.launch(
            newton_to_mujoco, dim=self.model.world_count,
            inputs=[s.joint_q, s.joint_qd, c.joint_target_q, c.joint_target_qd, self._free_coords, self._free_dofs,
                    self._ctrl_coord, self._ctrl_dof, self._ctrl_velocity],
            outputs=[self.qpos, self.qvel, self.ctrl], device="cpu",
        )  # fmt: skip

    def _step_worlds(self, worlds: np.ndarray) -> None:
        qpos, qvel, ctrl, warmstart = self._views
        m, unstable = self.mj_model, mujoco.mjtWarning.mjWARN_BADQACC
        for w in worlds:
            d = self._datas[w]
            d.qpos[:], d.qvel[:], d.ctrl[:], d.qacc_warmstart[:] = qpos[w], qvel[w], ctrl[w], warmstart[w]
            resets = d.warning[unstable].number
            mujoco.mj_step(m, d, self.substeps)
            qpos[w], qvel[w], warmstart[w] = d.qpos, d.qvel, d.qacc_warmstart
            if d.warning[unstable].number != resets:
                qpos[w] = np.nan

    def step(self) -> None:
        """Advance the state by one policy step under the current control targets."""
        self._to_mujoco()
        if self._pool is None:
            self._step_worlds(self._chunks[0])
        else:
            list(self._pool.map(self._step_worlds, self._chunks))
        s = self.state
        wp.launch(
            mujoco_to_newton, dim=self.model.world_count,
            inputs=[self.qpos, self.qvel, self._free_coords, self._free_dofs], outputs=[s.joint_q, s.joint_qd],
            device="cpu",
        )  # fmt: skip
        newton.eval_fk(self.model, s.joint_q, s.joint_qd, s)

    def arrays(self) -> dict[str, wp.array]:
        """Every array the next :meth:`step` reads, by name (as :meth:`Physics.arrays`): Newton's state and drive
        targets and each world's warm start."""
        arrays = newton_arrays(self.state, self.control)
        arrays["solver.qacc_warmstart"] = self.warmstart
        return arrays


def make_physics(
    backend: str, model: newton.Model, policy_dt: float, substeps: int, threads: int = 0, **solver_settings
) -> Physics | MuJoCoCPhysics:
    """The physics of ``backend`` (one of :data:`PHYSICS_BACKENDS`)."""
    if backend == "mujoco-c":
        return MuJoCoCPhysics(model, policy_dt, substeps, threads=threads, **solver_settings)
    if backend != "mujoco-warp":
        raise ValueError(f"physics backend must be one of {PHYSICS_BACKENDS}, got {backend!r}")
    return Physics(model, policy_dt, substeps, **solver_settings)
