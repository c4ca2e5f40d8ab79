"""The differentiable cube physics (:class:`monopick.diff.physics.CubePhysics`): speed, memory, how far back its
gradients hold, and how far its trajectories are from the env's MuJoCo-Warp.

    python -m benchmarks.grad_physics speed --device cpu --num-envs 16 256 --steps 300
    python -m benchmarks.grad_physics horizon --steps 50 100 200 400 800 1600
    python -m benchmarks.grad_physics mujoco

- ``speed``: one rollout forward, and forward plus backward, of N worlds over T substeps of 1 ms; the memory the
  forward keeps for the backward (one Newton state per substep), per world and substep.
- ``horizon``: the gradient of the cube's final x position with respect to friction, mass and initial velocity
  against central differences (relative error), and the gradient's size, as T grows, in three scenarios
  (:data:`SCENARIOS`): sliding, coming to a stop, and dropped onto the table.
- ``mujoco``: the sysid demo's push (0.15 s at 0.6 m g, then 0.15 s coasting) in CubePhysics (SemiImplicit penalty
  contact) and in Newton's MuJoCo-Warp with the env's solver settings and substep; the distance between the two
  paths.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch
import warp as wp

from benchmarks.common import report
from monopick.diff.physics import CubePhysics, cube_on_table
from monopick.sim.physics import make_solver
from monopick.sim.scene_spec import SceneSpec

G = 9.81


SCENARIOS = {
    "slide": "pushed by the force that balances friction, it slides at a constant 0.2 m/s",
    "stop": "launched at 0.5 m/s and left alone, it stops after 0.17 s (then static friction holds it)",
    "drop": "let go 3 cm above the table moving at 0.2 m/s, it falls, hits the table and slides to a stop",
}


def _sliding(
    physics: CubePhysics, steps: int, push_share: float, speed: float = 0.2, height: float = 0.0
) -> dict[str, torch.Tensor]:
    """Inputs of a rollout: the cube at x = -0.2 m, ``height`` [m] above the table, moving at ``speed`` [m/s]
    along x, pushed along x by ``push_share`` m g."""
    n, device = physics.num_worlds, physics.resting_pose().device
    pose0 = physics.resting_pose()
    pose0[:, 0] = -0.2
    pose0[:, 2] += height
    velocity0 = torch.zeros(n, 6, device=device)
    velocity0[:, 0] = speed
    mass = torch.full((n,), physics.default_mass, device=device)
    forces = torch.zeros(steps, n, 6, device=device)
    forces[..., 0] = push_share * physics.default_mass * G
    friction = torch.full((n,), 0.3, device=device)
    stiffness = torch.full((n,), 2500.0, device=device)
    return {"pose0": pose0, "velocity0": velocity0, "forces": forces, "mass": mass, "friction": friction,
            "stiffness": stiffness}  # fmt: skip


def _state_bytes(physics: CubePhysics) -> int:
    """Bytes of one Newton state with its gradients: a rollout keeps one per substep for the backward."""
    state = physics.model.state(requires_grad=True)
    arrays = [a for a in vars(state).values() if isinstance(a, wp.array)]
    return sum(a.capacity + (a.grad.capacity if a.grad is not None else 0) for a in arrays)


def speed(args: argparse.Namespace) -> list[dict]:
    rows = []
    for n in args.num_envs:
        for steps in args.steps:
            physics = CubePhysics(n, device=args.device)
            inputs = _sliding(physics, steps, 0.3)
            inputs["friction"].requires_grad_()
            times = {"forward": [], "backward": []}
            for repeat in range(args.repeats + 1):
                wp.synchronize()
                start = time.perf_counter()
                poses = physics.rollout(**inputs, record_every=steps)
                wp.synchronize()
                middle = time.perf_counter()
                poses[-1, :, 0].sum().backward()
                wp.synchronize()
                if repeat:  # the first run compiles
                    times["forward"].append(middle - start)
                    times["backward"].append(time.perf_counter() - middle)
                inputs["friction"].grad = None
            forward, backward = np.median(times["forward"]), np.median(times["backward"])
            rows.append({"device": str(physics.device), "num_envs": n, "steps": steps,
                         "forward_ms": round(1e3 * forward, 1),
                         "forward_backward_ms": round(1e3 * (forward + backward), 1),
                         "world_substeps_per_s_fwd_bwd": round(n * steps / (forward + backward)),
                         "kept_bytes_per_world_substep": round(_state_bytes(physics) / n)})  # fmt: skip
    return rows


def horizon(args: argparse.Namespace) -> list[dict]:
    rows = []
    settings = {"slide": (0.3, 0.2, 0.0), "stop": (0.0, 0.5, 0.0), "drop": (0.0, 0.2, 0.03)}
    for scenario, steps in ((scenario, steps) for scenario in args.scenarios for steps in args.steps):
        physics = CubePhysics(1, device=args.device)
        base = _sliding(physics, steps, *settings[scenario])
        for name, h in (("friction", 1e-3), ("mass", 1e-4), ("velocity0", 1e-3)):
            inputs = {k: v.clone() for k, v in base.items()}
            inputs[name].requires_grad_()
            physics.rollout(**inputs, record_every=steps)[-1, 0, 0].backward()
            analytic = float(inputs[name].grad.flatten()[0])
            finite = []
            for sign in (1.0, -1.0):
                bumped = {k: v.clone() for k, v in base.items()}
                bumped[name].view(-1)[0] += sign * h
                with torch.no_grad():
                    finite.append(float(physics.rollout(**bumped, record_every=steps)[-1, 0, 0]))
            fd = (finite[0] - finite[1]) / (2 * h)
            rows.append({"scenario": scenario, "steps": steps, "seconds": round(steps * physics.dt, 3),
                         "parameter": name,
                         "gradient": round(analytic, 5), "central_difference": round(fd, 5),
                         "relative_error": round(abs(analytic - fd) / max(abs(fd), 1e-9), 4)})  # fmt: skip
    return rows


def mujoco(args: argparse.Namespace) -> list[dict]:
    """Both paths of the sysid push; MuJoCo-Warp at the env's substep (1/240 s) and at 1 ms."""
    spec = dataclasses.replace(SceneSpec(), friction=args.friction)
    physics = CubePhysics(1, device=args.device, spec=spec)
    push_s, coast_s = 0.15, 0.15
    mass = physics.default_mass
    force = 0.6 * mass * G
    rows = []
    steps = round((push_s + coast_s) / physics.dt)
    inputs = _sliding(physics, steps, 0.0)
    inputs["pose0"][:, 0] = 0.0
    inputs["velocity0"][:, 0] = 0.3
    inputs["friction"][:] = spec.friction
    inputs["forces"][: round(push_s / physics.dt), :, 0] = force
    with torch.no_grad():
        semi = physics.rollout(**inputs, record_every=1)[:, 0, :3].cpu().numpy()
    times_semi = np.arange(len(semi)) * physics.dt
    for dt in (1.0 / 240.0, 1e-3):
        model = cube_on_table(spec).finalize(device=args.device)
        solver = make_solver(model)
        state, control = model.state(), model.control()
        qd = state.joint_qd.numpy()  # MuJoCo steps the free joint's coordinates
        qd[:3] = (0.3, 0.0, 0.0)  # linear then angular, world frame
        state.joint_qd.assign(qd)
        path = [state.body_q.numpy()[0, :3].copy()]
        for t in range(round((push_s + coast_s) / dt)):
            f = np.zeros((1, 6), dtype=np.float32)
            f[0, 0] = force if t * dt < push_s - 1e-9 else 0.0
            state.body_f.assign(f)
            solver.step(state, state, control, None, dt)
            path.append(state.body_q.numpy()[0, :3].copy())
        path = np.array(path)
        times = np.arange(len(path)) * dt
        semi_x, semi_z = (np.interp(times, times_semi, semi[:, axis]) for axis in (0, 2))
        rows.append({"mujoco_dt_s": round(dt, 5), "friction": spec.friction,
                     "final_x_semi_implicit_mm": round(1e3 * float(semi[-1, 0]), 2),
                     "final_x_mujoco_mm": round(1e3 * float(path[-1, 0]), 2),
                     "max_path_gap_mm": round(1e3 * float(np.abs(semi_x - path[:, 0]).max()), 2),
                     "max_height_gap_mm": round(1e3 * float(np.abs(semi_z - path[:, 2]).max()), 2)})  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=["speed", "horizon", "mujoco"])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 256])
    parser.add_argument("--steps", type=int, nargs="+", default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS), help="horizon")
    parser.add_argument("--friction", type=float, default=0.3, help="mujoco: the Coulomb coefficient of both")
    args = parser.parse_args()
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    torch.set_num_threads(1)
    if args.what == "speed":
        args.steps = args.steps or [300]
        rows = speed(args)
        report(rows, ["device", "num_envs", "steps", "forward_ms", "forward_backward_ms",
                      "world_substeps_per_s_fwd_bwd", "kept_bytes_per_world_substep"])  # fmt: skip
    elif args.what == "horizon":
        args.steps = args.steps or [50, 100, 200, 400, 800, 1600]
        rows = horizon(args)
        report(rows, ["scenario", "steps", "seconds", "parameter", "gradient", "central_difference", "relative_error"])
    else:
        rows = mujoco(args)
        report(rows, list(rows[0]))


if __name__ == "__main__":
    main()
