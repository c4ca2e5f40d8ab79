"""Learner settings: defaults, validation, the flat view, overrides and the generated flags."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from monopick.rl.config import (
    GROUPS,
    ConfigError,
    DaggerConfig,
    ExpertStartsConfig,
    ModelConfig,
    PPOConfig,
    TrainConfig,
    UpdateConfig,
    add_config_arguments,
    config_from_args,
    field_help,
)
from monopick.rl.learner import Learner


def test_every_field_has_help() -> None:
    helps = field_help()
    missing = [name for name, text in helps.items() if not text]
    assert not missing, f"fields without docstring: {missing}"
    assert "discount" in helps["gamma"] and "DAgger" in helps["teacher_floor"]
    assert set(helps) == set(TrainConfig().to_flat())


def test_config_defaults_are_the_papers_rl_games_settings() -> None:
    c = TrainConfig()
    assert (c.ppo.gamma, c.ppo.gae_lambda, c.update.lr, c.ppo.kl_threshold, c.ppo.clip) == (
        0.99,
        0.95,
        5e-4,
        0.008,
        0.2,
    )
    assert (c.ppo.entropy_coef, c.ppo.value_coef, c.update.max_grad_norm) == (0.0, 4.0, 1.0)
    assert (c.update.horizon, c.update.mini_epochs) == (32, 5)
    assert c.ppo.clip_value and c.model.normalize_input and c.ppo.normalize_value and c.ppo.normalize_advantage
    assert (c.ppo.bounds_loss_coef, c.model.init_log_std, c.model.obs_mode, c.model.network) == (
        1e-4, 0.0, "pixels", "paper",
    )  # fmt: skip


def test_each_group_holds_its_own_concern() -> None:
    assert {f.name for f in dataclasses.fields(ModelConfig)} >= {"obs_mode", "network", "frame_stack"}
    assert {f.name for f in dataclasses.fields(UpdateConfig)} >= {"horizon", "mini_epochs", "lr"}
    assert {f.name for f in dataclasses.fields(PPOConfig)} >= {"gamma", "clip", "value_coef"}
    assert {f.name for f in dataclasses.fields(ExpertStartsConfig)} == {"expert_starts", "expert_start_steps"}
    assert all(f.name.startswith("teacher") for f in dataclasses.fields(DaggerConfig))
    assert set(GROUPS) == {f.name for f in dataclasses.fields(TrainConfig)} - {"seed"}


def test_the_flat_view_round_trips_and_names_unknown_fields() -> None:
    cfg = TrainConfig.from_flat({"lr": "1e-3", "clip_value": "false", "horizon": "16", "obs_mode": "state"})
    assert cfg.update.lr == 1e-3 and cfg.ppo.clip_value is False and cfg.update.horizon == 16
    assert cfg.model.obs_mode == "state"
    assert TrainConfig.from_flat(cfg.to_flat()) == cfg
    changed = cfg.replace(gamma=0.9, network="fast", seed=3)
    assert changed.ppo.gamma == 0.9 and changed.model.network == "fast" and changed.seed == 3
    assert changed.update.lr == 1e-3  # the rest is kept
    with pytest.raises(ConfigError, match="learning_rate"):
        TrainConfig.from_flat({"learning_rate": 1e-3})
    with pytest.raises(ConfigError, match="valid fields"):
        TrainConfig().replace(nope=1)


@pytest.mark.parametrize(
    "values, message",
    [
        ({"obs_mode": "depth"}, "obs_mode"),
        ({"horizon": "abc"}, "horizon"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.5}, "horizon"),
        ({"gamma": 1.5}, "gamma"),
        ({"lr": -1.0}, "lr"),
        ({"clip_value": "maybe"}, "clip_value"),
        ({"teacher_floor": 1.0}, "teacher_floor"),
        ({"expert_starts": 1.0}, "expert_starts"),
        ({"expert_start_steps": 0}, "expert_start_steps"),
        ({"expert_starts": 0.5, "teacher": "expert"}, "DAgger"),
        ({"asymmetric_critic": True, "obs_mode": "state"}, "asymmetric_critic"),
    ],
)
def test_invalid_settings_are_refused_naming_the_field(values, message) -> None:
    with pytest.raises(ConfigError, match=message):
        TrainConfig.from_flat(values)


def test_num_minibatches_must_divide_batch() -> None:
    cfg = TrainConfig.from_flat({"horizon": 32, "num_minibatches": 3, "obs_mode": "state"})
    with pytest.raises(ValueError, match=r"num_minibatches=3 .* 32\*5 = 160"):
        cfg.minibatch_size(5)
    from monopick.rl.ppo import PPO

    with pytest.raises(ValueError, match="num_minibatches=3"):
        PPO(Learner(cfg, state_dim=4), num_envs=5)
    assert cfg.replace(num_minibatches=4).minibatch_size(6) == 48


def test_flags_round_trip_with_help_choices_and_a_prefix(rng) -> None:
    cfg = TrainConfig.from_flat(
        dict(
            seed=int(rng.integers(1000)),
            obs_mode="state",
            network="fast",
            clip_value=False,
            lr=float(rng.uniform(1e-5, 1e-3)),
            gamma=float(rng.uniform(0.9, 0.999)),
            horizon=int(rng.integers(1, 64)),
            normalize_value=False,
            init_log_std=-0.7,
            teacher="expert",
        )
    )
    parser = add_config_arguments(argparse.ArgumentParser(), defaults=cfg)
    assert config_from_args(parser.parse_args([])) == cfg  # defaults come from the given config
    argv = []
    for name, value in cfg.to_flat().items():
        flag = name.replace("_", "-")
        argv += [f"--{flag}" if value else f"--no-{flag}"] if isinstance(value, bool) else [f"--{flag}", str(value)]
    assert config_from_args(add_config_arguments(argparse.ArgumentParser()).parse_args(argv)) == cfg
    args = parser.parse_args(["--lr", "0.001", "--no-normalize-input", "--obs-mode", "pixels"])
    got = config_from_args(args)
    assert got.update.lr == 0.001 and got.model.normalize_input is False and got.model.obs_mode == "pixels"
    text = parser.format_help()
    assert "lambda of generalised advantage estimation" in text and "--no-clip-value" in text
    with pytest.raises(SystemExit):
        parser.parse_args(["--obs-mode", "depth"])
    prefixed = add_config_arguments(argparse.ArgumentParser(), prefix="ppo-")
    got = config_from_args(prefixed.parse_args(["--ppo-lr", "0.002", "--ppo-teacher-floor", "0.25"]), prefix="ppo-")
    assert got.update.lr == 0.002 and got.dagger.teacher_floor == 0.25
