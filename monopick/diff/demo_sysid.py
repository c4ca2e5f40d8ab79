"""Demo 3: system identification. Each world's white cube, of unknown friction coefficient and mass, is kicked along
the table, pushed for 0.15 s and left to slide for 0.15 s (1 ms substeps); its recorded path (x, y every 10 ms) is
the data. From a common guess (friction 0.3, the nominal mass), friction and mass are recovered by
gradient descent through :class:`monopick.diff.physics.CubePhysics` on the squared path error, against a (1+1)-ES
given as many forward rollouts. Parameters are log friction and log mass (so both stay positive). Sliding under a
force ``F``, ``a = F / m - mu g``; coasting, ``a = -mu g``: the two phases tell mass from friction.
"""

from __future__ import annotations

import torch

from .physics import CubePhysics
from .search import Problem

STEPS, RECORD_EVERY = 300, 10
TOLERANCE = 0.02  # relative error of each parameter


def sysid_problem(num_envs: int, seed: int, device: str) -> tuple[Problem, dict]:
    """The problem (parameters per world: log friction, log mass [log kg]) and what the figure shows."""
    physics = CubePhysics(num_envs, device=device)
    torch_device = physics.resting_pose().device
    generator = torch.Generator().manual_seed(seed + 3)
    m0 = physics.default_mass
    true_friction = 0.2 + 0.2 * torch.rand(num_envs, generator=generator)
    true_mass = m0 * (0.85 + 0.35 * torch.rand(num_envs, generator=generator))
    velocity0 = torch.zeros(num_envs, 6)
    velocity0[:, 0] = 0.3
    # Pushed for the first half (at most 0.7 m g: the cube never tips), then left to slide: the push shows F / m - mu g,
    # the coast mu g alone.
    push = torch.zeros(STEPS, 1)
    push[: STEPS // 2] = 0.6 * m0 * 9.81
    forces = torch.zeros(STEPS, num_envs, 6)
    forces[:, :, 0] = push
    forces[:, :, 1] = 0.3 * push * (2 * torch.rand(num_envs, generator=generator) - 1)  # a sideways share per world
    pose0 = physics.resting_pose()
    velocity0, forces = velocity0.to(torch_device), forces.to(torch_device)

    def path(log_params: torch.Tensor) -> torch.Tensor:
        friction, mass = log_params.to(torch_device).exp().unbind(1)
        poses = physics.rollout(pose0, velocity0, forces, mass, friction, torch.full_like(mass, 2500.0), RECORD_EVERY)
        return poses[..., :2]

    truth = torch.stack((true_friction.log(), true_mass.log()), dim=1)
    with torch.no_grad():
        recorded = path(truth)

    def loss(log_params: torch.Tensor, stage: int) -> torch.Tensor:
        return (1e3 * (path(log_params) - recorded)).square().mean(dim=(0, 2)).cpu()  # mm^2

    def errors(log_params: torch.Tensor) -> dict[str, torch.Tensor]:
        relative = (log_params.cpu() - truth).exp() - 1.0
        return {"friction_pct": 100 * relative[:, 0].abs(), "mass_pct": 100 * relative[:, 1].abs()}

    def success(log_params: torch.Tensor) -> torch.Tensor:
        e = errors(log_params)
        return (e["friction_pct"] < 100 * TOLERANCE) & (e["mass_pct"] < 100 * TOLERANCE)

    initial = torch.stack((torch.full((num_envs,), 0.3).log(), torch.full((num_envs,), m0).log()), dim=1)
    problem = Problem("sysid", loss, initial, torch.tensor([0.3, 0.3]), errors, success, optimizer="lbfgs")
    figure = {"recorded": recorded.cpu(), "path": lambda p: path(p).detach().cpu()}
    return problem, figure
