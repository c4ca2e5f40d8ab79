"""The reward kernel equals a float64 numpy transcription of the paper's Algorithm 3."""

import numpy as np
import warp as wp

from monopick import EnvConfig
from monopick.kernel_params import reward_params
from monopick.kernels.layout import WorldLayout
from monopick.kernels.reward import RewardTerms, compute_reward

BODIES = 6  # a, b, c, d, e and one unused body per world, to check the world stride
A, B, C, D, E = range(5)


def algorithm3(p, cfg: EnvConfig):
    """Algorithm 3 in float64; ``p`` is (N, BODIES, 3)."""
    s_a, s_b, z_t = cfg.scene.white_size, cfg.scene.purple_size, cfg.scene.table_center[2]
    alpha, gamma = cfg.reward_alpha, cfg.reward_gamma
    dist = lambda u, v: np.sqrt(((u - v) ** 2).sum(-1))  # noqa: E731
    a, b, c, d, e = (p[:, i] for i in (A, B, C, D, E))
    r_dis = 1 - np.tanh(alpha * (dist(a, c) + dist(a, d) + 3 * dist(a, e)))
    lifted = np.clip((a[:, 2] - z_t - s_a / 2) / s_b, 0, cfg.lift_clip)
    ali = np.sqrt((a[:, 0] - b[:, 0]) ** 2 + (a[:, 1] - b[:, 1]) ** 2 + (a[:, 2] - b[:, 2] - (s_a + s_b) / 2) ** 2)
    r_ali = np.where(lifted > 0.5, 1 - np.tanh(gamma * ali), 0.0)
    r_dis = np.maximum(r_dis, r_ali)
    xy = np.sqrt((a[:, 0] - b[:, 0]) ** 2 + (a[:, 1] - b[:, 1]) ** 2)
    on_top = (xy < cfg.stack_xy_tol) & (np.abs(a[:, 2] - z_t - s_b - s_a / 2) < cfg.stack_z_tol)
    r_sta = np.where(on_top, np.clip(dist(a, e), 0, 1), 0.0)
    r_dis = np.maximum(r_dis, r_sta)
    w1, w2, w3, w4 = cfg.reward_weights
    return r_dis, lifted, r_ali, r_sta, w1 * r_dis + w2 * lifted + w3 * r_ali + w4 * r_sta


def random_points(rng, n, cfg):
    """Worlds spread over every branch: near the cube, lifted, over the purple cube, stacked."""
    s_a, s_b = cfg.scene.white_size, cfg.scene.purple_size
    p = rng.uniform(-0.3, 0.3, size=(n, BODIES, 3))
    kind = np.arange(n) % 4
    p[kind >= 1, A, 2] = rng.uniform(0.0, 0.2, size=(kind >= 1).sum())
    stacked = kind == 3
    p[stacked, A, :2] = p[stacked, B, :2] + rng.uniform(-0.025, 0.025, size=(stacked.sum(), 2))
    p[stacked, A, 2] = s_b + s_a / 2 + rng.uniform(-0.015, 0.015, size=stacked.sum())
    near = kind == 1
    p[near, E] = p[near, A] + rng.normal(0, 0.02, size=(near.sum(), 3))
    p[near, C] = p[near, A] + rng.normal(0, 0.03, size=(near.sum(), 3))
    return p


def test_reward_kernel_matches_float64_reference(rng):
    cfg = EnvConfig(lift_clip=0.7 + 0.3 * rng.random(), reward_alpha=5 + 10 * rng.random())
    n = 512
    p = random_points(rng, n, cfg)
    body_q = np.zeros((n, BODIES, 7), dtype=np.float32)
    body_q[..., :3] = p
    body_q[..., 6] = 1.0
    params = reward_params(cfg)
    layout = WorldLayout()
    layout.bodies_per_world = BODIES
    layout.white_body, layout.purple_body, layout.left_tip_body, layout.right_tip_body, layout.grip_body = A, B, C, D, E
    names = ("r_dis", "r_lif", "r_ali", "r_sta", "reward")
    layout.coords_per_world, layout.finger_left, layout.finger_right = 2, 0, 1
    terms = RewardTerms()
    for name in names:
        setattr(terms, name, wp.full(n, np.nan, dtype=float, device="cpu"))  # poison
    terms.grasping = wp.zeros(n, dtype=wp.bool, device="cpu")
    body_qd = wp.zeros(n * BODIES, dtype=wp.spatial_vector, device="cpu")
    fingers = wp.array(rng.uniform(0.0, 0.04, size=2 * n).astype(np.float32), dtype=float, device="cpu")
    wp.launch(
        compute_reward,
        dim=n,
        inputs=[wp.array(body_q.reshape(-1, 7), dtype=wp.transform, device="cpu"), body_qd, fingers, layout, params],
        outputs=[terms],
        device="cpu",
    )
    reference = algorithm3(p.astype(np.float32).astype(np.float64), cfg)
    for name, want in zip(names, reference, strict=True):
        got = getattr(terms, name).numpy()
        np.testing.assert_allclose(got, want, atol=2e-5 * max(1.0, np.abs(want).max()), err_msg=name)
    # every branch was exercised
    assert (reference[2] > 0).sum() > 10 and (reference[3] > 0).sum() > 10 and (reference[1] > 0).sum() > 100


def test_the_success_bonus_pays_what_hovering_could_still_earn_on_the_stacking_step_alone():
    """Same scenes and actions with and without the bonus: the rewards differ only on the step that stacks, by
    (w_dis + w_lif + w_ali) per step left before the time limit."""
    import torch

    from monopick import PickPlaceEnv
    from monopick.expert import ScriptedExpert

    settings = dict(num_envs=3, device="cpu", seed=4, image_size=8, episode_length=120)
    paper, bonus = (PickPlaceEnv(EnvConfig(**settings, success_bonus=b)) for b in (False, True))
    expert = ScriptedExpert(paper)
    obs, _ = paper.reset(), bonus.reset()
    stacked = torch.zeros(3, dtype=torch.bool)
    for _ in range(110):
        actions = expert(obs)
        obs, r_paper, done_paper, *_ = paper.step(actions.clone())
        _, r_bonus, done_bonus, *_, info = bonus.step(actions.clone())
        assert torch.equal(done_paper, done_bonus)
        w_dis, w_lif, w_ali, _ = paper.cfg.reward_weights
        left = (paper.cfg.episode_length - info["episode_steps"]).float()
        expected = r_paper + torch.where(done_bonus, (w_dis + w_lif + w_ali) * left, 0.0)
        torch.testing.assert_close(r_bonus, expected, rtol=1e-6, atol=1e-5)
        stacked |= done_bonus
    assert stacked.all()  # every world stacked once, so the bonus was paid and checked


def test_the_differentiable_reward_matches_the_kernel_and_central_differences_of_the_float64_reference(rng):
    """``monopick.diff.algorithm3_reward``: values as the float64 transcription, gradients with respect to all five
    points as its central differences (h = 1e-6 m, exact in float64), in every world whose branches (lifted,
    stack pose, clip, the two maxima) stay the same within h; a gradient 5 % off fails."""
    import torch

    from monopick.diff.reward import algorithm3_reward

    cfg = EnvConfig(lift_clip=0.7 + 0.3 * rng.random(), reward_alpha=0.5 + 10 * rng.random())
    n, h = 256, 1e-6
    p = random_points(rng, n, cfg)[:, :5].astype(np.float32).astype(np.float64)
    points = torch.tensor(p, requires_grad=True)
    reward, terms = algorithm3_reward(points, cfg)
    reward.sum().backward()
    want = algorithm3(p, cfg)
    np.testing.assert_allclose(reward.detach().numpy(), want[4], atol=2e-5 * max(1.0, np.abs(want[4]).max()))
    np.testing.assert_allclose(terms["r_ali"].detach().numpy(), want[2], atol=2e-5)

    def branches(q):
        gap = lambda i, j: np.linalg.norm(q[:, i] - q[:, j], axis=-1)  # noqa: E731
        r_dis_raw = 1 - np.tanh(cfg.reward_alpha * (gap(A, C) + gap(A, D) + 3 * gap(A, E)))
        r_dis, lifted, r_ali, r_sta, _ = algorithm3(q, cfg)
        raw_lift = (q[:, A, 2] - cfg.scene.table_center[2] - cfg.scene.white_size / 2) / cfg.scene.purple_size
        above = [lifted > 0.5, r_sta > 0, raw_lift > 0, raw_lift < cfg.lift_clip, r_ali > r_dis_raw]
        return np.stack([*above, r_sta > np.maximum(r_dis_raw, r_ali), gap(A, E) < 1])

    fd, smooth = np.zeros_like(p), np.ones(n, dtype=bool)
    base = branches(p)
    for i in range(5):
        for j in range(3):
            plus, minus = p.copy(), p.copy()
            plus[:, i, j] += h
            minus[:, i, j] -= h
            fd[:, i, j] = (algorithm3(plus, cfg)[4] - algorithm3(minus, cfg)[4]) / (2 * h)
            smooth &= (branches(plus) == base).all(0) & (branches(minus) == base).all(0)
    assert smooth.sum() > 0.9 * n
    grad = points.grad.numpy()
    scale = np.abs(fd[smooth]).max()
    np.testing.assert_allclose(grad[smooth], fd[smooth], atol=1e-4 * scale)
    assert np.abs(1.05 * grad[smooth] - fd[smooth]).max() > 1e-4 * scale  # the check can tell a wrong gradient
    assert np.abs(grad[smooth]).max() > 1.0 and (np.abs(grad[smooth][:, B]) > 0).any()  # r_ali's b-gradient exercised
