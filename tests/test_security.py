"""A crafted policy or checkpoint file runs no code on any command that reads one: it is refused, and said so."""

import os
import shlex

import pytest
import torch

from monopick.cli import main as cli
from monopick.train import main as train


class RunsACommand:
    """Unpickling this object runs a shell command (what ``torch.load(weights_only=False)`` would do)."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


@pytest.fixture
def crafted(tmp_path):
    """A file that looks like a monopick policy and checkpoint, and writes ``marker`` when unpickled."""
    marker = tmp_path / "marker"
    payload = RunsACommand(f"touch {shlex.quote(str(marker))}")
    for name in ("policy.pt", "run/checkpoint.pt"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        torch.save({"format": "monopick-checkpoint-2", "ppo_config": payload, "env_config": {}}, tmp_path / name)
    return tmp_path, marker


def commands(folder):
    policy = str(folder / "policy.pt")
    common = ["--device", "cpu", "--quiet"]
    smoke = ["--preset", "cpu-smoke", "--quiet", "--num-envs", "2", "--image-size", "32", "--iterations", "1"]
    return [
        (cli, ["eval", "--policy", policy, "--episodes", "1", "--out", str(folder / "ev"), *common]),
        (
            cli,
            ["eval", "--policy", policy, "--episodes", "1", "--image-size", "32", "--out", str(folder / "e2"), *common],
        ),  # fmt: skip
        (cli, ["export-onnx", "--policy", policy, "--out", str(folder / "p.onnx")]),
        (cli, ["export-usd", "--policy", policy, "--steps", "1", "--out", str(folder / "s.usda"), *common]),
        (train, [*smoke, "--init-policy", policy, "--out", str(folder / "new")]),
        (train, [*smoke, "--resume", "--out", str(folder / "run")]),
    ]


@pytest.mark.parametrize("index", range(6))
def test_no_command_runs_the_code_in_a_crafted_file(crafted, capsys, index):
    folder, marker = crafted
    command, argv = commands(folder)[index]
    assert command(argv) == 2
    err = capsys.readouterr().err
    assert "was refused" in err and "posix.system" in err, err
    assert not marker.exists()


def test_the_crafted_file_does_run_code_when_loaded_unsafely(crafted):
    """The control: the same file does what it was crafted for when unpickled without ``weights_only``."""
    folder, marker = crafted
    torch.load(folder / "policy.pt", weights_only=False)
    assert marker.exists()
