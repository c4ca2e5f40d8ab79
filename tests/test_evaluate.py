"""Evaluation: exactly E episodes, each counted once, counts equal to the flags logged per episode."""

import json

import numpy as np
import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.evaluate import FAILURE_CAUSES, classify_failures, run_episodes
from monopick.kernels.observe import STATE_SLICES
from monopick.training.expert import ScriptedExpert


def make_env(n: int, **overrides) -> PickPlaceEnv:
    return PickPlaceEnv(EnvConfig(num_envs=n, device="cpu", seed=3, image_size=8, renderer="newton", **overrides))


class Log:
    """Records every ended episode the way a user would see it in ``info``."""

    def __init__(self):
        self.ended = []

    def __call__(self, obs, episode_of_env, ended, info):
        for env in ended.nonzero().flatten().tolist():
            self.ended.append((int(episode_of_env[env]), env, bool(info["stacked"][env]), bool(info["grasped"][env])))


def test_exactly_the_requested_episodes_each_once():
    env = make_env(3, episode_length=4)
    log = Log()
    records = run_episodes(env, lambda obs: torch.zeros(3, 7), 7, on_step=log, progress=False)
    counted = [e for e in log.ended if e[0] >= 0]
    assert sorted(e[0] for e in counted) == list(range(7))  # each episode number once
    assert [e[1] for e in sorted(counted)] == [0, 1, 2, 0, 1, 2, 0]  # handed out in env order as envs free up
    assert (records.seen == 1).all() and (records.steps == 4).all()
    assert records.env_index.tolist() == [0, 1, 2, 0, 1, 2, 0]
    assert len(log.ended) == 9  # envs 1 and 2 ran a third, uncounted episode while env 0 finished episode 6
    assert (records.cause == FAILURE_CAUSES.index("never_grasped")).all()


def test_expert_counts_match_its_logged_flags():
    env = make_env(4)
    log = Log()
    records = run_episodes(env, ScriptedExpert(env), 6, on_step=log, progress=False)
    logged = {e[0]: e for e in log.ended if e[0] >= 0}
    assert sorted(logged) == list(range(6))
    row = records.row("expert")
    assert row["stack"] == sum(e[2] for e in logged.values()) and row["grasp"] == sum(e[3] for e in logged.values())
    assert row["stack"] >= 5 and row["episodes"] == 6
    assert sum(row["failures"].values()) == 6 - row["stack"]
    assert row["mean_steps"] is not None and 30 < row["mean_steps"] < 300


def test_held_is_reported_per_step_and_decides_dropped_against_timed_out(rng):
    """``info["held"]`` is the held test of the module doc of :mod:`monopick.kernels.episode`, against a float64
    reference on the final state under the expert (cube on the table, in hand, let go), and it alone tells a dropped
    cube from one still held when time ran out."""
    env = PickPlaceEnv(EnvConfig(num_envs=6, device="cpu", seed=int(rng.integers(1000)), renderer="none"))
    spec, cfg = env.cfg.scene, env.cfg
    obs, expert = env.reset(), ScriptedExpert(env)
    compared = held_steps = 0
    for _ in range(150):
        obs, _, _, _, info = env.step(expert(obs))
        state = info["final_state"].double()
        distance = (state[:, STATE_SLICES["white_pos"]] - state[:, STATE_SLICES["grip_pos"]]).norm(dim=1)
        lift = state[:, 2] - 0.5 * spec.white_size - spec.table_center[2]
        clear = ((distance - cfg.hold_distance).abs() > 1e-5) & ((lift - cfg.lift_min).abs() > 1e-5)  # no ties
        reference = (distance < cfg.hold_distance) & (lift > cfg.lift_min)
        assert torch.equal(info["held"][clear], reference[clear])
        compared, held_steps = compared + int(clear.sum()), held_steps + int(info["held"].sum())
    assert compared > 0.99 * 150 * 6 and 100 < held_steps < 0.9 * compared  # both outcomes were met
    ended = {"final_state": info["final_state"].clone(), "held": torch.arange(6) % 2 == 0}
    ended["final_state"][:, STATE_SLICES["purple_pos"]] = torch.tensor(spec.table_center) + 0.03  # on the table
    ended.update(grasped=torch.ones(6, dtype=torch.bool), lifted_aligned=torch.zeros(6, dtype=torch.bool))
    ended["stacked"] = torch.zeros(6, dtype=torch.bool)
    causes = [FAILURE_CAUSES[i] for i in classify_failures(ended, env).tolist()]
    assert causes == ["timed_out", "dropped"] * 3


@pytest.mark.parametrize("episodes", [0, -1, 2.5, True])
def test_bad_episode_counts_raise(episodes):
    with pytest.raises(ValueError, match="episodes"):
        run_episodes(make_env(1), lambda obs: torch.zeros(1, 7), episodes, progress=False)


def test_eval_cli_is_deterministic_and_writes_the_table(tmp_path, capsys):
    from monopick.cli import main

    tables = []
    for run in range(2):
        out = tmp_path / f"run{run}"
        args = ["eval", "--policy", "expert", "--policy", "random", "--episodes", "3", "--num-envs", "3"]
        assert (
            main(args + ["--device", "cpu", "--renderer", "newton", "--image-size", "8", "--out", str(out), "--quiet"])
            == 0
        )
        tables.append((out / "table.json").read_text())
        assert "| expert | " in (out / "table.md").read_text()
        assert "paper: pixels + CPE (reported)" in (out / "table.md").read_text()
    assert tables[0] == tables[1]
    assert main(["eval", "--policy", str(tmp_path / "missing.pt"), "--device", "cpu"]) == 2
    assert "neither one of" in capsys.readouterr().err


def test_failures_are_saved_as_gifs_with_both_views(tmp_path):
    from PIL import Image

    from monopick.evaluate import FailureRecorder

    env = make_env(3, episode_length=6)
    recorder = FailureRecorder(env, tmp_path, per_cause=2, fps=60)
    generator = torch.Generator().manual_seed(0)
    policy = recorder.wrap(lambda obs: torch.rand(3, 7, generator=generator) * 2 - 1)
    run_episodes(env, policy, 5, on_step=recorder.on_step, progress=False)
    gifs = sorted(tmp_path.glob("never_grasped_episode*.gif"))
    assert [p.name for p in gifs] == ["never_grasped_episode0000.gif", "never_grasped_episode0001.gif"]
    with Image.open(gifs[0]) as gif:
        assert gif.size[0] == 2 * gif.size[1]  # eye-in-hand beside the third-person view
        assert 1 <= gif.n_frames <= 6
        first = np.asarray(gif.convert("RGB"))
    half = first.shape[1] // 2
    assert not np.array_equal(first[:, :half], first[:, half:])


def test_perturb_strength_scales_what_each_perturbed_row_sees(tmp_path, capsys, rng, monkeypatch):
    """Each env's first images: at --perturb-strength 0 the plain scene's, at 1 (the default) not; rows labelled
    and the strength saved; bad strengths refused by name."""
    import monopick.cli as cli

    envs = []

    class Recording(PickPlaceEnv):  # keeps the images of its latest reset (run_episodes' one)
        def reset(self, *args, **kwargs):
            obs = super().reset(*args, **kwargs)
            self.reset_images = obs["rgb"].clone()
            if self not in envs:
                envs.append(self)
            return obs

    monkeypatch.setattr(cli, "PickPlaceEnv", Recording)
    looks = [str(name) for name in rng.choice(["tint", "zoom", "mount", "noise", "dim", "bright"], 2, replace=False)]
    args = ["eval", "--policy", "expert", "--episodes", "2", "--num-envs", "2", "--device", "cpu", "--quiet"]
    args += ["--image-size", "32", "--seed", str(int(rng.integers(1000)))]
    args += [flag for look in looks for flag in ("--perturb", look)]
    for strength in ("0", None):
        envs.clear()
        out = tmp_path / f"at{strength}"
        extra = ["--perturb-strength", strength] if strength is not None else []
        assert cli.main([*args, *extra, "--out", str(out)]) == 0
        plain, *perturbed = [env.reset_images for env in envs]  # one env per row: plain, then each look
        table = json.loads((out / "table.json").read_text())
        assert table["perturb_strength"] == (float(strength) if strength is not None else None)
        suffix = " x0]" if strength is not None else "]"
        assert [row["policy"] for row in table["rows"]] == ["expert", *(f"expert [{look}{suffix}" for look in looks)]
        for image in perturbed:
            assert torch.equal(image, plain) == (strength is not None)
    assert cli.main([*args, "--perturb-strength", "1.5", "--out", str(tmp_path / "bad")]) == 2
    assert "--perturb-strength: must be in [0, 1], got 1.5" in capsys.readouterr().err
    assert cli.main([*args[:-4], "--perturb-strength", "0.5", "--out", str(tmp_path / "none")]) == 2
    assert "--perturb-strength scales the --perturb perturbations" in capsys.readouterr().err
