"""The reward kernel equals a float64 numpy transcription of the paper's Algorithm 3; with the success bonus, stacking
sooner returns more than stacking later or never."""

import numpy as np
import warp as wp

from monopick import EnvConfig
from monopick.kernels.layout import WorldLayout
from monopick.kernels.reward import RewardTerms, compute_reward
from monopick.sim.kernel_params import reward_params, step_reward_bound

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


def test_no_step_pays_more_than_the_bound_of_the_success_bonus_and_the_stack_pose_pays_it(rng):
    """``step_reward_bound`` against the float64 Algorithm 3: above every random world's reward, and reached at the
    exact stack pose with the hand a metre off (r_sta is paid there whether or not the episode counts a stack)."""
    cfg = EnvConfig(lift_clip=0.7 + 0.3 * rng.random(), reward_alpha=0.5 + 10 * rng.random())
    bound = step_reward_bound(cfg)
    assert algorithm3(random_points(rng, 4096, cfg), cfg)[4].max() < bound
    s_a, s_b, z_t = cfg.scene.white_size, cfg.scene.purple_size, cfg.scene.table_center[2]
    p = rng.uniform(-0.3, 0.3, size=(1, BODIES, 3))
    p[0, B, 2] = z_t + s_b / 2
    p[0, A] = p[0, B] + (0.0, 0.0, (s_a + s_b) / 2)
    p[0, E] = p[0, A] + (0.0, 0.0, 1.0)
    np.testing.assert_allclose(algorithm3(p, cfg)[4], bound, rtol=1e-12)


FAMILY = ("expert", "hover closed", "hover backed off", "release after 5", "release after 20", "drop from above")
"""The scripted policies of the success-bonus test: the expert, two that never stack (at the stack pose they keep
the gripper closed on the cube, or back the hand off only 80 % of ``release_distance``), two that wait there with
the gripper closed for d steps before the expert lets go, and one that lets go of the cube 2 cm above where
``release_distance`` is, so it falls through the stack band."""


def family_actions(obs, experts, since_placed, dropped, env):
    """Actions (N, 7) of :data:`FAMILY`, world ``i`` acting as ``FAMILY[i // (N / len(FAMILY))]``;
    ``since_placed`` (N,) counts the steps since the white cube was first put on the purple one (-1 before) and
    ``dropped`` (N,) marks the drop policy's worlds that have let go; both are updated."""
    import torch

    from monopick.kernels.observe import STATE_SLICES as S

    expert, dropper = experts
    state, n = obs["state"], obs["state"].shape[0]
    policy = torch.arange(n) // (n // len(FAMILY))
    white, purple, grip = state[:, S["white_pos"]], state[:, S["purple_pos"]], state[:, S["grip_pos"]]
    rest = purple.clone()
    rest[:, 2] += expert.stack_height
    xy_tol, z_tol = expert.cfg.stack_tolerance
    placed = ((white - rest)[:, :2].norm(dim=1) < xy_tol) & ((white - rest)[:, 2].abs() < z_tol)
    since_placed.copy_(torch.where(obs["first"], -1, since_placed))
    since_placed.copy_(torch.where((since_placed >= 0) | placed, since_placed + 1, since_placed))
    dropped &= ~obs["first"]
    opened = state[:, S["fingers"]].sum(1) > 1.75 * expert.white_size
    actions = expert(obs)
    still_closed = torch.zeros(n, 7)
    still_closed[:, 6] = -1.0
    waits = torch.tensor([0, 2**30, 0, 5, 20, 0])[policy]  # steps closed at the stack pose: hover closed for ever
    actions = torch.where(((since_placed >= 0) & (since_placed < waits)).unsqueeze(1), still_closed, actions)
    # hover backed off: once the fingers are open, the grip site goes to 0.8 release_distance above the cube
    hover = white.clone()
    hover[:, 2] += 0.8 * env.cfg.release_distance
    back_off = torch.zeros(n, 7)
    back_off[:, :3] = 0.3 * (hover - grip) / env.action_scale[:3]
    back_off[:, 6] = 1.0
    actions = torch.where(((policy == 2) & (since_placed >= 0) & opened).unsqueeze(1), back_off, actions)
    # drop: the dropper (place_gap above release_distance) carries the cube over the purple one; let go there, hold
    # the hand still with the fingers open while the cube falls, and leave the rest to the expert once it lies
    to_drop = rest[:, 2] + dropper.cfg.place_gap - white[:, 2]
    over = ((white - rest)[:, :2].norm(dim=1) < dropper.cfg.align_tolerance) & (to_drop.abs() < 0.004)
    holding = state[:, S["grasping"]].squeeze(1) > 0.5
    dropped |= (policy == 5) & over & holding
    drop_actions = torch.where(dropped.unsqueeze(1), -still_closed, dropper(obs))
    drop_actions = torch.where((dropped & placed).unsqueeze(1), actions, drop_actions)
    return torch.where((policy == 5).unsqueeze(1), drop_actions, actions)


def test_with_the_success_bonus_stacking_sooner_returns_more_than_stacking_later_or_never(rng):
    """On the real env, each of a few random scenes played by every policy of :data:`FAMILY`: every policy that
    stacks returns more than every one that does not, and an earlier stack more than a later one, undiscounted and
    at gamma 0.99 (the bonus claims any gamma in (0, 1])."""
    import torch

    from monopick import PickPlaceEnv
    from monopick.training.expert import ExpertConfig, ScriptedExpert

    scenes, length = 3, 120
    cfg = EnvConfig(num_envs=scenes * len(FAMILY), device="cpu", seed=int(rng.integers(10**6)), renderer="none",
                    episode_length=length, success_bonus=True, success_settle_steps=3)  # fmt: skip
    env = PickPlaceEnv(cfg)
    obs = env.reset()
    env.joint_q.copy_(env.joint_q[:scenes].repeat(len(FAMILY), 1))  # world p * scenes + w plays scene w
    env.joint_qd.zero_()
    obs = env.forward()
    experts = ScriptedExpert(env), ScriptedExpert(env, ExpertConfig(place_gap=cfg.release_distance + 0.02))
    n = cfg.num_envs
    since_placed, dropped = torch.full((n,), -1), torch.zeros(n, dtype=torch.bool)
    gammas = torch.tensor([1.0, 0.99])
    returns, playing, stacked_at = torch.zeros(n, 2), torch.ones(n, dtype=torch.bool), torch.zeros(n, dtype=torch.int)
    for _ in range(length):
        obs, reward, terminated, truncated, info = env.step(family_actions(obs, experts, since_placed, dropped, env))
        steps = info["episode_steps"]
        returns += torch.where(playing, reward, 0.0).unsqueeze(1) * gammas ** (steps - 1).unsqueeze(1)
        stacked_at = torch.where(playing & terminated, steps, stacked_at)
        playing &= ~(terminated | truncated)
    assert not playing.any()
    stacked_at, returns = stacked_at.view(len(FAMILY), scenes), returns.view(len(FAMILY), scenes, 2)
    assert (stacked_at[1:3] == 0).all()  # the hovering policies never stack ...
    checked = 0
    for w in range(scenes):
        if stacked_at[0, w] == 0:
            continue  # the expert missed this scene
        stacks = stacked_at[:, w] > 0
        assert (stacked_at[3:5, w] > stacked_at[0, w]).all()  # ... and the waiting ones stack later
        for g in range(2):
            got = returns[:, w, g]
            assert got[stacks].min() > got[~stacks].max(), (w, g, stacked_at[:, w], got)
            for p in range(len(FAMILY)):
                later = stacks & (stacked_at[:, w] > stacked_at[p, w])
                assert not stacks[p] or (got[later] < got[p]).all(), (w, g, p, stacked_at[:, w], got)
        checked += 1
    assert checked >= 2


def test_the_success_bonus_is_refused_without_a_settled_stack_or_on_another_reward():
    import pytest

    EnvConfig(success_bonus=True, success_settle_steps=1).validate()
    with pytest.raises(ValueError, match="success_bonus needs a settled stack, success_settle_steps >= 1"):
        EnvConfig(success_bonus=True).validate()
    for other in (dict(reward="staged"), dict(reward_weights=(0.1, 1.5, -2.0, 26.0))):
        with pytest.raises(ValueError, match="success_bonus bounds Algorithm 3"):
            EnvConfig(success_bonus=True, success_settle_steps=3, **other).validate()
    EnvConfig(reward="staged", reward_weights=(0.1, 1.5, -2.0, 26.0)).validate()  # fine without the bonus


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
