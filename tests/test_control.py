"""The control kernel equals float64 damped least squares on random Jacobians and actions."""

import numpy as np
import pytest
import warp as wp

from monopick import EnvConfig
from monopick.kernels.control import actions_to_targets
from monopick.sim.kernel_params import control_params
from monopick.sim.scene import build_scene


@pytest.mark.parametrize("gripper", ["binary", "position"])
def test_dls_targets_match_float64_reference(rng, gripper):
    cfg = EnvConfig(ik_damping=0.02 + 0.1 * rng.random(), gripper=gripper)
    _, index = build_scene(1, cfg.scene, device="cpu")
    n = 256
    step_limit = rng.uniform(0.01, 0.05, size=6)
    params = control_params(cfg, step_limit)
    jac = rng.normal(size=(n, 6, 6)) * rng.uniform(0.05, 1.0, size=(n, 1, 1))
    actions = rng.uniform(-1.3, 1.3, size=(n, 7))  # some outside [-1, 1]: the kernel clips
    bad = rng.random(n) < 0.1
    actions[bad, rng.integers(0, 6, size=bad.sum())] = np.nan  # an entry acts as 0, and the step is counted
    bad_grip = rng.random(n) < 0.05
    actions[bad_grip, 6] = np.nan  # the fingers close, and the step is counted
    bad |= bad_grip
    counts = wp.full(n, 3, dtype=wp.int32, device="cpu")
    joint_q = rng.normal(size=n * index.coords_per_world)
    target_q = wp.full(n * index.coords_per_world, np.nan, dtype=float, device="cpu")  # poison
    target_qd = wp.full(n * index.dofs_per_world, np.nan, dtype=float, device="cpu")
    wp.launch(
        actions_to_targets,
        dim=n,
        inputs=[
            wp.array(actions, dtype=float, device="cpu"),
            wp.array(jac, dtype=float, device="cpu"),
            wp.array(joint_q, dtype=float, device="cpu"),
            params,
            index.layout(),
        ],
        outputs=[counts, target_q, target_qd],
        device="cpu",
    )
    j64 = jac.astype(np.float32).astype(np.float64)
    twist = np.clip(np.nan_to_num(actions[:, :6]).astype(np.float32), -1, 1) * np.asarray(cfg.action_scale)
    lam2 = cfg.ik_damping**2
    dq = np.einsum(
        "nji,nj->ni", j64, np.linalg.solve(j64 @ j64.transpose(0, 2, 1) + lam2 * np.eye(6), twist[..., None])[..., 0]
    )
    dq = np.clip(dq, -step_limit, step_limit)
    q = joint_q.astype(np.float32).reshape(n, -1)
    got_q = target_q.numpy().reshape(n, -1)
    got_qd = target_qd.numpy().reshape(n, -1)
    got_dq = got_q[:, :6].astype(np.float64) - q[:, :6]
    # float32 Cholesky of J J^T + damping^2 I: each world's error is bounded by its condition number times
    # float32's epsilon (the condition number reaches ~1e4 here, so one fixed tolerance would be too loose or flaky)
    assert np.linalg.norm(got_dq - dq) / np.linalg.norm(dq) < 1e-3
    condition = np.linalg.cond(j64 @ j64.transpose(0, 2, 1) + lam2 * np.eye(6))
    world_error = np.linalg.norm(got_dq - dq, axis=1)
    bound = 1e-6 + 20 * np.finfo(np.float32).eps * condition * np.linalg.norm(dq, axis=1)
    assert (world_error <= bound).all(), (world_error / bound).max()
    np.testing.assert_allclose(got_qd[:, :6] * cfg.policy_dt, got_dq, atol=1e-5)
    grip = actions[:, 6].astype(np.float32).astype(np.float64)
    if gripper == "binary":
        opening = np.where(grip >= 0, cfg.scene.finger_open, 0.0)
    else:
        opening = np.nan_to_num(cfg.scene.finger_open * (np.clip(grip, -1, 1) + 1) / 2)
        assert ((opening > 1e-4) & (opening < cfg.scene.finger_open - 1e-4)).any()  # partial openings seen
    np.testing.assert_allclose(got_q[:, 6], opening, atol=1e-7)
    np.testing.assert_allclose(got_q[:, 7], opening, atol=1e-7)
    assert (np.abs(dq) >= step_limit - 1e-9).any() and (np.abs(dq) < step_limit).any()  # both regimes seen
    np.testing.assert_array_equal(counts.numpy(), np.where(bad, 4, 3))
    # other coordinates are not written
    assert np.isnan(got_q[:, 8:]).all() and np.isnan(got_qd[:, 6:]).all()
