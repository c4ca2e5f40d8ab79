"""The training CLI: exact kill-and-resume, logs, checkpoints, plots, and clear errors for bad input."""

import csv
import time

import pytest
import torch

from monopick import EnvConfig, PickPlaceEnv
from monopick.policy import trained_env_settings
from monopick.sim.config import scene_overrides
from monopick.sim.scene_spec import SceneSpec
from monopick.train import _configs, main, parse_args, train
from monopick.training.checkpoints import load_checkpoint
from monopick.training.presets import PRESETS
from monopick.training.runlog import CSV_COLUMNS

SMOKE = ["--preset", "cpu-smoke", "--quiet", "--num-envs", "2", "--image-size", "32"]


def rows(folder):
    with (folder / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    "extra", [[], ["--ppo-expert-starts", "0.5", "--ppo-expert-start-steps", "30", "--ppo-horizon", "40"]]
)
def test_resume_continues_exactly_like_an_uninterrupted_run(tmp_path, monkeypatch, extra):
    # Episodes of 12 steps: one is under way at the resume, so its return must carry across it.
    monkeypatch.setitem(PRESETS["cpu-smoke"]["env"], "episode_length", 12)
    straight = train([*SMOKE, *extra, "--iterations", "4", "--out", str(tmp_path / "a")])
    train([*SMOKE, *extra, "--iterations", "2", "--out", str(tmp_path / "b")])
    resumed = train([*SMOKE, "--iterations", "4", "--out", str(tmp_path / "b"), "--resume"])
    a, b = rows(straight), rows(resumed)
    assert [r["iteration"] for r in b] == ["1", "2", "3", "4"] and list(a[0]) == list(CSV_COLUMNS)
    compared = ("env_steps", "episodes", "episode_reward", "episode_length", "r_dis")
    for ra, rb in zip(a, b, strict=True):
        for key in (*compared, "actor_loss", "critic_loss", "kl", "entropy", "lr"):
            assert ra[key] == rb[key], (ra["iteration"], key)
    pa = load_checkpoint(straight / "checkpoint.pt")["learner"]["model"]
    pb = load_checkpoint(resumed / "checkpoint.pt")["learner"]["model"]
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    assert (resumed / "reward.png").stat().st_size > 0 and (resumed / "losses.png").stat().st_size > 0
    assert (resumed / "policy.pt").is_file()


def test_ctrl_c_finishes_the_iteration_under_way_and_the_resume_is_exact(tmp_path, monkeypatch):
    """A Ctrl-C during iteration 2 lets it finish: the checkpoint holds 2 whole iterations (not a half-collected
    rollout labelled as one), the command exits 130, and resuming to 4 equals a run that was never stopped."""
    import os
    import signal

    from monopick.rl.runner import Runner

    monkeypatch.setitem(PRESETS["cpu-smoke"]["env"], "episode_length", 12)
    straight = train([*SMOKE, "--iterations", "4", "--out", str(tmp_path / "a")])
    original, calls = Runner.train_iteration, []

    def interrupted_during_the_second(self):
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGINT)  # arrives mid-iteration, before the rollout
        return original(self)

    monkeypatch.setattr(Runner, "train_iteration", interrupted_during_the_second)
    with pytest.raises(SystemExit) as stop:
        train([*SMOKE, "--iterations", "4", "--out", str(tmp_path / "b")])
    assert stop.value.code == 130 and len(calls) == 2
    assert load_checkpoint(tmp_path / "b" / "checkpoint.pt")["iteration"] == 2
    monkeypatch.setattr(Runner, "train_iteration", original)
    resumed = train([*SMOKE, "--iterations", "4", "--out", str(tmp_path / "b"), "--resume"])
    for ra, rb in zip(rows(straight), rows(resumed), strict=True):
        assert {k: ra[k] for k in ("env_steps", "episode_reward", "actor_loss", "kl")} == {
            k: rb[k] for k in ("env_steps", "episode_reward", "actor_loss", "kl")
        }


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_gives_valid_configs_with_its_settings(name):
    env_cfg, learner_cfg, iterations = _configs(parse_args(["--preset", name]))
    preset = PRESETS[name]
    assert iterations == preset["iterations"]
    assert {k: learner_cfg.to_flat()[k] for k in preset["ppo"]} == preset["ppo"]
    assert {k: getattr(env_cfg, k) for k in preset["env"] if k != "scene"} == {
        k: v for k, v in preset["env"].items() if k != "scene"
    }
    assert scene_overrides(env_cfg.scene) == preset["env"].get("scene", {})


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--preset", "nope"], "unknown preset"),
        ([*SMOKE, "--ppo-num-minibatches", "3"], "must divide"),
        ([*SMOKE, "--num-envs", "0"], "argument --num-envs: must be >= 1, got 0"),
        ([*SMOKE, "--iterations", "0"], "argument --iterations: must be >= 1"),
        ([*SMOKE, "--image-size", "4"], "--image-size must be in [8, 1024]"),
        ([*SMOKE, "--max-minutes", "-1"], "argument --max-minutes"),
        ([*SMOKE, "--reward-alpha", "-1"], "--reward-alpha"),
        ([*SMOKE, "--reward-alpha", "nan"], "--reward-alpha"),
    ],
)
def test_bad_runs_fail_before_training(tmp_path, capsys, argv, message):
    assert main([*argv, "--out", str(tmp_path / "run")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_reward_alpha_is_written_into_the_runs_env_config(tmp_path):
    alpha = float(torch.empty(()).uniform_(0.5, 5.0))
    run = train([*SMOKE, "--iterations", "1", "--reward-alpha", str(alpha), "--out", str(tmp_path / "run")])
    assert load_checkpoint(run / "checkpoint.pt")["env_config"]["reward_alpha"] == alpha


def test_the_log_counts_the_episodes_behind_each_rows_means(tmp_path, monkeypatch):
    # Episodes of 5 steps, 2 envs, 8 steps per iteration: they end at steps 5 | 10, 15 | 20 | 25, 30 of each env.
    monkeypatch.setitem(PRESETS["cpu-smoke"]["env"], "episode_length", 5)
    logged = rows(train([*SMOKE, "--iterations", "4", "--out", str(tmp_path / "run")]))
    assert [float(r["episodes"]) for r in logged] == [2.0, 4.0, 2.0, 4.0]
    assert all(float(r["episode_length"]) == 5.0 for r in logged)


def test_missing_or_corrupt_checkpoints_are_named(tmp_path, capsys):
    assert main([*SMOKE, "--out", str(tmp_path / "none"), "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert main([*SMOKE, "--out", str(tmp_path / "bad"), "--resume"]) == 2
    assert "not a readable checkpoint" in capsys.readouterr().err


def test_resume_refuses_settings_that_differ_from_the_run(tmp_path, capsys):
    run = train([*SMOKE, "--iterations", "1", "--out", str(tmp_path / "run"), "--ppo-lr", "1e-3"])
    before = (run / "checkpoint.pt").read_bytes()
    resume = [*SMOKE, "--iterations", "2", "--out", str(run), "--resume"]
    assert main([*resume, "--num-envs", "4", "--ppo-lr=2e-3"]) == 2
    err = capsys.readouterr().err
    assert "--num-envs 4 (the run: 2)" in err and "--ppo-lr 0.002 (the run: 0.001)" in err
    assert main([*resume, "--preset", "cpu-state"]) == 2
    assert "--preset cpu-state (the run: cpu-smoke)" in capsys.readouterr().err
    assert (run / "checkpoint.pt").read_bytes() == before  # refused before anything was touched
    assert main([*resume, "--num-env", "4"]) == 2  # argparse's abbreviations are read as argparse reads them
    assert "--num-envs 4 (the run: 2)" in capsys.readouterr().err
    assert main([*resume, "--device", "cuda"]) == 2
    assert "--device cuda (the run: cpu)" in capsys.readouterr().err
    assert main([*resume, "--ppo-lr", "0.001"]) == 0  # the run's own settings, spelled out again, are fine
    assert load_checkpoint(run / "checkpoint.pt")["iteration"] == 2


def test_an_existing_run_is_not_overwritten(tmp_path, capsys):
    train([*SMOKE, "--iterations", "1", "--out", str(tmp_path / "run")])
    assert main([*SMOKE, "--iterations", "1", "--out", str(tmp_path / "run")]) == 2
    assert "already holds a run" in capsys.readouterr().err


def test_trained_policy_evaluates_and_mismatched_image_size_is_named(tmp_path, capsys):
    from monopick.cli import main as cli

    run = train([*SMOKE, "--iterations", "1", "--out", str(tmp_path / "run")])
    common = ["eval", "--episodes", "2", "--num-envs", "2", "--device", "cpu", "--quiet", "--out", str(tmp_path / "ev")]
    assert cli([*common, "--policy", str(run / "policy.pt"), "--image-size", "32"]) == 0
    assert "policy.pt" in (tmp_path / "ev" / "table.md").read_text()
    assert cli([*common, "--policy", str(run / "checkpoint.pt"), "--image-size", "64"]) == 2
    err = capsys.readouterr().err
    assert "32x32" in err and "64x64" in err


def test_max_minutes_stops_with_a_checkpoint_that_resumes(tmp_path, capsys):
    run = train([*SMOKE, "--iterations", "3", "--max-minutes", "0", "--out", str(tmp_path / "run")])
    assert load_checkpoint(run / "checkpoint.pt")["iteration"] == 0 and (run / "policy.pt").is_file()
    assert "time limit" in capsys.readouterr().out
    train([*SMOKE, "--iterations", "3", "--out", str(run), "--resume"])
    assert [r["iteration"] for r in rows(run)] == ["1", "2", "3"]


def test_the_time_limit_counts_the_set_up_too(tmp_path, monkeypatch):
    # A device job's clock runs while the env is built and its kernels compile (minutes on a fresh GPU machine):
    # a limit counted from the first iteration would run past the job's end and lose the run unsaved.
    import monopick.training.loop as loop

    def slow_env(cfg):
        time.sleep(0.5)
        return PickPlaceEnv(cfg)

    monkeypatch.setattr(loop, "PickPlaceEnv", slow_env)
    run = train([*SMOKE, "--iterations", "2", "--max-minutes", "0.005", "--out", str(tmp_path / "run")])
    assert load_checkpoint(run / "checkpoint.pt")["iteration"] == 0 and (run / "policy.pt").is_file()


def test_a_new_run_starts_from_a_policy_files_weights_and_a_mismatch_is_named(tmp_path, capsys):
    base = train([*SMOKE, "--iterations", "1", "--out", str(tmp_path / "base")])
    init = ["--init-policy", str(base / "policy.pt")]
    warm = train([*SMOKE, "--iterations", "1", "--max-minutes", "0", *init, "--out", str(tmp_path / "warm")])
    before, after = (load_checkpoint(run / "policy.pt", kind="monopick-policy-1") for run in (base, warm))
    assert all(torch.equal(before["model"][k], after["model"][k]) for k in before["model"])
    assert after["init_policy"] == {"path": str(base / "policy.pt"), "env_steps": before["env_steps"]}
    fresh = load_checkpoint(train([*SMOKE, "--iterations", "1", "--max-minutes", "0", "--out", str(tmp_path / "f")])
                            / "policy.pt", kind="monopick-policy-1")["model"]  # fmt: skip
    assert not all(torch.equal(before["model"][k], fresh[k]) for k in fresh)  # the seed alone does not explain it
    capsys.readouterr()
    assert main([*SMOKE, "--image-size", "48", *init, "--out", str(tmp_path / "bad")]) == 2
    assert "image_size=32 (this run: 48)" in capsys.readouterr().err
    assert main([*SMOKE, "--ppo-network", "fast", *init, "--out", str(tmp_path / "bad2")]) == 2
    assert "network='paper' (this run: 'fast')" in capsys.readouterr().err
    stacked = [*SMOKE, "--ppo-frame-stack", "2"]
    two = train([*stacked, "--iterations", "1", "--max-minutes", "0", "--out", str(tmp_path / "two")])
    assert main([*stacked, "--ppo-frame-stride", "3", "--init-policy", str(two / "policy.pt"),
                 "--out", str(tmp_path / "bad3")]) == 2  # fmt: skip
    assert "frame_stride=1 (this run: 3)" in capsys.readouterr().err
    assert main([*SMOKE, *init, "--resume", "--out", str(base)]) == 2
    assert "pass one of them" in capsys.readouterr().err


def test_resuming_a_run_logged_with_older_columns_rewrites_its_header(tmp_path):
    run = train([*SMOKE, "--iterations", "2", "--max-minutes", "0", "--out", str(tmp_path / "run")])
    old_columns = [c for c in CSV_COLUMNS if c != "val_loss"]
    with (run / "metrics.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=old_columns)
        writer.writeheader()
        writer.writerow({c: "7" for c in old_columns})
    train([*SMOKE, "--iterations", "1", "--out", str(run), "--resume"])
    logged = rows(run)
    assert list(logged[0]) == list(CSV_COLUMNS) and len(logged) == 2
    assert logged[0]["iteration"] == "7" and logged[0]["val_loss"] == "" and logged[1]["iteration"] == "1"


def test_env_settings_are_set_by_name_checked_and_kept_across_a_resume(tmp_path, capsys):
    settings = ["--env", "success_bonus=true", "--env", "success_settle_steps=3",
                "--env", "action_scale=0.03,0.03,0.03,0.2,0.2,0.2",
                "--env", "episode_length=40", "--env", "scene.friction=2.5",
                "--env", "scene.finger_damping=30"]  # fmt: skip
    run = train([*SMOKE, "--iterations", "1", *settings, "--out", str(tmp_path / "run")])
    saved = load_checkpoint(run / "checkpoint.pt")["env_config"]
    assert saved["success_bonus"] is True and saved["success_settle_steps"] == 3 and saved["episode_length"] == 40
    assert saved["action_scale"] == (0.03, 0.03, 0.03, 0.2, 0.2, 0.2)
    assert saved["scene"] == {"friction": 2.5, "finger_damping": 30.0}  # both scene settings, merged
    task = trained_env_settings(str(run / "policy.pt"))  # what eval builds its env from
    assert EnvConfig(**task).scene == SceneSpec(friction=2.5, finger_damping=30.0)
    resume = [*SMOKE, "--iterations", "2", "--out", str(run), "--resume"]
    assert main([*resume, "--env", "episode_length=50"]) == 2
    assert "--env episode_length=50 (the run: 40)" in capsys.readouterr().err
    assert main([*resume, "--env", "episode_length=40"]) == 0
    for bad, message in (("nope=1", "FIELD one of"), ("episode_length=long", "not a int"), ("depth", "FIELD=VALUE"),
                         ("success_bonus=maybe", "not a bool"), ("scene.grip=1", "scene.FIELD=VALUE"),
                         ("scene.friction=high", "not a float")):  # fmt: skip
        assert main([*SMOKE, "--env", bad, "--out", str(tmp_path / "bad")]) == 2
        assert message in capsys.readouterr().err, bad


def test_sigterm_asks_for_the_save_and_only_a_second_ctrl_c_stops_at_once():
    """Under --gpus a Ctrl-C reaches every rank, then torchrun sends SIGTERM: neither may stop a rank unsaved."""
    import os
    import signal

    from monopick.training.loop import DeferredInterrupt

    with DeferredInterrupt() as stop:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGTERM) != stop._handle  # the handlers are given back


def test_a_stop_file_in_the_run_folder_stops_the_run_after_the_iteration_under_way(tmp_path, monkeypatch):
    """What the --gpus launcher writes on Ctrl-C or SIGTERM: read before each iteration, it ends the run saved,
    without an error code (torchrun would take one for a crashed rank)."""
    from monopick.rl.runner import Runner
    from monopick.training.loop import STOP_FILE

    out = tmp_path / "run"
    original, calls = Runner.train_iteration, []

    def stop_file_during_the_second(self):
        calls.append(1)
        if len(calls) == 2:
            (out / STOP_FILE).touch()
        return original(self)

    monkeypatch.setattr(Runner, "train_iteration", stop_file_during_the_second)
    assert train([*SMOKE, "--iterations", "5", "--out", str(out)]) == out
    assert len(calls) == 2 and load_checkpoint(out / "checkpoint.pt")["iteration"] == 2
    assert len(rows(out)) == 2
