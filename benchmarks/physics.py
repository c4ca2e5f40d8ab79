"""Physics-only throughput of the scene: Newton's SolverMuJoCo stepping N worlds (2 substeps per env step).

    python -m benchmarks.physics --device cuda --num-envs 1024 4096 16384
    python -m benchmarks.physics --device cpu --num-envs 1 16 --backends mujoco-warp mujoco-c

``mujoco-warp`` is MuJoCo-Warp on the Warp device (CUDA graph on a GPU); ``mujoco-c`` is C MuJoCo
(``use_mujoco_cpu=True``), which steps only a single Newton world, so it runs for N = 1 alone.
"""

from __future__ import annotations

import argparse
import time

import warp as wp

from benchmarks.common import median_seconds, report
from monopick.sim.config import resolve_device
from monopick.sim.physics import make_solver
from monopick.sim.scene import build_scene

SUBSTEPS = 2
DT = 1.0 / 120.0


def measure(backend: str, num_envs: int, args: argparse.Namespace) -> dict:
    device = wp.get_device(resolve_device(args.device))
    with wp.ScopedDevice(device):
        start = time.perf_counter()
        model, _ = build_scene(num_envs, device=device)
        solver = make_solver(model, use_mujoco_cpu=backend == "mujoco-c")
        state, control = model.state(), model.control()

        def simulate() -> None:
            for _ in range(SUBSTEPS):
                solver.step(state, state, control, None, DT)

        simulate()
        step = simulate
        if device.is_cuda:
            with wp.ScopedCapture() as capture:
                simulate()
            step = lambda: wp.capture_launch(capture.graph)  # noqa: E731
        setup_s = time.perf_counter() - start
        seconds = median_seconds(step, device, args.steps, args.warmup, args.repeats)
    return {
        "benchmark": "physics",
        "backend": backend,
        "card": device.name,
        "num_envs": num_envs,
        "substeps": SUBSTEPS,
        "setup_s": round(setup_s, 2),
        "step_ms": round(1e3 * seconds / args.steps, 3),
        "env_steps_per_s": round(num_envs * args.steps / seconds, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--backends", nargs="+", default=["mujoco-warp"], choices=("mujoco-warp", "mujoco-c"))
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    configs = [(b, n) for b in args.backends for n in args.num_envs if b != "mujoco-c" or n == 1]
    report([measure(b, n, args) for b, n in configs], ("card", "backend", "num_envs", "step_ms", "env_steps_per_s"))


if __name__ == "__main__":
    main()
