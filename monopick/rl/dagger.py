"""DAgger: train the actor to imitate a teacher on the states the actor's own actions reach.

PPO from scratch needs tens of millions of steps before the first grasp; a scripted expert that reads the privileged
state already stacks every cube. DAgger turns it into a teacher for the eye-in-hand actor, which still sees only
what the paper allows (RGB + CPE; the teacher is not deployed, like an asymmetric critic):

1. roll the envs for ``horizon`` steps; in each step every env is driven by the teacher with probability ``beta``
   and by the actor's mean action otherwise, and the pair (actor's observation, teacher's action) is stored;
2. ``beta`` falls linearly from 1 to 0 over ``teacher_iterations`` iterations, so the dataset soon holds the
   states the actor itself visits, labelled with what the teacher would do there (recoveries included). The first
   ``teacher_floor`` share of the envs stays with the teacher: a student that stops grasping would otherwise stop
   bringing carry and place states into the dataset, and forget them (measured: ``benchmarks/imitation_error.py``);
3. the actor regresses the teacher's action with ``mini_epochs * num_minibatches`` Adam steps on minibatches drawn
   uniformly from the latest ``teacher_buffer`` pairs, at ``lr`` or, with ``teacher_lr_decay``, at an lr that
   falls linearly to ``teacher_lr_final * lr``. The squared error of each action number is divided by that
   number's variance over the dataset plus ``teacher_variance_eps``: the gripper command (+-1) would otherwise drown
   the small pose deltas that decide whether the fingers end up around the cube.

With ``teacher_widen_at``, what the student sees widens as it keeps up: the geometric augmentation (shift, rotation,
zoom of its images, in the fit and the episode warps) and the env's appearance draws start at none of their ranges;
after each fit at which the student's recent stack rate is at least ``teacher_widen_at`` they grow by
``teacher_widen_step`` of the full ranges, and shrink by as much when it is below (a student that has to relearn
where the cube sits in a moved image stops stacking for a while: the schedule waits for it, and backs off, instead
of tearing the pretrained policy down at once).

With ``teacher_warmup``, the first iterations only collect (the teacher drives every env, the held-out ones
too), so that the loss weights of step 3 are the label variances of whole episodes, not of the start pose's.

The last ``teacher_holdout`` share of the envs is a validation set: driven like the other student envs, never
stored. The actor meets the same scenes again and again in its dataset, and on them it grasps far more often than
on fresh ones (measured without a holdout: ``benchmarks/RESULTS.md``), so only held-out envs
give honest success rates and loss during training.

Buffer shapes (C = ``teacher_buffer``): one tensor (C, *shape) per obs entry the actor reads (rgb uint8
(C, 3k, H, W), cpe or state float32), labels float32 (C, A). Everything stays on the env's device; the only host
sync is the metrics read-back at the end of an iteration.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from . import distributed
from .augment import EpisodeWarp, augment_images
from .config import ConfigError
from .learner import Learner
from .runner import EpisodeStats
from .starts import Teacher

Obs = Mapping[str, torch.Tensor]


class DaggerRunner:
    """env + teacher + a :class:`Learner` whose actor is trained by DAgger; the same interface as :class:`Runner`.

    Args:
        env: follows the env contract (``num_envs``, ``device``, ``reset()``, ``step(actions)``).
        learner: its actor is trained (the critic is left alone); ``learner.cfg.dagger`` and ``learner.cfg.update``
            give the settings.
        teacher: ``actions = teacher(obs)`` float32 (N, A) in [-1, 1], called once per env step.
    """

    def __init__(self, env: Any, learner: Learner, teacher: Teacher) -> None:
        cfg = learner.cfg.dagger
        self.env, self.learner, self.teacher = env, learner, teacher
        n = env.num_envs
        self.kept = round(cfg.teacher_floor * n)  # envs 0 .. kept-1 stay with the teacher
        self.held = round(cfg.teacher_holdout * n)  # envs n-held .. n-1 never enter the dataset
        if self.kept + self.held >= n:
            raise ConfigError(
                f"teacher_floor={cfg.teacher_floor} and teacher_holdout={cfg.teacher_holdout} leave none of the "
                f"{n} envs to train the actor on its own states"
            )
        self.trained = n - self.held  # envs 0 .. trained-1 feed the dataset
        self.batch_size = learner.cfg.update.horizon * self.trained  # pairs stored per iteration
        if cfg.teacher_buffer < self.batch_size:
            raise ConfigError(
                f"teacher_buffer={cfg.teacher_buffer} must hold at least one iteration's "
                f"horizon * stored envs = {self.batch_size} pairs"
            )
        spec = {k: v for k, v in learner.obs_spec().items() if k in learner.model.actor_keys}
        capacity, device = cfg.teacher_buffer, learner.device
        self.buffer = {k: torch.zeros((capacity, *s), dtype=dtype, device=device) for k, (s, dtype) in spec.items()}
        self.labels = torch.zeros(capacity, learner.action_dim, device=device)
        self.stored = 0  # pairs written so far; slot of pair i is i % capacity
        self.control_generator = torch.Generator(device=device).manual_seed(learner.cfg.seed * 2 + 3)
        self.warp = EpisodeWarp(n, learner.cfg.update.episode_warp, learner.cfg.seed * 2 + 5, device)
        self.always_teacher = (torch.arange(n, device=device) < self.kept).unsqueeze(1)  # (N, 1) bool
        # Success rates count the student's episodes only; with a holdout, only those on never-trained scenes.
        self.counted = slice(self.trained, n) if self.held else slice(self.kept, n)
        self.stats = EpisodeStats(n - self.counted.start, device)
        self.holdout_square_error = torch.zeros(learner.action_dim, device=device)  # summed over this iteration
        self.obs: Obs | None = None
        self.env_steps = 0
        self._params = list(learner.model.actor_parameters())
        self.widening = 0.0 if cfg.teacher_widen_at > 0 else 1.0
        """Share (0..1) of the scheduled ranges (geometric augmentation, the env's appearance) in use."""
        self._recent = torch.zeros(2, dtype=torch.float64)  # stacks, episodes; decayed by 0.9 per iteration
        self._apply_widening()

    @property
    def filled(self) -> int:
        """Pairs the dataset holds now: those stored, up to ``teacher_buffer``."""
        return min(self.stored, self.labels.shape[0])

    @property
    def warming_up(self) -> bool:
        """The next iteration only collects (``teacher_warmup``), the teacher driving every env."""
        return self.stored < self.learner.cfg.dagger.teacher_warmup * self.batch_size

    @property
    def teacher_share(self) -> float:
        """Probability that the teacher drives a step in the next iteration (``beta``)."""
        if self.warming_up:
            return 1.0
        return max(0.0, 1.0 - self.learner.updates / self.learner.cfg.dagger.teacher_iterations)

    @property
    def lr(self) -> float:
        """Learning rate of the next regression: ``lr``, decayed linearly over ``teacher_lr_decay`` iterations."""
        cfg, lr = self.learner.cfg.dagger, self.learner.cfg.update.lr
        if cfg.teacher_lr_decay == 0:
            return lr
        progress = min(self.learner.updates / cfg.teacher_lr_decay, 1.0)
        return lr * (1.0 - (1.0 - cfg.teacher_lr_final) * progress)

    def reset(self) -> None:
        self.obs = self.warp.observe(self.env.reset(), None)

    def restore_obs(self, obs: Obs) -> None:
        """Keep the observation of an env restored from a checkpoint, warped as its episodes already draw."""
        self.obs = self.warp.apply(obs)

    def _apply_widening(self) -> None:
        self.warp.aug = self.learner.cfg.update.episode_warp.with_geometry_scaled(self.widening)
        if self.learner.cfg.dagger.teacher_widen_at > 0 and getattr(self.env, "appearance", None) is not None:
            self.env.set_appearance_strength(self.widening)

    def _widen(self, episodes: float, stack_rate: float) -> None:
        """One step of the widening schedule from this iteration's counted episodes (summed over the ranks, so
        that every rank widens alike)."""
        cfg = self.learner.cfg.dagger
        counts = [stack_rate * episodes if episodes else 0.0, episodes]
        counts = distributed.all_reduce_sum_(torch.tensor(counts, dtype=torch.float64, device=self.learner.device))
        self._recent = 0.9 * self._recent + counts.cpu()
        if self._recent[1] < 1.0:  # no episode has ended yet
            return
        keeps_up = float(self._recent[0] / self._recent[1]) >= cfg.teacher_widen_at
        step = cfg.teacher_widen_step if keeps_up else -cfg.teacher_widen_step
        self.widening = min(max(self.widening + step, 0.0), 1.0)
        self._apply_widening()

    def _store(self, obs: Obs, labels: torch.Tensor) -> None:
        n = labels.shape[0]
        slots = torch.arange(self.stored, self.stored + n, device=labels.device) % self.labels.shape[0]
        for k, buf in self.buffer.items():
            buf[slots] = obs[k]
        self.labels[slots] = labels
        self.stored += n

    def _collect(self) -> None:
        learner, beta = self.learner, self.teacher_share
        obs = self.obs
        assert obs is not None
        for _ in range(learner.cfg.update.horizon):
            target = self.teacher(dict(obs)).clamp(-1.0, 1.0)
            own = learner.act_deterministic(obs)
            by_teacher = torch.rand(target.shape[0], 1, generator=self.control_generator, device=target.device) < beta
            by_teacher |= self.always_teacher
            # Store before the step: a GPU env overwrites its observation buffers in place.
            self._store({k: v[: self.trained] for k, v in obs.items()}, target[: self.trained])
            if self.held:
                self.holdout_square_error += (own[self.trained :] - target[self.trained :]).square().sum(0)
            obs, reward, terminated, truncated, info = self.env.step(torch.where(by_teacher, target, own))
            n, c = reward.shape[0], self.counted
            counted_info = {name: v[c] for name, v in info.items() if torch.is_tensor(v) and v.shape[:1] == (n,)}
            self.stats.update(reward[c], terminated[c].bool(), truncated[c].bool(), counted_info)
            obs = self.warp.observe(obs, terminated.bool() | truncated.bool())
        self.obs = obs

    def _weights(self) -> torch.Tensor:
        """(A,) what each action's squared error is multiplied by: 1 / (its label variance over the dataset +
        ``teacher_variance_eps``)."""
        variance = self.labels[: self.filled].var(0)
        return 1.0 / (variance + self.learner.cfg.dagger.teacher_variance_eps)

    def _update(self, lr: float) -> tuple[torch.Tensor, torch.Tensor]:
        """The regression at ``lr``; returns its mean loss and the per-action weights (A,) it divided the errors by."""
        learner, cfg, model = self.learner, self.learner.cfg.update, self.learner.model
        filled = self.filled
        newest = torch.arange(self.stored - self.batch_size, self.stored, device=learner.device) % self.labels.shape[0]
        model.update_normalizers({k: buf[newest] for k, buf in self.buffer.items() if k != "rgb"})
        minibatch = self.batch_size // cfg.num_minibatches
        learner.set_lr(lr)
        weights = self._weights()
        losses = []
        generator = learner.minibatch_generator
        augmentation = cfg.augmentation.with_geometry_scaled(self.widening)
        for _ in range(cfg.mini_epochs * cfg.num_minibatches):
            index = torch.randint(filled, (minibatch,), generator=generator, device=learner.device)
            obs = {k: buf[index] for k, buf in self.buffer.items()}
            if "rgb" in obs:
                obs["rgb"] = augment_images(obs["rgb"], augmentation, generator, model.image_size)
            error = model.actor_mean(model.normalize_obs(obs)) - self.labels[index]
            loss = (error.square() * weights).mean()
            learner.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            distributed.average_gradients(self._params)
            if cfg.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(self._params, cfg.max_grad_norm)
            learner.optimizer.step()
            losses.append(loss.detach())
        learner.updates += 1
        return torch.stack(losses).mean(), weights

    def train_iteration(self) -> dict[str, float]:
        """One collection + one regression; metrics as floats (``actor_loss``: the variance-weighted imitation MSE on
        the dataset; ``val_loss``: the same on this iteration's held-out envs, with the dataset's weights, NaN
        without a holdout; those envs are driven as ``teacher_share`` says, so it steps up when the student takes
        over from the teacher, whose states the student errs less on, with or without learning)."""
        if self.obs is None:
            self.reset()
        share, lr, warming_up = self.teacher_share, self.lr, self.warming_up
        t0 = time.perf_counter()
        self._collect()
        if self.learner.device.type == "cuda":
            torch.cuda.synchronize(self.learner.device)
        t1 = time.perf_counter()
        if warming_up:
            loss, weights = torch.full((), float("nan"), device=self.learner.device), self._weights()
        else:
            loss, weights = self._update(lr)
        horizon = self.learner.cfg.update.horizon
        val_loss = (self.holdout_square_error * weights).sum() / max(horizon * self.held * self.learner.action_dim, 1)
        self.holdout_square_error.zero_()
        loss, val_loss = torch.stack([loss, val_loss]).tolist()  # the host sync
        t2 = time.perf_counter()
        steps = horizon * self.env.num_envs
        self.env_steps += steps
        out = {"actor_loss": loss, "lr": lr, "teacher_share": share, "env_steps": float(self.env_steps)}
        out["val_loss"] = val_loss if self.held else float("nan")
        out["widening"] = self.widening  # the share this iteration's fit used
        episode = self.stats.pop()
        out.update({f"episode/{k}": v for k, v in episode.items()})
        if self.learner.cfg.dagger.teacher_widen_at > 0 and not warming_up:
            self._widen(episode["episodes"], episode["stacked_rate"])
        out["time/collect_s"] = t1 - t0
        out["time/update_s"] = t2 - t1
        out["time/steps_per_s"] = steps / max(t2 - t0, 1e-9)
        return out

    def state_dict(self) -> dict[str, Any]:
        """The dataset and the control RNG (the learner and the env checkpoint themselves)."""
        filled = self.filled
        return {
            "stored": self.stored,
            "buffer": {k: buf[:filled] for k, buf in self.buffer.items()},
            "labels": self.labels[:filled],
            "control_generator": self.control_generator.get_state(),
            "stats": self.stats.state_dict(),
            "teacher": self.teacher.state_dict() if hasattr(self.teacher, "state_dict") else None,
            "widening": self.widening,
            "recent_episodes": self._recent.clone(),
            "episode_warp": self.warp.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        filled = state["labels"].shape[0]
        if filled > self.labels.shape[0]:
            raise ValueError(f"checkpoint holds {filled} DAgger pairs, more than teacher_buffer={self.labels.shape[0]}")
        self.stored = int(state["stored"])
        for k, buf in self.buffer.items():
            buf[:filled] = state["buffer"][k].to(buf.device)
        self.labels[:filled] = state["labels"].to(self.labels.device)
        self.control_generator.set_state(torch.as_tensor(state["control_generator"]).cpu())
        self.stats.load_state_dict(state["stats"])
        if state["teacher"] is not None:
            self.teacher.load_state_dict(state["teacher"])
        if "widening" in state:  # saved before the schedule existed: as __init__ set it
            self.widening = float(state["widening"])
            self._recent = torch.as_tensor(state["recent_episodes"], dtype=torch.float64).clone()
            self._apply_widening()
        if "episode_warp" in state:  # saved before the warps existed: none held
            self.warp.load_state_dict(state["episode_warp"])
