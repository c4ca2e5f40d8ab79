"""Data-parallel PPO with 2 gloo processes on the CPU: ranks stay identical and equal one process on all the data,
and a run of 2 ranks resumes exactly."""

import csv
import os

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from monopick.rl.config import TrainConfig
from monopick.rl.learner import Learner
from monopick.rl.ppo import PPO
from monopick.training.checkpoints import POLICY_FORMAT

STEPS, ENVS_PER_RANK, STATE_DIM, UPDATES = 8, 6, 5, 3
CFG = TrainConfig.from_flat(dict(obs_mode="state", horizon=STEPS, num_minibatches=1, mini_epochs=3, lr=3e-3, seed=4))


def rollout(update: int, envs: slice) -> list[dict]:
    """The same synthetic rollout for everyone; ``envs`` picks a rank's shard of it."""
    g = torch.Generator().manual_seed(1000 + update)
    total = 2 * ENVS_PER_RANK
    data = {
        "state": torch.randn(STEPS, total, STATE_DIM, generator=g) * 3 + 1,
        "actions": torch.randn(STEPS, total, 7, generator=g),
        "log_probs": torch.randn(STEPS, total, generator=g) - 7,
        "values": torch.randn(STEPS, total, generator=g),
        "mu": torch.randn(STEPS, total, 7, generator=g) * 0.5,
        "rewards": torch.rand(STEPS, total, generator=g),
        "dones": torch.rand(STEPS, total, generator=g) < 0.1,
        "last": torch.randn(total, generator=g),
    }
    return {k: v[..., envs, :] if v.ndim == 3 else (v[:, envs] if v.ndim == 2 else v[envs]) for k, v in data.items()}


def train(learner: Learner, envs: slice) -> dict[str, torch.Tensor]:
    ppo = PPO(learner, envs.stop - envs.start)
    storage = ppo.make_storage()
    for update in range(UPDATES):
        data = rollout(update, envs)
        storage.clear()
        for t in range(STEPS):
            obs = {"state": data["state"][t]}
            sigma = torch.ones_like(data["mu"][t])
            storage.add(obs, data["actions"][t], data["log_probs"][t], data["values"][t], data["mu"][t], sigma)
            storage.add_outcome(data["rewards"][t], data["dones"][t])
        storage.compute_returns(data["last"], CFG.ppo.gamma, CFG.ppo.gae_lambda)
        ppo.update(storage)
    state = {f"model.{k}": v.clone() for k, v in learner.model.state_dict().items()}
    state["lr"] = learner.lr_tensor.clone()
    return state


def worker(rank: int, folder: str) -> None:
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{folder}/rendezvous", rank=rank, world_size=2)
    learner = Learner(CFG, state_dim=STATE_DIM)
    torch.save(train(learner, slice(rank * ENVS_PER_RANK, (rank + 1) * ENVS_PER_RANK)), f"{folder}/rank{rank}.pt")
    dist.destroy_process_group()


@pytest.mark.skipif(not dist.is_available(), reason="torch.distributed is not built")
def test_two_gloo_ranks_match_each_other_and_one_process_on_the_concatenated_batch(tmp_path):
    mp.spawn(worker, args=(str(tmp_path),), nprocs=2, join=True)
    rank0, rank1 = (torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1))
    for key in rank0:
        assert torch.equal(rank0[key], rank1[key]), key
    single = train(Learner(CFG, state_dim=STATE_DIM), slice(0, 2 * ENVS_PER_RANK))
    moved = False
    initial = Learner(CFG, state_dim=STATE_DIM).model.state_dict()
    for key, value in single.items():
        # float32 sums in another order, amplified by Adam on near-zero gradients: compare tensors by norm
        difference = (rank0[key].double() - value.double()).norm() / value.double().norm().clamp_min(1e-12)
        assert difference < 1e-5, (key, float(difference))
        if key.startswith("model.") and value.is_floating_point() and not torch.equal(value, initial[key[6:]]):
            moved = True
    assert moved  # the updates changed the networks, so the comparison means something
    assert os.environ.get("WORLD_SIZE") is None  # the test did not leak a process-group environment


def test_train_cli_runs_two_ranks_with_gloo(tmp_path):
    from monopick.train import main
    from monopick.training.checkpoints import load_checkpoint

    argv = ["--preset", "cpu-smoke", "--gpus", "2", "--device", "cpu", "--num-envs", "2", "--iterations", "2"]
    assert main([*argv, "--quiet", "--out", str(tmp_path)]) == 0
    leader, other = load_checkpoint(tmp_path / "checkpoint.pt"), load_checkpoint(tmp_path / "checkpoint.rank1.pt")
    for key, value in leader["learner"]["model"].items():
        assert torch.equal(value, other["learner"]["model"][key]), key  # the ranks hold one model
    cubes = slice(0, 3)
    white = leader["env_state"]["env.obs.state"][:, cubes]
    assert not (white == other["env_state"]["env.obs.state"][:, cubes]).all()  # but simulate different envs
    with (tmp_path / "metrics.csv").open() as f:
        steps = [line.split(",")[1] for line in f.readlines()[1:]]
    assert steps == ["32", "64"]  # 2 ranks x 2 envs x horizon 8 per iteration


def assert_identical(a, b, where: str = "") -> None:
    """``a`` and ``b`` (a loaded checkpoint's nested dicts, lists, tensors and plain values) hold the same values,
    NaN where NaN, bit for bit."""
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            assert_identical(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{k}]")
    elif isinstance(a, torch.Tensor):
        torch.testing.assert_close(a, b, rtol=0, atol=0, equal_nan=True, msg=where)
    else:
        assert a == b or (a != a and b != b), where  # a != a: NaN


def test_a_two_rank_run_resumed_equals_the_unbroken_run(tmp_path):
    """Two gloo ranks: 1 iteration, then --resume to 2, equals 2 iterations straight: the log, the policy and each
    rank's checkpoint (its envs seeded seed + rank once, its own file accepted). Episodes of 3 steps end in both
    iterations and one is under way in every env at the resume."""
    from monopick.train import main
    from monopick.training.checkpoints import load_checkpoint
    from monopick.training.loop import checkpoint_path

    run = ["--preset", "cpu-state", "--gpus", "2", "--device", "cpu", "--num-envs", "2", "--ppo-horizon", "4"]
    run += ["--env", "episode_length=3", "--quiet"]
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert main([*run, "--iterations", "2", "--out", str(straight)]) == 0
    assert main([*run, "--iterations", "1", "--out", str(resumed)]) == 0
    assert main([*run, "--iterations", "2", "--out", str(resumed), "--resume"]) == 0

    def log(folder):
        with (folder / "metrics.csv").open() as f:
            rows = list(csv.DictReader(f))
        timings = ("wall_s", "steps_per_s", "collect_s", "update_s")
        return [{k: v for k, v in row.items() if k not in timings} for row in rows]

    assert [row["iteration"] for row in log(resumed)] == ["1", "2"] and float(log(resumed)[1]["episodes"]) > 0
    assert log(resumed) == log(straight)
    policy = load_checkpoint(resumed / "policy.pt", kind=POLICY_FORMAT)
    assert_identical(policy, load_checkpoint(straight / "policy.pt", kind=POLICY_FORMAT))
    for rank in (0, 1):
        a, b = (load_checkpoint(checkpoint_path(folder, rank)) for folder in (straight, resumed))
        assert a["iteration"] == b["iteration"] == 2, rank
        assert a.pop("wall_s") > 0 and b.pop("wall_s") > 0
        assert_identical(a, b, f"rank {rank}")


def test_sigterm_to_the_two_rank_launcher_stops_both_ranks_saved_and_clean(tmp_path):
    """The launcher alone gets the signal (torchrun runs in its own session): it writes the run folder's stop
    file, both ranks finish their iteration, save and exit, torchrun exits cleanly (no traceback), and the
    launcher returns 0 having removed the stop file; a stale stop file does not stop the next run at once."""
    import signal
    import subprocess
    import sys
    import time

    from monopick.training.checkpoints import load_checkpoint
    from monopick.training.loop import STOP_FILE

    out = tmp_path / "run"
    out.mkdir()
    (out / STOP_FILE).touch()  # stale: left by a launcher that was killed
    command = [sys.executable, "-m", "monopick.train", "--preset", "cpu-state", "--gpus", "2", "--device", "cpu"]
    command += ["--num-envs", "2", "--ppo-horizon", "4", "--iterations", "100000", "--quiet", "--out", str(out)]
    launcher = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    metrics = out / "metrics.csv"
    deadline = time.monotonic() + 600
    while not (metrics.is_file() and len(metrics.read_text().splitlines()) > 2):
        assert launcher.poll() is None and time.monotonic() < deadline, launcher.communicate()[0][-3000:]
        time.sleep(0.5)
    launcher.send_signal(signal.SIGTERM)
    output = launcher.communicate(timeout=300)[0]
    assert launcher.returncode == 0, output[-3000:]
    assert "Traceback" not in output and "interrupted" in output, output[-3000:]
    assert not (out / STOP_FILE).exists()
    iterations = [load_checkpoint(out / name)["iteration"] for name in ("checkpoint.pt", "checkpoint.rank1.pt")]
    logged = len(metrics.read_text().splitlines()) - 1
    assert iterations[0] == iterations[1] == logged >= 2
