"""Reset sampling: ranges, separation and seeding over many resets."""

import numpy as np
import warp as wp

from monopick import EnvConfig
from monopick.kernels.episode import EpisodeCounters
from monopick.kernels.reset import reset_worlds
from monopick.sim.kernel_params import reset_params
from monopick.sim.scene import build_scene, default_joint_q


def poisoned_counters(n: int) -> EpisodeCounters:
    counters = EpisodeCounters()
    counters.steps = wp.full(n, 77, dtype=wp.int32, device="cpu")
    counters.return_sum = wp.full(n, np.nan, dtype=float, device="cpu")
    for name in ("grasped", "lifted_aligned", "stacked"):
        setattr(counters, name, wp.full(n, True, dtype=wp.bool, device="cpu"))
    counters.episode_count = wp.zeros(n, dtype=wp.int32, device="cpu")
    counters.physics_resets = wp.full(n, 5, dtype=wp.int32, device="cpu")
    counters.start_grasped = wp.full(n, True, dtype=wp.bool, device="cpu")
    counters.start_stacked = wp.full(n, True, dtype=wp.bool, device="cpu")
    counters.settled_steps = wp.full(n, 9, dtype=wp.int32, device="cpu")
    return counters


def run_resets(n, seed, rounds, cfg, index, done=None):
    params = reset_params(cfg)
    params.seed = seed
    done = wp.array(np.ones(n, bool) if done is None else done, dtype=wp.bool, device="cpu")
    counters = poisoned_counters(n)
    first = wp.full(n, True, dtype=wp.bool, device="cpu")
    q = wp.full(n * index.coords_per_world, np.nan, dtype=float, device="cpu")
    qd = wp.full(n * index.dofs_per_world, np.nan, dtype=float, device="cpu")
    target = wp.full(n * index.coords_per_world, np.nan, dtype=float, device="cpu")
    target_qd = wp.full(n * index.dofs_per_world, np.nan, dtype=float, device="cpu")
    default_q = wp.array(default_joint_q(cfg.scene), dtype=float, device="cpu")
    samples = []
    for _ in range(rounds):
        wp.launch(
            reset_worlds,
            dim=n,
            inputs=[done, default_q, wp.zeros((1, 6), dtype=float, device="cpu"), params, index.layout()],
            outputs=[counters, first, q, qd, target, target_qd],
            device="cpu",
        )
        samples.append(q.numpy().reshape(n, index.coords_per_world).copy())
    reset = done.numpy()
    assert (first.numpy() == reset).all()
    assert (counters.steps.numpy() == np.where(reset, 0, 77)).all()
    assert (np.isnan(counters.return_sum.numpy()) == ~reset).all()
    for name in ("grasped", "lifted_aligned", "stacked"):
        assert (getattr(counters, name).numpy() == ~reset).all(), name
    assert (counters.physics_resets.numpy() == 5).all()  # a life-long count: resets leave it
    assert (counters.start_grasped.numpy() == ~reset).all()  # no grasped starts in these configs
    assert (counters.start_stacked.numpy() == ~reset).all()
    assert (counters.settled_steps.numpy() == np.where(reset, 0, 9)).all()
    robot = list(index.arm_dofs + index.finger_dofs)
    q_now, target_now = (a.numpy().reshape(n, index.coords_per_world) for a in (q, target))
    np.testing.assert_array_equal(target_now[reset][:, robot], q_now[reset][:, robot])  # the drives hold the reset pose
    assert np.isnan(np.delete(target_now, robot, axis=1)).all()  # the cubes' coordinates are no drive targets
    return np.stack(samples), qd.numpy(), counters.episode_count.numpy()


def test_reset_ranges_and_separation_hold():
    cfg = EnvConfig(joint_noise=0.05)
    _, index = build_scene(1, cfg.scene, device="cpu")
    q, qd, count = run_resets(1024, seed=7, rounds=4, cfg=cfg, index=index)
    assert (count == 4).all()
    assert np.isfinite(q).all() and (qd == 0).all()
    tx, ty, _ = cfg.scene.table_center
    white = q[..., index.white_coord : index.white_coord + 7]
    purple = q[..., index.purple_coord : index.purple_coord + 7]
    for cube, size in ((white, cfg.scene.white_size), (purple, cfg.scene.purple_size)):
        assert np.abs(cube[..., 0] - tx).max() <= cfg.cube_xy_range + 1e-6
        assert np.abs(cube[..., 1] - ty).max() <= cfg.cube_xy_range + 1e-6
        np.testing.assert_allclose(cube[..., 2], size / 2, atol=1e-7)
        np.testing.assert_allclose(np.linalg.norm(cube[..., 3:7], axis=-1), 1.0, atol=1e-6)
        yaw = 2 * np.arctan2(cube[..., 5], cube[..., 6])
        assert np.abs(yaw).max() <= cfg.cube_yaw_range + 1e-6 and np.abs(yaw).max() > 0.9 * cfg.cube_yaw_range
        assert np.abs(cube[..., 0] - tx).max() > 0.95 * cfg.cube_xy_range  # the whole range is used
    separation = np.linalg.norm(white[..., :2] - purple[..., :2], axis=-1)
    assert separation.min() >= cfg.min_cube_separation - 1e-6
    arm_offset = q[..., 0:6] - np.asarray(cfg.scene.default_arm_q)
    assert np.abs(arm_offset).max() <= cfg.joint_noise + 1e-6 and np.abs(arm_offset).max() > 0.9 * cfg.joint_noise
    np.testing.assert_allclose(q[..., 6:8], cfg.scene.finger_open)
    # every round draws new cubes
    assert np.abs(np.diff(white[..., 0], axis=0)).min() > 0


def test_reset_is_seeded_and_only_touches_done_worlds():
    cfg = EnvConfig()
    _, index = build_scene(1, cfg.scene, device="cpu")
    a, _, _ = run_resets(64, seed=3, rounds=2, cfg=cfg, index=index)
    b, _, _ = run_resets(64, seed=3, rounds=2, cfg=cfg, index=index)
    c, _, _ = run_resets(64, seed=4, rounds=2, cfg=cfg, index=index)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    done = np.arange(64) % 3 == 0
    d, _, count = run_resets(64, seed=3, rounds=1, cfg=cfg, index=index, done=done)
    assert np.isnan(d[0, ~done]).all() and np.isfinite(d[0, done]).all()
    assert (count == done).all()
