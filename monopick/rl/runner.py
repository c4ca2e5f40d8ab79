"""Rollout collection against the environment contract (see ppo.py), on the device.

:func:`collect_rollout` fills a :class:`RolloutStorage` with ``horizon`` steps of all N
envs and computes GAE; per step::

    out = learner.act(obs)                               # raw actions, log-prob, V(o_t), mu, sigma
    a, w = out.actions.clamp(-1, 1), 1                   # with expert starts: the expert's action, w = 0
    storage.add(obs, ..., w)                             # before step: env buffers may be reused
    obs, r, term, trunc, info = env.step(a)
    r = r + gamma * V(o_t) * (trunc & ~term)             # time-out bootstrap (cfg.value_bootstrap)
    storage.add_outcome(r, term | trunc)
    obs = warp.observe(obs, term | trunc)                # with episode warps (UpdateConfig.episode_*)

then ``storage.compute_returns(learner.value(obs), gamma, lambda)``.
:class:`EpisodeStats` keeps episode returns, lengths and success (= terminated) counts on
the device and reads them back once per :meth:`EpisodeStats.pop`. :class:`Runner` ties
env, learner, PPO update, storage and statistics into ``train_iteration()``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import torch

from ..sim.buffers import PHASE_FLAGS
from .augment import EpisodeWarp
from .config import ConfigError
from .learner import Learner
from .ppo import PPO
from .starts import ExpertStarts, Teacher
from .storage import RolloutStorage, bootstrap_timeouts

__all__ = ["collect_rollout", "EpisodeStats", "Runner"]

Obs = Mapping[str, torch.Tensor]


class EpisodeStats:
    """On-device episode bookkeeping for N envs (raw rewards, without the bootstrap)."""

    def __init__(self, num_envs: int, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        self.episode_return = torch.zeros(num_envs, dtype=torch.float64, device=self.device)
        self.episode_length = torch.zeros(num_envs, dtype=torch.float64, device=self.device)
        # episodes, sum of returns, sum of lengths, successes, sum of step rewards, steps
        self._sums = torch.zeros(6, dtype=torch.float64, device=self.device)
        self._extra = {
            name: torch.zeros((), dtype=torch.float64, device=self.device) for name in self.FLAGS + self.TERMS
        }
        self._faults: dict[str, torch.Tensor] = {}
        # episodes of each start kind (EnvConfig.grasped_starts, stack_starts): how many ended, and their flags
        self._starts = {
            kind: torch.zeros(1 + len(self.FLAGS), dtype=torch.float64, device=self.device) for kind in self.STARTS
        }

    FLAGS = PHASE_FLAGS
    """Per-episode phase flags of ``info`` averaged over finished episodes (``*_rate``)."""
    TERMS = ("r_dis", "r_lif", "r_ali", "r_sta")
    """Per-step reward terms of ``info`` averaged over steps."""
    STARTS = ("grasped_start", "stack_start")
    """Curriculum starts, whose episodes are kept out of the task's means and counted apart: ``grasped_start`` the
    cube closed in the gripper at the start pose (``EnvConfig.grasped_starts``), ``stack_start`` at the stack pose
    (``EnvConfig.stack_starts``)."""
    FAULTS = ("physics_resets", "nonfinite_actions", "solver_overflow")
    """Faults ``info`` counts over each world's life: the totals over the worlds (for ``solver_overflow``, the
    worlds with any overflow bit), as of the last step seen."""

    def update(
        self,
        reward: torch.Tensor,
        terminated: torch.Tensor,
        truncated: torch.Tensor,
        info: Mapping[str, torch.Tensor] | None = None,
        counted: torch.Tensor | None = None,
    ) -> None:
        """Account one step: reward float (N,), terminated / truncated bool (N,); ``info`` entries named in
        :attr:`FLAGS` / :attr:`TERMS`, where present, feed the rates and term means. ``counted`` bool (N,): only
        these envs' steps and finished episodes enter the means (all when omitted). Episodes that began with the
        cube in the gripper (``info["start_grasped"]``, a stack start too) never enter them: their rates are kept
        apart by :attr:`STARTS` (``grasped_start_*``, ``stack_start_*`` in :meth:`pop`), over the ``counted`` ones
        alone too (an expert start that began grasped is the expert's episode, not PPO's)."""
        ended = terminated | truncated
        if info is not None and "start_grasped" in info:
            began_grasped = info["start_grasped"]
            began_stacked = info.get("start_stacked", torch.zeros_like(began_grasped))
            kinds = {"grasped_start": began_grasped & ~began_stacked, "stack_start": began_stacked}
            for kind, began in kinds.items():
                finished = ended & began if counted is None else ended & began & counted
                finished = finished.to(torch.float64)
                flags = [(info[k].to(torch.float64) * finished).sum() for k in self.FLAGS if k in info]
                if len(flags) == len(self.FLAGS):
                    self._starts[kind] += torch.stack([finished.sum(), *flags])
            counted = ~began_grasped if counted is None else counted & ~began_grasped
        if counted is not None:
            terminated, truncated = terminated & counted, truncated & counted
        weight = torch.ones_like(reward, dtype=torch.float64) if counted is None else counted.to(torch.float64)
        done_now = (terminated | truncated).to(torch.float64)
        for name in self.FLAGS:
            if info is not None and name in info:
                self._extra[name] += (info[name].to(torch.float64) * done_now).sum()
        for name in self.TERMS:
            if info is not None and name in info:
                self._extra[name] += (info[name].to(torch.float64) * weight).sum()
        if info is not None:
            self._faults = {name: info[name] for name in self.FAULTS if name in info}  # the env's own counters
        r = reward.to(torch.float64)
        self.episode_return += r
        self.episode_length += 1.0
        d = done_now
        self._sums += torch.stack(
            [
                d.sum(),
                (self.episode_return * d).sum(),
                (self.episode_length * d).sum(),
                terminated.to(torch.float64).sum(),
                (r * weight).sum(),
                weight.sum(),
            ]
        )
        self.episode_return.masked_fill_(ended, 0.0)
        self.episode_length.masked_fill_(ended, 0.0)

    def state_dict(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The running episodes' (return, length), float64 (N,) each: a resumed run needs them so that the
        episodes under way at the checkpoint count their whole return and length."""
        return self.episode_return, self.episode_length

    def load_state_dict(self, state: Sequence[torch.Tensor]) -> None:
        self.episode_return.copy_(state[0])
        self.episode_length.copy_(state[1])

    def pop(self) -> dict[str, float]:
        """Means since the last pop (one host sync) and reset the sums.

        Keys: episodes, episode_return, episode_length, success_rate (NaN without
        finished episodes), reward_mean (mean per-step reward), ``<flag>_rate`` for each
        of :attr:`FLAGS`, the per-step mean of each of :attr:`TERMS`, the totals of :attr:`FAULTS` (where the env
        reports them) and ``<start>_<flag>_rate`` over the episodes of each of :attr:`STARTS`."""
        faults = [(v != 0) if k == "solver_overflow" else v for k, v in self._faults.items()]
        extra = torch.stack([self._extra[k] for k in self.FLAGS + self.TERMS] + [f.sum().double() for f in faults])
        values = torch.cat([self._sums, extra]).tolist()
        starts = {kind: counts.tolist() for kind, counts in self._starts.items()}
        for counts in self._starts.values():
            counts.zero_()
        fault_totals = dict(zip(self._faults, values[6 + len(self.FLAGS) + len(self.TERMS) :], strict=True))
        n, ret, length, succ, rsum, steps = values[:6]
        flags = values[6 : 6 + len(self.FLAGS)]
        terms = values[6 + len(self.FLAGS) : 6 + len(self.FLAGS) + len(self.TERMS)]
        self._sums.zero_()
        for value in self._extra.values():
            value.zero_()
        nan = float("nan")
        out = {
            "episodes": n,
            "episode_return": ret / n if n else nan,
            "episode_length": length / n if n else nan,
            "success_rate": succ / n if n else nan,
            "reward_mean": rsum / steps if steps else nan,
        }
        out.update({f"{k}_rate": (v / n if n else nan) for k, v in zip(self.FLAGS, flags, strict=True)})
        out.update({k: (v / steps if steps else nan) for k, v in zip(self.TERMS, terms, strict=True)})
        out.update(fault_totals)
        for kind, (started, *started_flags) in starts.items():
            out.update(
                {
                    f"{kind}_{k}_rate": (v / started if started else nan)
                    for k, v in zip(self.FLAGS, started_flags, strict=True)
                }
            )
        return out


def collect_rollout(
    env: Any,
    learner: Learner,
    storage: RolloutStorage,
    obs: Obs,
    stats: EpisodeStats | None = None,
    starts: ExpertStarts | None = None,
    warp: EpisodeWarp | None = None,
) -> Obs:
    """Fill ``storage`` (cleared first) with ``storage.num_steps`` steps from ``obs`` on
    and compute advantages/returns. Returns the observation after the last step (feed it
    to the next call). With ``starts``, the expert drives the envs it says (weight 0) and
    ``stats`` counts only the episodes it did not start. With ``warp``, each step's new
    observation is warped as its episode draws (``obs`` itself already is). No host sync happens here."""
    cfg = learner.cfg.ppo
    storage.clear()
    for _ in range(storage.num_steps):
        out = learner.act(obs)
        actions, weights = out.actions.clamp(-1.0, 1.0), None
        if starts is not None:
            actions, weights = starts.choose(obs, actions)
        storage.add(obs, out.actions, out.log_prob, out.value, out.mu, out.sigma, weights)
        obs, reward, terminated, truncated, info = env.step(actions)
        terminated = terminated.bool()
        truncated = truncated.bool()
        if stats is not None:
            stats.update(reward, terminated, truncated, info, None if starts is None else ~starts.aided)
        if starts is not None:
            starts.advance(terminated | truncated)
        if cfg.value_bootstrap:
            reward = bootstrap_timeouts(reward, out.value, terminated, truncated, cfg.gamma)
        storage.add_outcome(reward, terminated | truncated)
        if warp is not None:
            obs = warp.observe(obs, terminated | truncated)
    storage.compute_returns(learner.value(obs), cfg.gamma, cfg.gae_lambda)
    return obs


class Runner:
    """env + :class:`Learner` trained by :class:`PPO` + storage + episode statistics.

    ``runner.train_iteration()`` collects one rollout, runs one update and returns the
    learner metrics merged with ``episode/*`` statistics and ``time/*`` throughput.
    ``expert``: the teacher of ``cfg.starts.expert_starts`` (:mod:`.starts`), required when that is > 0."""

    def __init__(self, env: Any, learner: Learner, expert: Teacher | None = None) -> None:
        self.env = env
        self.learner = learner
        self.ppo = PPO(learner, env.num_envs)
        self.storage = self.ppo.make_storage()
        self.stats = EpisodeStats(env.num_envs, learner.device)
        self.obs: Obs | None = None
        self.env_steps = 0
        cfg = learner.cfg
        self.warp = EpisodeWarp(env.num_envs, cfg.update.episode_warp, cfg.seed * 2 + 5, learner.device)
        self.starts: ExpertStarts | None = None
        if cfg.starts.expert_starts > 0:
            if expert is None:
                raise ConfigError(f"expert_starts={cfg.starts.expert_starts} needs an expert to drive the starts")
            self.starts = ExpertStarts(
                expert, env.num_envs, cfg.starts.expert_starts, cfg.starts.expert_start_steps, cfg.seed, learner.device
            )

    def reset(self) -> None:
        """``env.reset()`` and keep the observation; every env starts an episode."""
        self.obs = self.warp.observe(self.env.reset(), None)
        if self.starts is not None:
            self.starts.begin(torch.ones(self.env.num_envs, dtype=torch.bool, device=self.learner.device))

    def state_dict(self) -> dict[str, Any]:
        """The expert starts' state and the running episodes' statistics (the learner and the env checkpoint
        themselves)."""
        return {
            "starts": self.starts.state_dict() if self.starts is not None else None,
            "stats": self.stats.state_dict(),
            "episode_warp": self.warp.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if (state.get("starts") is None) != (self.starts is None):
            raise ValueError("the checkpoint's expert starts do not match this run's expert_starts setting")
        if self.starts is not None:
            self.starts.load_state_dict(state["starts"])
        if "stats" in state:  # checkpoints from before it was saved resume with the running episodes at zero
            self.stats.load_state_dict(state["stats"])
        if "episode_warp" in state:  # saved before the warps existed: none held
            self.warp.load_state_dict(state["episode_warp"])

    def restore_obs(self, obs: Obs) -> None:
        """Keep the observation of an env restored from a checkpoint, warped as its episodes already draw."""
        self.obs = self.warp.apply(obs)

    def train_iteration(self) -> dict[str, float]:
        """One rollout + one update; returns metrics (floats)."""
        if self.obs is None:
            self.reset()
        assert self.obs is not None
        t0 = time.perf_counter()
        self.obs = collect_rollout(self.env, self.learner, self.storage, self.obs, self.stats, self.starts, self.warp)
        if self.learner.device.type == "cuda":
            torch.cuda.synchronize(self.learner.device)
        t1 = time.perf_counter()
        metrics = self.ppo.update(self.storage)  # ends with a host sync
        t2 = time.perf_counter()
        self.env_steps += self.storage.batch_size
        out = dict(metrics)
        out.update({f"episode/{k}": v for k, v in self.stats.pop().items()})
        out["time/collect_s"] = t1 - t0
        out["time/update_s"] = t2 - t1
        out["time/steps_per_s"] = self.storage.batch_size / max(t2 - t0, 1e-9)
        out["env_steps"] = float(self.env_steps)
        return out
