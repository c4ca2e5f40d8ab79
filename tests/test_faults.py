"""Faults are counted where users look (``info``, the training log) and the speed-for-fidelity settings reach the
solver: ``EnvConfig.solver_*``, ``info["solver_overflow"]``, ``benchmarks.fidelity`` and ``benchmarks.soak``."""

import argparse

import mujoco_warp
import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.training.expert import ScriptedExpert


def test_solver_settings_reach_mujoco_warp_and_bad_ones_are_named():
    env = PickPlaceEnv(EnvConfig(num_envs=2, device="cpu", image_size=8, solver_iterations=3, solver_ls_iterations=2,
                                 solver_integrator="euler", solver_cone="pyramidal"))  # fmt: skip
    opt = env.physics.solver.mjw_model.opt
    assert (opt.iterations, opt.ls_iterations) == (3, 2)
    assert int(opt.integrator) == 0 and int(opt.cone) == 0  # mjINT_EULER, mjCONE_PYRAMIDAL
    for field, value in (("solver_iterations", 0), ("solver_integrator", "rk5"), ("solver_cone", "round")):
        with pytest.raises(ValueError, match=field):
            EnvConfig(**{field: value}).validate()


def test_solver_overflows_are_counted_per_world_in_info():
    """One solver iteration cannot converge on a grasp: the expert's worlds hit the iteration limit, and the flag
    lands in info without a print being the only trace."""
    env = PickPlaceEnv(EnvConfig(num_envs=3, device="cpu", image_size=8, solver_iterations=1, seed=2))
    expert = ScriptedExpert(env)
    obs = env.reset()
    assert (env.info["solver_overflow"] == 0).all()
    for _ in range(40):
        obs, *_, info = env.step(expert(obs))
    hit = (info["solver_overflow"] & int(mujoco_warp.OverflowType.ITERATIONS)) != 0
    assert hit.any(), info["solver_overflow"]
    assert ((info["solver_overflow"] & ~int(mujoco_warp.OverflowType.ALL)) == 0).all()  # only known bits
    assert info["solver_overflow"].dtype == torch.int32 and info["solver_overflow"].shape == (3,)


def test_fidelity_replay_of_the_reference_does_not_drift_and_fewer_substeps_do():
    from benchmarks.fidelity import _drift, _reference_replay

    args = argparse.Namespace(num_envs=2, device="cpu", seed=4, drift_steps=40)
    actions, path = _reference_replay(args)
    assert float(_drift(args, {}, actions, path).max()) == 0.0
    assert float(_drift(args, {"physics_substeps": 1}, actions, path).max()) > 0.01  # mm


def test_soak_counts_no_fault_for_the_expert_and_every_nan_of_a_poisoned_policy(monkeypatch):
    from benchmarks import soak

    args = argparse.Namespace(num_envs=2, device="cpu", seed=1, image_size=8, chunk=5, steps=10, minutes=0)
    clean = soak.soak("expert", args)
    assert clean["env_steps"] == 20 and clean["nan_obs"] == 0 and clean["nan_reward"] == 0
    assert clean["nonfinite_actions"] == 0

    def poisoned(name, env, seed):
        def act(obs):
            actions = torch.zeros(env.num_envs, env.action_dim)
            actions[0, 0] = float("nan")
            return actions

        return act

    monkeypatch.setattr(soak, "make_policy", poisoned)
    row = soak.soak("poisoned", args)
    assert row["nonfinite_actions"] == 10  # world 0, every step
