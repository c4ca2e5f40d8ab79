"""Physics of the environment: Newton's model, state and control stepped by the MuJoCo-Warp solver.

One policy step is ``substeps`` solver steps of ``policy_dt / substeps`` each, in place on one state. On a GPU they
are captured once as a CUDA graph and replayed, so a policy step's physics costs one launch.
"""

from __future__ import annotations

import mujoco_warp
import newton
import warp as wp
from newton.solvers import SolverMuJoCo


def make_solver(
    model: newton.Model, use_mujoco_cpu: bool = False, iterations: int = 20, ls_iterations: int = 10,
    integrator: str = "implicitfast", cone: str = "elliptic",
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
        model: the finalized scene (:func:`monopick.scene.build_scene`).
        policy_dt: duration of one policy step [s].
        substeps: solver steps per policy step.
        solver_settings: keyword arguments of :func:`make_solver`.
    """

    def __init__(self, model: newton.Model, policy_dt: float, substeps: int, **solver_settings) -> None:
        self.model = model
        self.solver = make_solver(model, **solver_settings)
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
        with wp.ScopedCapture(device=self.model.device) as capture:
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
        arrays = {f"state.{k}": getattr(self.state, k) for k in ("joint_q", "joint_qd", "body_q", "body_qd")}
        arrays.update({f"control.{k}": getattr(self.control, k) for k in ("joint_target_q", "joint_target_qd")})

        def collect(prefix: str, obj: object, depth: int = 0) -> None:
            for key, value in vars(obj).items():
                if isinstance(value, wp.array):
                    arrays[f"{prefix}.{key}"] = value
                elif depth < 2 and hasattr(value, "__dict__") and type(value).__module__.startswith("mujoco_warp"):
                    collect(f"{prefix}.{key}", value, depth + 1)

        collect("solver", self.solver.mjw_data)
        return arrays
