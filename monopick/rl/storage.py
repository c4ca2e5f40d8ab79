"""Rollout storage: preallocated tensors on the device, GAE, minibatches.

Shapes (T = horizon, N = num_envs, A = action_dim):

    obs[k]      (T, N, *shape_k)   per ``obs_spec``, e.g. rgb uint8 (T, N, 3, H, W),
                                   cpe float32 (T, N, 3), state float32 (T, N, K)
    actions     (T, N, A) float32  *unclipped* Gaussian samples (log-probs refer to them)
    log_probs   (T, N)             log pi(a_t | o_t) at collection time
    values      (T, N)             V(o_t) at collection time, de-normalised (return scale)
    mu, sigma   (T, N, A)          Gaussian parameters at collection time (for the KL)
    rewards     (T, N)             reward of step t, time-out bootstrap already added
    dones       (T, N) bool        the episode ended at step t (terminated | truncated)
    advantages  (T, N)             filled by :meth:`compute_returns`
    returns     (T, N)             advantages + values

Writing a step is two calls, each field written exactly once, in place:
``add(obs, actions, log_probs, values, mu, sigma)`` *before* ``env.step`` (a GPU env may
overwrite its observation buffers in place during the step) and
``add_outcome(rewards, dones)`` after it, which advances the step counter.

GAE (:func:`compute_gae`), with ``v_T = last_values`` and ``m_t = 1 - dones_t``::

    delta_t = r_t + gamma * v_{t+1} * m_t - v_t
    A_t     = delta_t + gamma * lam * m_t * A_{t+1}
    R_t     = A_t + v_t

so an ended episode never bootstraps from the next episode's first observation.
Time-outs are not cut off from the future: the collector adds ``gamma * V(o_t)`` to
the reward of a truncated (and not terminated) step (:func:`bootstrap_timeouts`),
V(o_t) standing in for the value of the unavailable final observation.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import NamedTuple

import torch

__all__ = ["RolloutStorage", "Minibatch", "compute_gae", "bootstrap_timeouts", "ObsSpec"]

ObsSpec = Mapping[str, tuple[tuple[int, ...], torch.dtype]]
"""obs key -> (shape of one sample, dtype)."""


def bootstrap_timeouts(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """``rewards + gamma * values * (truncated & ~terminated)``; all (N,), values de-normalised.

    rl_games-style value bootstrap on time-outs: the env auto-resets without giving the
    final observation, so the value of the pre-step observation o_t is used for it."""
    timeout = (truncated & ~terminated).to(rewards.dtype)
    return rewards + gamma * values.to(rewards.dtype) * timeout


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    last_values: torch.Tensor,
    gamma: float,
    lam: float,
    advantages_out: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation.

    Args:
        rewards, values: (T, N) float; dones: (T, N) bool or float (episode ended at t).
        last_values: (N,) value of the observation after the last step.
        advantages_out: optional (T, N) tensor written in place.
    Returns:
        (advantages, returns), both (T, N).
    """
    T = rewards.shape[0]
    adv = advantages_out if advantages_out is not None else torch.empty_like(rewards)
    not_done = 1.0 - dones.to(rewards.dtype)
    next_value = last_values.to(rewards.dtype)
    last_gae = torch.zeros_like(next_value)
    for t in range(T - 1, -1, -1):
        delta = rewards[t] + gamma * next_value * not_done[t] - values[t]
        last_gae = delta + (gamma * lam) * not_done[t] * last_gae
        adv[t] = last_gae
        next_value = values[t]
    return adv, adv + values


class Minibatch(NamedTuple):
    """Flattened transitions of one minibatch (B = minibatch size)."""

    obs: dict[str, torch.Tensor]  # (B, *shape_k)
    actions: torch.Tensor  # (B, A)
    log_probs: torch.Tensor  # (B,)
    values: torch.Tensor  # (B,) de-normalised, collection time
    returns: torch.Tensor  # (B,)
    advantages: torch.Tensor  # (B,)
    mu: torch.Tensor  # (B, A)
    sigma: torch.Tensor  # (B, A)
    weights: torch.Tensor  # (B,) 1 for the policy's own steps, 0 for steps it did not choose (not trained on)
    indices: torch.Tensor  # (B,) int64 index into the flattened T*N


class RolloutStorage:
    """Preallocated rollout buffer of ``num_steps`` x ``num_envs`` transitions.

    Args:
        num_steps: T. num_envs: N. obs_spec: key -> (shape, dtype).
        action_dim: A. device: where every tensor lives.
    """

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_spec: ObsSpec,
        action_dim: int,
        device: torch.device | str = "cpu",
    ) -> None:
        self.num_steps = int(num_steps)
        self.num_envs = int(num_envs)
        self.action_dim = int(action_dim)
        self.device = torch.device(device)
        T, N, A = self.num_steps, self.num_envs, self.action_dim

        def f32(*shape: int) -> torch.Tensor:
            return torch.zeros(shape, dtype=torch.float32, device=self.device)

        self.obs_spec = {k: (tuple(s), d) for k, (s, d) in obs_spec.items()}
        self.obs = {k: torch.zeros((T, N, *s), dtype=d, device=self.device) for k, (s, d) in self.obs_spec.items()}
        self.actions = f32(T, N, A)
        self.log_probs = f32(T, N)
        self.values = f32(T, N)
        self.mu = f32(T, N, A)
        self.sigma = f32(T, N, A)
        self.rewards = f32(T, N)
        self.dones = torch.zeros((T, N), dtype=torch.bool, device=self.device)
        self.weights = f32(T, N)
        self.advantages = f32(T, N)
        self.returns = f32(T, N)
        self.step = 0
        self._pending = False  # add() done, add_outcome() not yet

    @property
    def batch_size(self) -> int:
        """T * N."""
        return self.num_steps * self.num_envs

    @property
    def full(self) -> bool:
        """True once ``num_steps`` steps have been written."""
        return self.step >= self.num_steps

    def clear(self) -> None:
        """Start writing at step 0 again (the data is overwritten, not zeroed)."""
        self.step = 0
        self._pending = False

    def add(
        self,
        obs: Mapping[str, torch.Tensor],
        actions: torch.Tensor,
        log_probs: torch.Tensor,
        values: torch.Tensor,
        mu: torch.Tensor,
        sigma: torch.Tensor,
        weights: torch.Tensor | None = None,
    ) -> None:
        """Write the pre-step part of step ``self.step`` (call before ``env.step``).

        obs[k] (N, *shape_k); actions, mu, sigma (N, A); log_probs, values (N,); weights (N,) in {0, 1}, 0 where
        the env was not driven by these actions (the losses skip it), all 1 when omitted.
        Extra keys in ``obs`` are ignored."""
        if self.full:
            raise IndexError(f"rollout storage is full ({self.num_steps} steps); call clear()")
        if self._pending:
            raise RuntimeError("add() called twice without add_outcome()")
        t = self.step
        for k, buf in self.obs.items():
            if k not in obs:
                raise KeyError(f"observation {k!r} missing (storage keeps {list(self.obs)})")
            buf[t].copy_(obs[k])
        self.actions[t].copy_(actions)
        self.log_probs[t].copy_(log_probs)
        self.values[t].copy_(values)
        self.mu[t].copy_(mu)
        self.sigma[t].copy_(sigma.expand_as(self.sigma[t]))
        if weights is None:
            self.weights[t].fill_(1.0)
        else:
            self.weights[t].copy_(weights)
        self._pending = True

    def add_outcome(self, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Write rewards (N,) and dones (N,) of step ``self.step`` and advance the step."""
        if not self._pending:
            raise RuntimeError("add_outcome() without a preceding add()")
        t = self.step
        self.rewards[t].copy_(rewards)
        self.dones[t].copy_(dones)
        self._pending = False
        self.step += 1

    def compute_returns(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        """Fill ``advantages`` and ``returns`` by GAE; last_values (N,) de-normalised."""
        if not self.full:
            raise RuntimeError(f"rollout has {self.step} of {self.num_steps} steps")
        _, returns = compute_gae(
            self.rewards, self.values, self.dones, last_values, gamma, lam, advantages_out=self.advantages
        )
        self.returns.copy_(returns)

    def flat(self, x: torch.Tensor) -> torch.Tensor:
        """View (T, N, ...) as (T*N, ...)."""
        return x.reshape(self.batch_size, *x.shape[2:])

    def minibatches(self, num_minibatches: int, generator: torch.Generator | None = None) -> Iterator[Minibatch]:
        """One epoch: a fresh random permutation of the T*N transitions split into
        ``num_minibatches`` equal parts; every transition is yielded exactly once.

        Raises ValueError if ``num_minibatches`` does not divide T*N."""
        total = self.batch_size
        if num_minibatches < 1 or total % num_minibatches != 0:
            raise ValueError(
                f"num_minibatches={num_minibatches} must divide horizon*num_envs = "
                f"{self.num_steps}*{self.num_envs} = {total}"
            )
        size = total // num_minibatches
        perm = torch.randperm(total, generator=generator, device=self.device)
        flat_obs = {k: self.flat(v) for k, v in self.obs.items()}
        flat = [
            self.flat(x)
            for x in (
                self.actions, self.log_probs, self.values, self.returns, self.advantages, self.mu, self.sigma,
                self.weights,
            )
        ]  # fmt: skip
        for i in range(num_minibatches):
            idx = perm[i * size : (i + 1) * size]
            a, lp, v, r, adv, mu, sg, w = (x[idx] for x in flat)
            yield Minibatch({k: o[idx] for k, o in flat_obs.items()}, a, lp, v, r, adv, mu, sg, w, idx)
