"""Other trainers drive the real env through our adapters: Gymnasium's vector API, rl_games, rsl_rl and skrl.

Each library's own code runs a few iterations (its PPO where it has one); every reset and step it makes is
recorded at the adapter, with the rewards and dones it was given. A direct :class:`PickPlaceEnv` loop fed the same
calls must see the same rewards and dones, so the adapters change nothing on the way.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv

CFG = dict(num_envs=4, device="cpu", seed=7, image_size=8, episode_length=20)


class Recorded:
    """Wraps ``adapter.reset`` / ``adapter.step`` to log what the library asked for and was given."""

    def __init__(self, adapter, rewards_of, dones_of) -> None:
        self.calls: list[tuple[str, torch.Tensor | None, torch.Tensor | None, torch.Tensor | None]] = []
        reset, step = getattr(adapter, "reset", None), adapter.step  # rsl_rl's VecEnv has no reset

        def recorded_reset(*args, **kwargs):
            self.calls.append(("reset", None, None, None))
            return reset(*args, **kwargs)

        def recorded_step(actions):
            out = step(actions)
            actions = torch.as_tensor(np.asarray(actions) if not torch.is_tensor(actions) else actions)
            self.calls.append(("step", actions.clone(), rewards_of(out).clone(), dones_of(out).clone()))
            return out

        adapter.step = recorded_step
        if reset is not None:
            adapter.reset = recorded_reset

    def replay_matches(self, **overrides) -> int:
        """Feed the calls to a fresh env; assert its rewards and dones equal the recorded ones; returns the steps."""
        env = PickPlaceEnv(EnvConfig(**dict(CFG, **overrides)))
        steps = 0
        for kind, actions, reward, done in self.calls:
            if kind == "reset":
                env.reset()
                continue
            _, r, terminated, truncated, _ = env.step(actions.to(torch.float32))
            torch.testing.assert_close(reward.reshape(-1), r, rtol=0, atol=0)
            assert torch.equal(done.reshape(-1).bool(), terminated | truncated)
            steps += 1
        assert steps > 0 and self.calls[0][0] == "reset"
        return steps


def test_gymnasium_vector_env_shares_the_env_buffers_and_passes_the_single_env_checker():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env
    from gymnasium.vector import AutoresetMode

    import monopick.integrations.gym  # noqa: F401  (registers the ids)

    envs = gym.make_vec("monopick/PickStack-v0", num_envs=4, **{k: v for k, v in CFG.items() if k != "num_envs"})
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    record = Recorded(envs.unwrapped, lambda out: out[1], lambda out: out[2] | out[3])
    obs, _ = envs.reset()
    assert envs.observation_space.contains({k: v.numpy() for k, v in obs.items()})
    for key in ("rgb", "cpe", "state"):
        assert obs[key].data_ptr() == envs.unwrapped.env.obs[key].data_ptr()  # the env's own buffer, no copy
    generator = np.random.default_rng(0)
    for _ in range(30):  # past the 20-step time limit: every world resets inside a step
        obs, reward, terminated, truncated, info = envs.step(generator.uniform(-1, 1, (4, 7)).astype(np.float32))
    assert info["_final_info"].dtype == torch.bool and "final_state" in info
    assert record.replay_matches() == 30
    check_env(gym.make("monopick/PickStack-Pixels-v0", image_size=16, device="cpu").unwrapped)


def test_gymnasium_same_step_autoreset_gives_what_gymnasiums_own_vector_env_gives():
    """Against ``SyncVectorEnv`` over the single env under ``SAME_STEP``: the same info layout (``final_obs`` as
    per-world observations with its mask, ``final_info`` with a mask per key), the final observation being the
    finished episode's last one (not the next episode's first), and ``max_episode_steps`` as the time limit."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    import monopick.integrations.gym  # noqa: F401

    settings = dict(device="cpu", renderer="none", max_episode_steps=3)
    ours = gym.make_vec("monopick/PickStack-State-v0", num_envs=2, numpy=True, seed=0, **settings).unwrapped
    theirs = SyncVectorEnv([lambda: gym.make("monopick/PickStack-State-v0", **settings)] * 2,
                           autoreset_mode=AutoresetMode.SAME_STEP)  # fmt: skip
    actions = np.zeros((2, 7), dtype=np.float32)
    for envs in (ours, theirs):
        envs.reset(seed=0)
        for _ in range(3):
            obs, _, terminated, truncated, info = envs.step(actions)
        assert (terminated | truncated).all() and truncated.all()  # the time limit is max_episode_steps
        assert info["_final_obs"].all() and info["_final_info"].all()
        finals = info["final_obs"]
        assert finals.dtype == object and set(finals[0]) == {"state"} and finals[0]["state"].shape == (24,)
        assert not np.allclose(finals[0]["state"], obs["state"][0])  # the last observation, not the reset one
        final_info = info["final_info"]
        assert all(final_info[f"_{k}"].all() for k in final_info if not k.startswith("_")), sorted(final_info)
        if envs is ours:
            np.testing.assert_array_equal(finals[1]["state"], info["final_state"][1])
            our_final_info = set(final_info)
        else:
            assert set(final_info) <= our_final_info  # every key Gymnasium's env gives, with its mask
    with pytest.raises(ValueError, match="two time limits"):
        gym.make_vec("monopick/PickStack-State-v0", num_envs=2, device="cpu", max_episode_steps=3, episode_length=9)
    at20 = gym.make_vec("monopick/PickStack-State-v0", num_envs=2, device="cpu", policy_rate=20.0, max_episode_steps=7)
    assert at20.unwrapped.env.cfg.episode_length == 7


def test_gymnasium_seed_lists_are_one_seed_or_refused():
    import gymnasium as gym

    import monopick.integrations.gym  # noqa: F401

    envs = gym.make_vec("monopick/PickStack-State-v0", num_envs=3, device="cpu").unwrapped
    one = envs.reset(seed=5)[0]["state"].clone()
    listed = envs.reset(seed=[5, 6, 7])[0]["state"]
    torch.testing.assert_close(listed, one)
    with pytest.raises(ValueError, match="seed, seed \\+ 1"):
        envs.reset(seed=[5, 9, 2])
    with pytest.raises(ValueError, match="one seed per world"):
        envs.reset(seed=[5, 6])


def test_gymnasium_refuses_bad_specs_with_clear_errors():
    import gymnasium as gym

    import monopick.integrations.gym  # noqa: F401

    with pytest.raises(gym.error.Error, match="`v9`.*doesn.t exist"):
        gym.make_vec("monopick/PickStack-v9", num_envs=2)
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec("monopick/PickStack-v0", num_envs=0, device="cpu")
    with pytest.raises(TypeError, match="unknown monopick env setting.*imagesize"):
        gym.make_vec("monopick/PickStack-v0", num_envs=2, imagesize=8)
    with pytest.raises(ValueError, match="observation keys"):
        monopick.integrations.gym.PickStackVectorEnv(2, keys=("rgb", "depth"), device="cpu")
    with pytest.raises(ValueError, match="renderer='none' renders no image"):
        gym.make_vec("monopick/PickStack-Pixels-v0", num_envs=2, device="cpu", renderer="none")


def test_the_state_variant_builds_no_camera():
    import gymnasium as gym

    import monopick.integrations.gym  # noqa: F401

    envs = gym.make_vec("monopick/PickStack-State-v0", num_envs=2, device="cpu")
    obs, _ = envs.reset(seed=3)
    assert envs.unwrapped.env.camera is None and set(obs) == {"state"} and "rgb" not in envs.unwrapped.env.obs


def test_rl_games_ppo_drives_the_env_and_logs_our_columns(tmp_path):
    from rl_games.torch_runner import Runner

    from monopick.integrations import rl_games_vecenv as rlg

    rlg.register()
    made = []
    original = rlg.RlGamesVecEnv.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        made.append((self, Recorded(self, lambda out: out[1], lambda out: out[2])))

    rlg.RlGamesVecEnv.__init__ = init
    try:
        env_config = {k: v for k, v in CFG.items() if k not in ("num_envs", "device", "seed")}
        params = rlg.paper_params(4, "cpu", tmp_path / "run", seed=CFG["seed"], max_epochs=2, env_config=env_config)
        runner = Runner(algo_observer=rlg.MonopickObserver(tmp_path / "run"))
        runner.load({"params": params})
        runner.run({"train": True, "play": False, "checkpoint": None, "sigma": None})
    finally:
        rlg.RlGamesVecEnv.__init__ = original
    ((adapter, record),) = made
    assert record.replay_matches() == 2 * 32
    state = adapter.env.obs["state"]
    assert adapter.step(torch.zeros(4, 7))[0].data_ptr() == state.data_ptr()  # rl_games reads the env's buffer
    lines = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("iteration,env_steps") and lines[2].startswith("2,256,")


def test_rsl_rl_ppo_drives_the_env_with_actor_and_critic_groups(tmp_path):
    from rsl_rl.runners import OnPolicyRunner

    from monopick.integrations.rsl_rl_vecenv import RslRlVecEnv, train_config

    env = RslRlVecEnv(EnvConfig(**CFG), pixels=True)
    record = Recorded(env, lambda out: out[1], lambda out: out[2])
    record.calls.append(("reset", None, None, None))  # the adapter reset the env when it was made
    cfg = train_config("pixels", horizon=8)
    cfg["actor"]["cnn_cfg"]["output_channels"] = [4, 8]  # 8 x 8 images: two pooled convs
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    runner.learn(num_learning_iterations=2)
    assert record.replay_matches() == 2 * 8
    obs = env.get_observations()
    assert obs["state"].data_ptr() != env.env.obs["state"].data_ptr()  # the one documented copy
    assert torch.equal(obs["state"], env.env.obs["state"]) and obs["rgb"].dtype == torch.float32
    torch.testing.assert_close(obs["rgb"], env.env.obs["rgb"].float() / 255)


def test_skrl_ppo_drives_the_env(tmp_path):
    from skrl.trainers.torch import SequentialTrainer

    from monopick.integrations.skrl_wrapper import SkrlWrapper, paper_agent

    env = SkrlWrapper(PickPlaceEnv(EnvConfig(**CFG)))
    record = Recorded(env, lambda out: out[1], lambda out: out[2] | out[3])
    agent = paper_agent(env, str(tmp_path), horizon=8)
    SequentialTrainer(
        env=env,
        agents=agent,
        cfg={"timesteps": 24, "headless": True, "disable_progressbar": True, "close_environment_at_exit": False},
    ).train()
    assert record.replay_matches() == 24
    assert torch.equal(env.state(), env._env.obs["state"])


def test_rsl_rl_and_skrl_log_the_share_of_ended_episodes_not_a_per_step_rate():
    """Episodes end every third step; two of four worlds grasp in the first ones: the logged grasp rate is 1/2
    (a per-step rate averaged over the steps would give 1/6)."""
    from monopick.integrations.rsl_rl_vecenv import RslRlVecEnv
    from monopick.integrations.skrl_wrapper import SkrlWrapper

    cfg = EnvConfig(num_envs=4, device="cpu", renderer="none", episode_length=3, seed=0)
    rsl = RslRlVecEnv(cfg)
    skrl = SkrlWrapper(PickPlaceEnv(cfg), log_every=3)
    skrl.reset()
    logged, emitted = [], []
    for step in range(6):
        for env in (rsl.env, skrl._env):
            if step == 1:
                env.buffers.counters["grasped"][:2] = True  # as if worlds 0 and 1 had held the cube
        _, _, dones, extras = rsl.step(torch.zeros(4, 7))
        logged.append(extras["log"]["Episode/grasped_rate"])
        infos = skrl.step(torch.zeros(4, 7))[-1]
        emitted.append(infos.get("episode", {}).get("grasped_rate"))
    assert [len(x) for x in logged] == [0, 0, 4, 0, 0, 4]  # one entry per ended episode
    assert torch.cat(logged[:3]).mean().item() == 0.5  # what rsl_rl's logger computes over an iteration
    assert emitted[0] is None and emitted[1] is None and emitted[2].item() == 0.5 and emitted[5].item() == 0.0


def test_the_adapters_read_their_ppo_settings_from_train_config(monkeypatch, rng, tmp_path):
    """rl_games, rsl_rl and skrl take the PPO settings of :class:`TrainConfig`'s defaults, the one place they are
    written: changed there (to fresh random values), every adapter's configuration follows."""
    from monopick.integrations import rl_games_vecenv, rsl_rl_vecenv, skrl_wrapper
    from monopick.rl.config import TrainConfig

    uniform = lambda low, high: float(rng.uniform(low, high))  # noqa: E731
    changed = TrainConfig().replace(
        gamma=uniform(0.9, 0.999), gae_lambda=uniform(0.8, 0.99), lr=uniform(1e-4, 1e-3),
        kl_threshold=uniform(0.005, 0.02), clip=uniform(0.1, 0.3), value_coef=uniform(1, 5),
        entropy_coef=uniform(0, 0.01), max_grad_norm=uniform(0.5, 2), mini_epochs=int(rng.integers(2, 9)),
        num_minibatches=2, bounds_loss_coef=uniform(0, 1e-3), init_log_std=uniform(-1, 0),
    )  # fmt: skip
    u, p = changed.update, changed.ppo
    for module in (rl_games_vecenv, rsl_rl_vecenv, skrl_wrapper):
        monkeypatch.setattr(module, "TrainConfig", lambda: changed)
    rlg = rl_games_vecenv.paper_params(4, "cpu", tmp_path / "rlg", horizon=8)
    rlg_cfg = rlg["config"]
    assert (rlg_cfg["gamma"], rlg_cfg["tau"], rlg_cfg["learning_rate"], rlg_cfg["kl_threshold"]) == (
        p.gamma, p.gae_lambda, u.lr, p.kl_threshold,
    )  # fmt: skip
    assert (rlg_cfg["e_clip"], rlg_cfg["critic_coef"], rlg_cfg["entropy_coef"], rlg_cfg["grad_norm"]) == (
        p.clip, p.value_coef, p.entropy_coef, u.max_grad_norm,
    )  # fmt: skip
    assert (rlg_cfg["mini_epochs"], rlg_cfg["minibatch_size"], rlg_cfg["bounds_loss_coef"]) == (
        u.mini_epochs, 8 * 4 // 2, p.bounds_loss_coef,
    )  # fmt: skip
    assert rlg["network"]["space"]["continuous"]["sigma_init"]["val"] == changed.model.init_log_std
    rsl = rsl_rl_vecenv.train_config("state", horizon=8)
    algo = rsl["algorithm"]
    assert (algo["gamma"], algo["lam"], algo["learning_rate"], algo["desired_kl"], algo["clip_param"]) == (
        p.gamma, p.gae_lambda, u.lr, p.kl_threshold, p.clip,
    )  # fmt: skip
    assert (algo["value_loss_coef"], algo["entropy_coef"], algo["max_grad_norm"], algo["num_learning_epochs"]) == (
        0.5 * p.value_coef, p.entropy_coef, u.max_grad_norm, u.mini_epochs,
    )  # fmt: skip
    assert algo["num_mini_batches"] == 2
    assert rsl["actor"]["distribution_cfg"]["init_std"] == pytest.approx(np.exp(changed.model.init_log_std))
    env = skrl_wrapper.SkrlWrapper(PickPlaceEnv(EnvConfig(**dict(CFG, renderer="none"))))
    agent = skrl_wrapper.paper_agent(env, str(tmp_path), horizon=8)
    c = agent.cfg
    kl_threshold = c.learning_rate_scheduler_kwargs[0]["kl_threshold"]  # skrl: one lr and scheduler per optimiser
    assert (c.discount_factor, c.gae_lambda, c.learning_rate[0], kl_threshold) == (
        p.gamma, p.gae_lambda, u.lr, p.kl_threshold,
    )  # fmt: skip
    assert (c.ratio_clip, c.value_clip, c.value_loss_scale, c.entropy_loss_scale, c.grad_norm_clip) == (
        p.clip, p.clip, 0.5 * p.value_coef, p.entropy_coef, u.max_grad_norm,
    )  # fmt: skip
    assert (c.learning_epochs, c.mini_batches) == (u.mini_epochs, 2)
    assert torch.equal(agent.models["policy"].log_std_parameter, torch.full((7,), changed.model.init_log_std))
