"""The searches of ``monopick grad-demo`` on a problem of known answer, and the command end to end on the CPU."""

import json

import pytest
import torch

from monopick.diff.search import Problem, evolution_strategy, gradient_descent
from monopick.grad_demo import main


def _quadratic(rng, optimizer: str, stages: int = 1) -> tuple[Problem, torch.Tensor]:
    """Per world an ill-scaled quadratic bowl around a random truth; success within 1e-3 of it."""
    n, d = 6, 3
    truth = torch.tensor(rng.normal(size=(n, d)), dtype=torch.float32)
    weights = torch.tensor(rng.uniform(0.5, 20.0, size=(n, d)), dtype=torch.float32)
    initial = truth + torch.tensor(rng.uniform(-1, 1, size=(n, d)), dtype=torch.float32)

    def loss(params: torch.Tensor, stage: int) -> torch.Tensor:
        return (weights * (params - truth).square()).sum(dim=1) * (1.0 + stage)

    def errors(params: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"distance": (params - truth).norm(dim=1)}

    problem = Problem("bowl", loss, initial, torch.ones(d), errors, lambda p: errors(p)["distance"] < 1e-3,
                      stages=stages, optimizer=optimizer)  # fmt: skip
    return problem, truth


@pytest.mark.parametrize("optimizer", ["adam", "lbfgs"])
def test_gradient_descent_finds_each_worlds_minimum(rng, optimizer):
    problem, truth = _quadratic(rng, optimizer)
    result = gradient_descent(problem, 300 if optimizer == "adam" else 40, lr=0.1, quiet=True)
    torch.testing.assert_close(result.params, truth, atol=1e-3, rtol=0)
    assert result.success_rate == 1.0 and (result.first_success > 0).all()
    assert result.evaluations == len(result.loss_curve) == len(result.success_curve)
    assert result.loss_curve[-1] < 1e-3 * result.loss_curve[0]
    assert result.success_curve[-1] == 1.0 and result.success_curve[0] == 0.0


def test_evolution_strategy_improves_monotonically_and_counts_its_evaluations(rng):
    problem, truth = _quadratic(rng, "adam", stages=2)
    result = evolution_strategy(problem, 200, seed=int(rng.integers(1 << 30)), quiet=True)
    assert result.evaluations == 200
    curve = torch.tensor(result.loss_curve)
    first, second = curve[:99], curve[100:]  # the loss doubles at the stage change: each stage on its own
    assert (first.diff() <= 0).all() and (second.diff() <= 0).all()
    start = problem.errors(problem.initial)["distance"]
    assert (result.errors["distance"] < 0.5 * start).all()
    assert ((result.first_success > 0) == problem.success(result.params)).all()


def test_grad_demo_sysid_beats_its_start_and_writes_its_outputs(tmp_path, capsys, rng):
    out = tmp_path / "sysid"
    # 8 worlds: the median start error of 3 is sometimes ~1 %, which 10 evaluations cannot halve (1 seed in 4), and
    # 16 missed halving a 4 % one by a hair (MONOPICK_TEST_SEED=2091670341): 24
    code = main(["sysid", "--num-envs", "8", "--iterations", "24", "--device", "cpu", "--out", str(out), "--json",
                 "--quiet", "--seed", str(rng.integers(1000))])  # fmt: skip
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary == {**json.loads((out / "summary.json").read_text()), "figures": summary["figures"]}
    for name in ("friction_pct", "mass_pct"):
        assert summary["gradient"]["median_errors"][name] < 0.5 * summary["initial_median_errors"][name]
    assert summary["gradient"]["evaluations"] == summary["baseline"]["evaluations"] >= 24
    assert all((out / f).stat().st_size > 0 for f in ("curves.png", "result.png"))


def test_grad_demo_refuses_bad_input_by_name(capsys):
    assert main(["sysid", "--num-envs", "0"]) == 2
    assert "--num-envs" in capsys.readouterr().err
    assert main(["teleport"]) == 2
    assert "invalid choice" in capsys.readouterr().err
