"""monopick.diff.physics: gradients of cube rollouts against central finite differences, and its errors.

The simulation is float32, so the checks are directional (one random direction per input) with stated steps, on
rollouts of 0.12 s in which the cube slides under a push (tolerance 3 %, 5 % for the stiffness); a gradient
off by three times the tolerance fails."""

import numpy as np
import pytest
import torch

from monopick.diff.physics import CubePhysics

N, T = 4, 120  # worlds, 1 ms substeps


@pytest.fixture(scope="module")
def physics():
    return CubePhysics(N)


def push_inputs(physics, rng):
    """Cubes at rest, kicked along x and pushed along y by more than friction holds, so they slide throughout."""
    g = torch.Generator().manual_seed(int(rng.integers(2**31)))
    mass = physics.default_mass * (0.7 + 0.6 * torch.rand(N, generator=g))
    friction = 0.2 + 0.2 * torch.rand(N, generator=g)
    velocity0 = torch.zeros(N, 6)
    velocity0[:, 0] = 0.2 + 0.3 * torch.rand(N, generator=g)
    forces = torch.zeros(T, N, 6)
    # up to 0.6 m g: well short of tipping the cube (m g at its centre's height), so every corner stays loaded
    forces[:, :, 1] = (friction * mass * 9.81 * (1.2 + 0.3 * torch.rand(N, generator=g)))[None]
    inputs = dict(pose0=physics.resting_pose(), velocity0=velocity0, forces=forces, mass=mass, friction=friction,
                  stiffness=torch.full((N,), 2500.0))  # fmt: skip
    weights = torch.randn(N, 2, generator=g)
    return inputs, weights, g


def directional_check(physics, inputs, loss_of, name, direction, h, rel=0.03):
    """``loss_of(poses)`` is one loss per world (the worlds are independent), so one pair of rollouts checks every
    world's directional derivative; the floor for derivatives near 0 is 1 % of the largest one."""
    inputs = {k: v.clone() for k, v in inputs.items()}
    inputs[name].requires_grad_()
    loss_of(physics.rollout(**inputs, record_every=T)).sum().backward()
    analytic = (inputs[name].grad * direction).reshape(-1, N, inputs[name].shape[-1] if direction.ndim > 1 else 1)
    analytic = analytic.sum(dim=(0, 2)) if direction.ndim > 1 else analytic.flatten()
    with torch.no_grad():
        plus, minus = ({**inputs, name: inputs[name] + s * h * direction} for s in (1, -1))
        loss_plus, loss_minus = (loss_of(physics.rollout(**x, record_every=T)) for x in (plus, minus))
        fd = (loss_plus - loss_minus) / (2 * h)
    tolerance = rel * fd.abs() + 0.01 * fd.abs().max()
    assert ((analytic - fd).abs() <= tolerance).all(), (name, analytic, fd)
    wrong = 1.0 + 3.0 * rel
    assert ((wrong * analytic - fd).abs() > tolerance).any(), (name, f"the check cannot tell a gradient x{wrong}")
    return analytic


def test_push_gradients_match_central_differences(physics, rng):
    inputs, weights, g = push_inputs(physics, rng)
    loss_of = lambda poses: (poses[-1, :, :2] * weights).sum(-1)  # noqa: E731
    kick = torch.zeros(N, 6)
    kick[:, :2] = torch.randn(N, 2, generator=g)
    push = torch.zeros(T, N, 6)
    push[:, :, :2] = torch.randn(N, 2, generator=g)[None] * 0.1
    directional_check(physics, inputs, loss_of, "velocity0", kick, 1e-2)
    directional_check(physics, inputs, loss_of, "forces", push, 3e-2)
    directional_check(physics, inputs, loss_of, "friction", torch.randn(N, generator=g), 1e-2)
    directional_check(physics, inputs, loss_of, "mass", torch.randn(N, generator=g) * physics.default_mass, 2e-2)
    shift = torch.zeros(N, 7)
    shift[:, :2] = torch.randn(N, 2, generator=g)
    directional_check(physics, inputs, loss_of, "pose0", shift, 1e-3)


def test_stiffness_gradient_from_the_depth_a_pressed_cube_sinks(physics, rng):
    inputs, _, g = push_inputs(physics, rng)
    inputs["velocity0"].zero_()
    inputs["forces"].zero_()
    inputs["forces"][:, :, 2] = -(0.5 + torch.rand(N, generator=g))[None]  # pressed down, no slide
    inputs["stiffness"] = 1500.0 + 2000.0 * torch.rand(N, generator=g)
    weights = 0.5 + torch.rand(N, generator=g)  # one sign: the worlds do not cancel
    analytic = directional_check(physics, inputs, lambda poses: poses[-1, :, 2] * weights * 1e3,
                                 "stiffness", 0.5 + torch.rand(N, generator=g), 20.0, rel=0.05)  # fmt: skip
    assert (analytic != 0.0).all()


def test_rollout_checks_its_inputs_and_its_backward(physics):
    inputs, _, _ = push_inputs(physics, np.random.default_rng(0))
    with pytest.raises(ValueError, match="forces must have shape"):
        physics.rollout(**{**inputs, "forces": inputs["forces"][:, :2]})
    with pytest.raises(ValueError, match="mass must be positive"):
        physics.rollout(**{**inputs, "mass": -inputs["mass"]})
    first = {**inputs, "friction": inputs["friction"].clone().requires_grad_()}
    poses = physics.rollout(**first, record_every=T)
    physics.rollout(**inputs, record_every=T)  # rewrites the model's parameters
    with pytest.raises(RuntimeError, match="call backward before the next rollout"):
        poses.sum().backward()
    poses = physics.rollout(**first, record_every=T)
    poses[-1, :, 0].sum().backward()
    assert first["friction"].grad.abs().min() > 0  # sliding cubes: every world's friction matters
