"""Recover parameters per world, by gradient descent through the differentiable kit or by a gradient-free search
given the same number of forward evaluations: the two sides of every ``monopick grad-demo``.

A :class:`Problem` holds N independent worlds, each with D parameters to recover. Its ``loss(params, stage)``
returns one loss per world; a problem may anneal in ``stages`` (the camera's soft edge narrows, say), which both
methods go through in step, each stage an equal share of the budget. :func:`gradient_descent` runs Adam (or
L-BFGS) on the loss's gradient, one forward and one backward per evaluation; :func:`evolution_strategy` runs a
(1+1)-ES per world, random search whose step size follows the 1/5 success rule, one forward per evaluation. Both
record, per evaluation, the median loss and the worlds that meet the problem's success test, and return a
:class:`SearchResult`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from tqdm import tqdm


@dataclass
class Problem:
    """N worlds, D parameters each, to recover."""

    name: str
    loss: Callable[[torch.Tensor, int], torch.Tensor]
    """``(params (N, D), stage) -> (N,)``, differentiable in ``params``."""
    initial: torch.Tensor
    """(N, D) the starting guess."""
    scale: torch.Tensor
    """(D,) a typical error of the starting guess per parameter: Adam's step and the ES's first sigma are fractions
    of it."""
    errors: Callable[[torch.Tensor], dict[str, torch.Tensor]]
    """``params (N, D) -> {name: (N,)}`` errors against the truth, in the units the success test states."""
    success: Callable[[torch.Tensor], torch.Tensor]
    """``params (N, D) -> (N,) bool``."""
    stages: int = 1
    optimizer: str = "adam"
    """``"adam"``, or ``"lbfgs"`` (with a strong-Wolfe line search) for a smooth loss in one stage whose valley is
    narrow (parameters that trade off against each other)."""

    def stage(self, iteration: int, iterations: int) -> int:
        return min(self.stages - 1, iteration * self.stages // max(1, iterations))


@dataclass
class SearchResult:
    """What one method achieved on a problem."""

    method: str
    params: torch.Tensor
    """(N, D) the final estimate."""
    loss_curve: list[float]
    """Median loss over the worlds at each iteration (before its update)."""
    success_curve: list[float]
    """Fraction of worlds meeting the success test at each iteration."""
    first_success: torch.Tensor
    """(N,) the first iteration (1-based) after which a world met the test and kept meeting it; -1 if it did not end
    there."""
    wall_s: float
    evaluations: int
    """Forward evaluations per world (a gradient evaluation counts one forward and one backward)."""
    errors: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return float((self.first_success > 0).float().mean())

    def summary(self) -> dict:
        """JSON-ready figures: success rate, median errors, median iterations to success, wall time."""
        ok = self.first_success[self.first_success > 0]
        return {
            "success_rate": round(self.success_rate, 4),
            "median_errors": {k: float(v.median()) for k, v in self.errors.items()},
            "median_iterations_to_success": int(ok.median()) if len(ok) else None,
            "evaluations": self.evaluations,
            "wall_s": round(self.wall_s, 2),
        }


def _track(problem: Problem, params: torch.Tensor, streak: torch.Tensor, first: torch.Tensor, it: int) -> float:
    """Update each world's streak of successes; ``first`` holds where the current streak began."""
    ok = problem.success(params.detach())
    first.copy_(torch.where(ok & (streak == 0), torch.full_like(first, it), first))
    streak.copy_(torch.where(ok, streak + 1, torch.zeros_like(streak)))
    return float(ok.float().mean())


def _finish(method, problem, params, losses, rates, streak, first, start, evaluations) -> SearchResult:
    first = torch.where(streak > 0, first, torch.full_like(first, -1))
    return SearchResult(method, params, losses, rates, first.cpu(), time.perf_counter() - start, evaluations,
                        {k: v.detach().cpu() for k, v in problem.errors(params).items()})  # fmt: skip


def gradient_descent(problem: Problem, iterations: int, lr: float = 0.05, quiet: bool = False) -> SearchResult:
    """Gradient descent on ``params / scale`` with ``problem.optimizer``, ``iterations`` gradient evaluations: Adam
    with step ``lr`` (in units of ``scale``) cosine-decayed to a tenth, or L-BFGS (its line search's evaluations
    count, and may finish a step a few evaluations past the budget)."""
    start = time.perf_counter()
    unit = problem.scale.to(problem.initial)
    z = (problem.initial / unit).clone().requires_grad_()
    n = problem.initial.shape[0]
    streak, first = torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long)
    losses, rates = [], []
    progress_bar = tqdm(total=iterations, desc=f"{problem.name}: gradient", disable=quiet, unit="it")

    def evaluate(it: int) -> torch.Tensor:
        loss = problem.loss(z * unit, problem.stage(it, iterations))
        losses.append(float(loss.detach().median()))
        rates.append(_track(problem, (z * unit).detach().cpu(), streak, first, it + 1))
        progress_bar.update()
        return loss.sum()

    if problem.optimizer == "lbfgs":
        optimizer = torch.optim.LBFGS([z], lr=1.0, max_iter=iterations, max_eval=iterations, history_size=20,
                                      line_search_fn="strong_wolfe")  # fmt: skip

        def closure() -> torch.Tensor:
            optimizer.zero_grad()
            total = evaluate(len(losses))
            total.backward()
            return total

        optimizer.step(closure)
    else:
        optimizer = torch.optim.Adam([z], lr=lr)
        for it in range(iterations):
            for group in optimizer.param_groups:
                group["lr"] = lr * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * it / max(1, iterations - 1))))
            optimizer.zero_grad()
            evaluate(it).backward()
            optimizer.step()
    progress_bar.close()
    rates[-1] = _track(problem, (z * unit).detach().cpu(), streak, first, len(losses))  # the final estimate
    return _finish(f"gradient ({problem.optimizer})", problem, (z * unit).detach().cpu(), losses, rates, streak,
                   first, start, len(losses))  # fmt: skip


def evolution_strategy(problem: Problem, evaluations: int, seed: int = 0, quiet: bool = False) -> SearchResult:
    """A (1+1)-ES per world: try ``best + sigma * scale * N(0, 1)``, keep it if its loss is lower; sigma grows by
    1.5 on a success and shrinks by 1.5^(-1/4) on a failure (the 1/5 success rule), starting at 0.5. When the
    problem's stage changes, the incumbent is evaluated again under the new loss (and that counts)."""
    start = time.perf_counter()
    generator = torch.Generator().manual_seed(seed)
    unit = problem.scale.to(problem.initial)
    n, d = problem.initial.shape
    best = problem.initial.clone()
    sigma = torch.full((n, 1), 0.5, device=best.device)
    streak, first = torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long)
    losses, rates = [], []
    with torch.no_grad():
        stage = 0
        best_loss = problem.loss(best, stage)
        for it in tqdm(range(1, evaluations), desc=f"{problem.name}: (1+1)-ES", disable=quiet, unit="it"):
            losses.append(float(best_loss.median()))
            if problem.stage(it, evaluations) != stage:
                stage = problem.stage(it, evaluations)
                best_loss = problem.loss(best, stage)
                rates.append(_track(problem, best.cpu(), streak, first, it))
                continue
            noise = torch.randn(n, d, generator=generator).to(best)
            trial = best + sigma * unit * noise
            trial_loss = problem.loss(trial, stage)
            better = trial_loss < best_loss
            best = torch.where(better[:, None], trial, best)
            best_loss = torch.where(better, trial_loss, best_loss)
            sigma = torch.where(better[:, None], sigma * 1.5, sigma * 1.5**-0.25)
            rates.append(_track(problem, best.cpu(), streak, first, it))
    return _finish("(1+1)-ES", problem, best.cpu(), losses, rates, streak, first, start, evaluations)
