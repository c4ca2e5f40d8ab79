"""The MuJoCo C physics backend (``EnvConfig.physics_backend="mujoco-c"``): every world stepped as Newton's own
MuJoCo C solver steps it, outputs written, state saved and restored exactly."""

import numpy as np
import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.sim.physics import MuJoCoCPhysics, make_solver
from monopick.sim.scene import build_scene

POLICY_DT, SUBSTEPS = 1.0 / 30.0, 4


def random_worlds(rng, model, index):
    """Arm near its start pose, fingers anywhere, both cubes in the air at random poses and velocities, random
    drive targets: every conversion (free-joint quaternions, body-frame spins, position and velocity drives)."""
    n = model.world_count
    q = model.joint_q.numpy().reshape(n, -1).copy()
    qd = rng.normal(0.0, 0.3, size=(n, model.joint_dof_count // n)).astype(np.float32)
    arm = list(index.arm_dofs)
    q[:, arm] += rng.uniform(-0.2, 0.2, size=(n, len(arm)))
    q[:, list(index.finger_dofs)] = rng.uniform(0.0, 0.04, size=(n, 2))
    for coord in (index.white_coord, index.purple_coord):
        q[:, coord : coord + 3] = rng.uniform((-0.3, 0.5, 0.3), (0.3, 1.0, 0.6), size=(n, 3))
        quat = rng.normal(size=(n, 4))
        q[:, coord + 3 : coord + 7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    target_q = q + rng.normal(0.0, 0.05, size=q.shape)
    target_qd = rng.normal(0.0, 0.2, size=qd.shape)
    return q.astype(np.float32), qd, target_q.astype(np.float32), target_qd.astype(np.float32)


def test_each_world_steps_as_newtons_own_mujoco_c_solver_steps_it(rng):
    n = 3
    model, index = build_scene(n, device="cpu")
    physics = MuJoCoCPhysics(model, POLICY_DT, SUBSTEPS, threads=2, iterations=20, ls_iterations=10)
    q, qd, target_q, target_qd = random_worlds(rng, model, index)
    state, control = physics.state, physics.control
    inputs = ((state.joint_q, q), (state.joint_qd, qd), (control.joint_target_q, target_q),
              (control.joint_target_qd, target_qd))  # fmt: skip
    for array, values in inputs:
        array.assign(values.ravel())
    for array in (physics.state.body_q, physics.state.body_qd):
        array.fill_(float("nan"))  # poisoned: the step must write them
    physics.step()

    one, _ = build_scene(1, device="cpu")
    for w in range(n):
        reference = make_solver(one, use_mujoco_cpu=True, iterations=20, ls_iterations=10)
        state, control = one.state(), one.control()
        state.joint_q.assign(q[w]), state.joint_qd.assign(qd[w])
        control.joint_target_q.assign(target_q[w]), control.joint_target_qd.assign(target_qd[w])
        for _ in range(SUBSTEPS):
            reference.step(state, state, control, None, POLICY_DT / SUBSTEPS)
        got_q = physics.state.joint_q.numpy().reshape(n, -1)[w]
        got_qd = physics.state.joint_qd.numpy().reshape(n, -1)[w]
        # Newton's solver rounds the state to float32 between substeps, the backend only between policy steps.
        np.testing.assert_allclose(got_q, state.joint_q.numpy(), atol=2e-5)
        np.testing.assert_allclose(got_qd, state.joint_qd.numpy(), atol=2e-3)
        assert np.abs(got_q - q[w]).max() > 1e-3  # it moved
        bodies = physics.state.body_q.numpy().reshape(n, index.bodies_per_world, 7)[w]
        np.testing.assert_allclose(bodies, state.body_q.numpy(), atol=2e-5)  # FK of the stepped state
    assert np.isfinite(physics.state.body_qd.numpy()).all()


def test_a_restored_state_steps_on_exactly_like_the_unbroken_run(rng):
    cfg = EnvConfig(num_envs=4, device="cpu", renderer="none", seed=int(rng.integers(1000)), physics_backend="mujoco-c",
                    policy_rate=20.0, episode_seconds=0.5)  # fmt: skip
    env = PickPlaceEnv(cfg)
    env.reset()
    actions = [torch.rand(4, 7) * 2 - 1 for _ in range(8)]
    for a in actions[:4]:
        env.step(a)
    saved = env.state_dict()
    assert saved["solver.qacc_warmstart"].abs().sum() > 0  # the warm starts are part of the state
    unbroken = [env.step(a)[0]["state"].clone() for a in actions[4:]]
    other = PickPlaceEnv(cfg)
    other.load_state_dict(saved)
    resumed = [other.step(a)[0]["state"].clone() for a in actions[4:]]
    for u, r in zip(unbroken, resumed, strict=True):
        torch.testing.assert_close(r, u, rtol=0, atol=0)


def test_the_backend_is_refused_off_the_cpu_and_unknown_backends_are_named():
    with pytest.raises(ValueError, match="runs on the CPU"):
        EnvConfig(device="cuda", physics_backend="mujoco-c").validate()
    with pytest.raises(ValueError, match="physics_backend must be one of"):
        EnvConfig(physics_backend="bullet").validate()
    with pytest.raises(ValueError, match="physics_threads"):
        EnvConfig(physics_backend="mujoco-c", physics_threads=-1).validate()


@pytest.mark.parametrize("friction, least, most", [(3.0, 6, 8), (1.0, 0, 2)])
def test_the_expert_stacks_on_mujoco_c_at_the_presets_friction_and_slips_at_the_default(friction, least, most):
    """The ppo-state task's friction is what makes grasps hold under MuJoCo C (physics.GRASP_FRICTION_C)."""
    from monopick.training.expert import ScriptedExpert
    from monopick.training.presets import PRESETS

    # 8 s: the expert's phases at the preset's 0.5 m/s take longer than its 4 s episodes
    settings = {
        **PRESETS["ppo-state-cpu"]["env"],
        "num_envs": 8,
        "grasped_starts": 0.0,
        "stack_starts": 0.0,
        "seed": 5,
        "episode_seconds": 8.0,
    }
    env = PickPlaceEnv(EnvConfig(**{**settings, "scene": {"friction": friction}}))
    obs, expert = env.reset(), ScriptedExpert(env)
    stacked = torch.zeros(8, dtype=torch.bool)
    for _ in range(env.cfg.episode_length):
        obs, _, terminated, truncated, info = env.step(expert(obs))
        stacked |= info["stacked"] & (terminated | truncated)
    assert least <= int(stacked.sum()) <= most
