"""Learner settings, one frozen dataclass per concern, and their flat command-line flags.

:class:`TrainConfig` gathers :class:`ModelConfig` (what the networks read and look like), :class:`UpdateConfig`
(rollout length and gradient steps, shared by PPO and DAgger), :class:`PPOConfig` (PPO's losses, returns and lr
schedule), :class:`ExpertStartsConfig` (PPO's start-state curriculum) and :class:`DaggerConfig` (imitation of the
scripted expert). Every field carries a docstring right under it (CleanRL style), and field names are unique across
the groups, so a config also reads and writes as one flat dict (:meth:`TrainConfig.to_flat`; checkpoints store that).
Defaults follow the paper's rl_games configuration (adaptive-KL learning rate, ``value_coef`` 4, bounds loss ...).

Flags: :func:`add_config_arguments` adds one ``--<prefix><field>`` flag per field to an argparse parser (type and
``Literal`` choices from the hints, help from the docstrings read with :mod:`ast`, bools as ``--x/--no-x``).
tyro does this from dataclasses too, but builds the whole parser itself, with nested ``--ppo.model.frame-stack``
names; ``monopick train`` needs these flags inside its own parser beside env and run flags, under the flat
``--ppo-*`` names that scripts, checkpoints and the resume checks use, with a preset's values as the defaults its
``--help`` shows. That is what the generator here does, in fewer lines than the glue tyro would need.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import textwrap
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = [
    "ConfigError",
    "ModelConfig",
    "UpdateConfig",
    "PPOConfig",
    "ExpertStartsConfig",
    "DaggerConfig",
    "TrainConfig",
    "add_config_arguments",
    "config_from_args",
    "field_help",
]


class ConfigError(ValueError):
    """Raised for an invalid value or an unknown field of a learner config."""


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


@dataclass(frozen=True)
class ModelConfig:
    """The actor-critic networks: their inputs and their shape."""

    obs_mode: Literal["pixels", "state"] = "pixels"
    """'pixels': CNN on obs['rgb'] + FC on obs['cpe'] (the paper); 'state': MLP on obs['state']"""
    network: Literal["paper", "fast", "keypoints", "relkeypoints", "reloffsets"] = "paper"
    """CNN preset for pixels mode: 'paper' (4 conv3x3 + max-pool, FC 768), 'fast' (strided convs, shared encoder),
    'keypoints' (3 convs read by a spatial softmax, shared encoder) or 'relkeypoints' (the same, only the keypoints'
    offsets from each other read: indifferent to a move of the whole image) or 'reloffsets' (those offsets alone,
    without each feature's mean activation)"""
    asymmetric_critic: bool = False
    """pixels mode only: the critic is an MLP on the privileged obs['state'] instead of a copy of the actor's network"""
    channels_last: bool = False
    """run the CNN in channels_last memory format (usually faster on GPUs with tensor cores)"""
    frame_stack: int = 1
    """pixels mode: how many of the latest eye-in-hand images the CNN sees, stacked on channels (1 = the paper)"""
    frame_stride: int = 1
    """pixels mode: steps between stacked images (the CNN sees steps t, t-s, ..., t-(frame_stack-1)s)"""
    init_log_std: float = 0.0
    """initial value of the learned, state-independent log standard deviation of the Gaussian policy"""
    gripper_std_floor: float = 0.0
    """least standard deviation of the gripper action (the Gaussian's last dimension; 0 = none): with one learned
    std for every state PPO shrinks it while carrying, where an open command drops the cube, and then never tries
    letting go at the stack (issue #29); the mean still decides per state"""
    normalize_input: bool = True
    """normalise low-dim inputs (cpe, state) with running mean/std; images are only scaled to [0, 1]"""

    def __post_init__(self) -> None:
        _require(self.frame_stack >= 1, f"frame_stack must be >= 1, got {self.frame_stack}")
        _require(self.frame_stride >= 1, f"frame_stride must be >= 1, got {self.frame_stride}")
        _require(self.gripper_std_floor >= 0.0, f"gripper_std_floor must be >= 0, got {self.gripper_std_floor}")
        _require(
            not self.asymmetric_critic or self.obs_mode == "pixels",
            "asymmetric_critic only makes sense with obs_mode='pixels'",
        )


@dataclass(frozen=True)
class UpdateConfig:
    """How much is collected per iteration and how it is fitted (PPO and DAgger alike)."""

    horizon: int = 32
    """number of environment steps per environment in one rollout (T)"""
    mini_epochs: int = 5
    """number of passes over the rollout per update"""
    num_minibatches: int = 4
    """number of minibatches per pass; must divide horizon * num_envs"""
    lr: float = 5e-4
    """initial Adam learning rate"""
    max_grad_norm: float = 1.0
    """clip the global gradient norm to this value (<= 0 disables)"""
    augment_shift: float = 0.0
    """pixels mode: in the update, shift each image by up to this many pixels along each axis (sub-pixel, edges
    replicated; 0 = off)"""
    augment_rotate_deg: float = 0.0
    """pixels mode: ... rotate each image by up to this many degrees about its centre (0 = off)"""
    augment_zoom: float = 0.0
    """pixels mode: ... zoom each image by a factor in [1 - this, 1 + this] (0 = off)"""
    augment_brightness: float = 0.0
    """pixels mode: ... scale each image's brightness by a factor in [1 - this, 1 + this] (0 = off)"""
    augment_contrast: float = 0.0
    """pixels mode: ... scale each image's contrast about its mean by a factor in [1 - this, 1 + this] (0 = off)"""
    augment_color: float = 0.0
    """pixels mode: ... scale each colour channel by its own factor in [1 - this, 1 + this] (0 = off)"""
    augment_noise: float = 0.0
    """pixels mode: ... add Gaussian noise of this standard deviation, in grey levels of 255 (0 = off)"""
    augment_share: float = 1.0
    """pixels mode: the share of each minibatch's images that are augmented, in (0, 1]; the others are fitted as
    rendered"""
    episode_shift: float = 0.0
    """pixels mode: in the rollouts, shift each episode's images by one draw of up to this many pixels along each
    axis, held for the whole episode: what the policy acts on, and is fitted on (0 = off)"""
    episode_rotate_deg: float = 0.0
    """pixels mode: ... rotate each episode's images by one draw of up to this many degrees (0 = off)"""
    episode_zoom: float = 0.0
    """pixels mode: ... zoom each episode's images by one factor in [1 - this, 1 + this] (0 = off)"""
    episode_share: float = 1.0
    """pixels mode: the chance, in (0, 1], that an episode draws an episode_* warp; the others see the images as
    rendered"""

    def __post_init__(self) -> None:
        for name in ("horizon", "mini_epochs", "num_minibatches"):
            _require(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        _require(self.lr > 0, f"lr must be > 0, got {self.lr}")
        _require(self.augment_shift >= 0, f"augment_shift must be >= 0, got {self.augment_shift}")
        for name in ("augment_rotate_deg", "augment_zoom", "augment_brightness", "augment_contrast", "augment_color",
                     "augment_noise", "episode_shift", "episode_rotate_deg", "episode_zoom"):  # fmt: skip
            _require(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("augment_share", "episode_share"):
            _require(0.0 < getattr(self, name) <= 1.0, f"{name} must be in (0, 1], got {getattr(self, name)}")
        for name in ("augment_zoom", "augment_brightness", "augment_contrast", "augment_color", "episode_zoom"):
            _require(
                getattr(self, name) < 1, f"{name} must be < 1 (a factor in [1 - it, 1 + it]), got {getattr(self, name)}"
            )

    @property
    def augmentation(self) -> Any:
        """The ``augment_*`` strengths as a :class:`monopick.rl.augment.Augmentation` (imported here: this module
        stays free of torch)."""
        from .augment import Augmentation

        return Augmentation(
            shift=self.augment_shift, rotate_deg=self.augment_rotate_deg, zoom=self.augment_zoom,
            brightness=self.augment_brightness, contrast=self.augment_contrast, color=self.augment_color,
            noise=self.augment_noise, share=self.augment_share,
        )  # fmt: skip

    @property
    def episode_warp(self) -> Any:
        """The ``episode_*`` settings as the :class:`monopick.rl.augment.Augmentation` of an
        :class:`monopick.rl.augment.EpisodeWarp`."""
        from .augment import Augmentation

        return Augmentation(
            shift=self.episode_shift, rotate_deg=self.episode_rotate_deg, zoom=self.episode_zoom,
            share=self.episode_share,
        )  # fmt: skip


@dataclass(frozen=True)
class PPOConfig:
    """PPO's returns, losses and learning-rate schedule."""

    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """lambda of generalised advantage estimation"""
    value_bootstrap: bool = True
    """on time-outs add gamma * V(s_t) * truncated to the reward (V of the pre-step observation, rl_games style)"""
    lr_schedule: Literal["adaptive", "fixed"] = "adaptive"
    """'adaptive': KL-adaptive learning rate changed after every minibatch; 'fixed': constant lr"""
    kl_threshold: float = 0.008
    """target KL of the adaptive schedule: lr /= lr_factor if kl > 2*thr, lr *= lr_factor if kl < thr/2"""
    lr_factor: float = 1.5
    """multiplicative step of the adaptive learning-rate schedule"""
    lr_min: float = 1e-6
    """lower clamp of the adaptive learning rate"""
    lr_max: float = 1e-2
    """upper clamp of the adaptive learning rate"""
    clip: float = 0.2
    """PPO ratio clip range epsilon (also the value clip range when clip_value is on)"""
    clip_value: bool = True
    """clip the value prediction to old_value +- clip and take the larger of the two squared errors"""
    value_coef: float = 4.0
    """critic loss coefficient (rl_games critic_coef; the critic loss carries a factor 0.5)"""
    entropy_coef: float = 0.0
    """entropy bonus coefficient"""
    bounds_loss_coef: float = 1e-4
    """coefficient of the penalty on the action mean outside [-soft_bound, soft_bound]"""
    soft_bound: float = 1.1
    """the bounds loss penalises sum((mu - soft_bound)_+^2 + (-soft_bound - mu)_+^2)"""
    normalize_value: bool = True
    """the critic predicts values normalised by running mean/std of the returns"""
    normalize_advantage: bool = True
    """normalise advantages to zero mean, unit std within each minibatch"""

    def __post_init__(self) -> None:
        _require(0.0 < self.gamma <= 1.0, f"gamma must be in (0, 1], got {self.gamma}")
        _require(0.0 <= self.gae_lambda <= 1.0, f"gae_lambda must be in [0, 1], got {self.gae_lambda}")
        _require(
            0.0 < self.lr_min <= self.lr_max,
            f"need 0 < lr_min <= lr_max, got lr_min={self.lr_min}, lr_max={self.lr_max}",
        )
        _require(
            self.kl_threshold > 0 and self.lr_factor > 1.0,
            f"need kl_threshold > 0 and lr_factor > 1, got {self.kl_threshold}, {self.lr_factor}",
        )
        _require(self.clip > 0, f"clip must be > 0, got {self.clip}")


@dataclass(frozen=True)
class ExpertStartsConfig:
    """PPO's start-state curriculum (:mod:`monopick.rl.starts`)."""

    expert_starts: float = 0.0
    """PPO: this share of the episodes begins with the scripted expert driving for a random number of steps (a
    start-state curriculum, monopick.rl.starts); those steps are not trained on, and the success rates count only
    the other episodes. In [0, 1)"""
    expert_start_steps: int = 60
    """PPO: the longest expert start [policy steps]; each one draws its length uniformly from 1 to this"""

    def __post_init__(self) -> None:
        _require(0.0 <= self.expert_starts < 1.0, f"expert_starts must be in [0, 1), got {self.expert_starts}")
        _require(self.expert_start_steps >= 1, f"expert_start_steps must be >= 1, got {self.expert_start_steps}")


@dataclass(frozen=True)
class DaggerConfig:
    """Training the actor by DAgger on the scripted expert instead of PPO (:mod:`monopick.rl.dagger`)."""

    teacher: Literal["none", "expert"] = "none"
    """'expert': train the actor by DAgger on the scripted expert instead of PPO; it regresses the expert's action
    (MSE, mini_epochs x num_minibatches Adam steps per iteration, lr as teacher_lr_decay says) on the states its own
    actions reach"""
    teacher_iterations: int = 40
    """DAgger: the share of steps the expert drives falls linearly from 1 to 0 over this many iterations"""
    teacher_buffer: int = 262144
    """DAgger: the aggregated dataset keeps the latest this many (observation, expert action) pairs"""
    teacher_floor: float = 0.0
    """DAgger: this share of the envs (the first ones) stays driven by the teacher for good, so the dataset keeps
    whole expert episodes (grasp, carry, place) after the student takes over and stops reaching them"""
    teacher_holdout: float = 0.0
    """DAgger: this share of the envs (the last ones) never enters the dataset; they log ``val_loss`` (the imitation
    loss on scenes the actor was never trained on) and, when > 0, the success rates count only them"""
    teacher_warmup: int = 0
    """DAgger: iterations that only collect, the teacher driving every env, before the first regression. The loss
    divides each action's error by that action's label variance over the dataset, and over the first steps after a
    reset the gripper label never changes (its weight is then 1 / teacher_variance_eps): a fine-tune
    (``--init-policy``) sets about one episode's worth, so that its first fits weigh as whole episodes do"""
    teacher_variance_eps: float = 1e-4
    """DAgger: added to each action's label variance before the loss divides that action's error by it. An action the
    expert holds constant (roll and pitch in the paper's task) weighs 1 / eps, so the default pulls an actor that
    meets new images (augmentation, randomised looks) towards exactly 0 there before anything else; about the label
    variance of the moves the expert does make weighs them alike (benchmarks/RESULTS.md, issue #31)"""
    teacher_widen_at: float = 0.0
    """DAgger: a schedule for what the student sees, > 0 to use it: the geometric augmentation (augment_shift,
    augment_rotate_deg, augment_zoom, and the episode_* warps) and the env's appearance draws (EnvConfig.appearance)
    start at none of their ranges and widen by teacher_widen_step of them after each fit at which the student's
    stack rate (the held-out envs' with a holdout; over the episodes of about the last 10 iterations) is at least
    this, and narrow by teacher_widen_step when it is below. 0: full strength from the start. The photometric
    augmentation is not scheduled"""
    teacher_widen_step: float = 0.02
    """DAgger: the share of the full ranges one iteration of teacher_widen_at's schedule adds or removes, in (0, 1]"""
    teacher_lr_decay: int = 0
    """DAgger: the lr falls linearly from lr to teacher_lr_final * lr over this many iterations, then stays there
    (0 = constant lr)"""
    teacher_lr_final: float = 0.1
    """DAgger: the lr at the end of teacher_lr_decay, as a fraction of lr, in (0, 1]"""

    def __post_init__(self) -> None:
        _require(self.teacher_iterations >= 1, f"teacher_iterations must be >= 1, got {self.teacher_iterations}")
        for name in ("teacher_floor", "teacher_holdout"):
            _require(0.0 <= getattr(self, name) < 1.0, f"{name} must be in [0, 1), got {getattr(self, name)}")
        _require(self.teacher_variance_eps > 0, f"teacher_variance_eps must be > 0, got {self.teacher_variance_eps}")
        _require(self.teacher_warmup >= 0, f"teacher_warmup must be >= 0 iterations, got {self.teacher_warmup}")
        widen_at, widen_step = self.teacher_widen_at, self.teacher_widen_step
        _require(0.0 <= widen_at <= 1.0, f"teacher_widen_at must be a stack rate in [0, 1], got {widen_at}")
        _require(0.0 < widen_step <= 1.0, f"teacher_widen_step must be in (0, 1], got {widen_step}")
        _require(self.teacher_lr_decay >= 0, f"teacher_lr_decay must be >= 0 iterations, got {self.teacher_lr_decay}")
        _require(0.0 < self.teacher_lr_final <= 1.0, f"teacher_lr_final must be in (0, 1], got {self.teacher_lr_final}")


GROUPS = {
    "model": ModelConfig,
    "update": UpdateConfig,
    "ppo": PPOConfig,
    "starts": ExpertStartsConfig,
    "dagger": DaggerConfig,
}
"""The groups of :class:`TrainConfig` by attribute name."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a learner is built from: a seed and one config per concern."""

    seed: int = 0
    """seed of the network initialisation, action sampling and minibatch permutations"""
    model: ModelConfig = field(default_factory=ModelConfig)
    update: UpdateConfig = field(default_factory=UpdateConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    starts: ExpertStartsConfig = field(default_factory=ExpertStartsConfig)
    dagger: DaggerConfig = field(default_factory=DaggerConfig)

    def __post_init__(self) -> None:
        _require(
            self.starts.expert_starts == 0 or self.dagger.teacher == "none",
            "expert_starts is a PPO curriculum: it cannot be combined with teacher='expert' (DAgger)",
        )
        _require(
            self.dagger.teacher_widen_at == 0 or self.dagger.teacher == "expert",
            "teacher_widen_at is DAgger's schedule: it needs teacher='expert'",
        )

    def batch_size(self, num_envs: int) -> int:
        """Number of transitions in one rollout: ``horizon * num_envs``."""
        return self.update.horizon * int(num_envs)

    def minibatch_size(self, num_envs: int) -> int:
        """Transitions per minibatch; :class:`ConfigError` unless ``num_minibatches`` divides the batch."""
        batch, parts = self.batch_size(num_envs), self.update.num_minibatches
        _require(
            num_envs >= 1 and batch % parts == 0,
            f"num_minibatches={parts} must divide the batch horizon*num_envs = "
            f"{self.update.horizon}*{num_envs} = {batch}",
        )
        return batch // parts

    def to_flat(self) -> dict[str, Any]:
        """Every field by its (unique) name, groups flattened: plain types, for checkpoints and logs."""
        flat: dict[str, Any] = {"seed": self.seed}
        for group in GROUPS:
            flat.update(dataclasses.asdict(getattr(self, group)))
        return flat

    @classmethod
    def from_flat(cls, values: Mapping[str, Any]) -> TrainConfig:
        """The config whose fields take ``values`` (flat names, as :meth:`to_flat` writes; missing ones default;
        strings are parsed with the field's type). :class:`ConfigError` names unknown fields."""
        return TrainConfig().replace(**values)

    def replace(self, **values: Any) -> TrainConfig:
        """A copy with the flat-named fields replaced (strings parsed with the field's type), validated anew."""
        unknown = sorted(set(values) - set(_FIELDS))
        _require(not unknown, f"unknown learner config field(s) {unknown}; valid fields: {sorted(_FIELDS)}")
        coerced = {name: _coerce(name, value) for name, value in values.items()}
        groups = {
            group: dataclasses.replace(
                getattr(self, group), **{k: v for k, v in coerced.items() if _FIELDS[k] == group}
            )
            for group in GROUPS
        }
        return TrainConfig(seed=coerced.get("seed", self.seed), **groups)


# --------------------------------------------------------------------- fields
def _fields() -> dict[str, str | None]:
    """Flat field name -> its group (``None`` for the top-level seed)."""
    names: dict[str, str | None] = {"seed": None}
    for group, cls in GROUPS.items():
        for f in dataclasses.fields(cls):
            if f.name in names:
                raise RuntimeError(f"learner config field {f.name!r} appears twice")
            names[f.name] = group
    return names


_FIELDS = _fields()


@functools.cache
def _hints() -> dict[str, Any]:
    hints = {"seed": int}
    for cls in GROUPS.values():
        hints.update(typing.get_type_hints(cls))
    return hints


def _iter_fields() -> Iterator[tuple[str, type]]:
    yield "seed", TrainConfig
    for cls in GROUPS.values():
        for f in dataclasses.fields(cls):
            yield f.name, cls


def _choices(hint: Any) -> tuple[Any, ...] | None:
    return typing.get_args(hint) if typing.get_origin(hint) is Literal else None


def _base_type(hint: Any) -> type:
    choices = _choices(hint)
    return type(choices[0]) if choices is not None else hint


def _docstrings(cls: type) -> dict[str, str]:
    """Field name -> the docstring written under it in ``cls``'s body."""
    try:
        body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body  # type: ignore[attr-defined]
    except (OSError, TypeError):  # no source (a frozen app): no help text
        return {}
    return {
        stmt.target.id: " ".join(nxt.value.value.split())
        for stmt, nxt in zip(body, body[1:], strict=False)
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)
        and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)
    }  # fmt: skip


@functools.cache
def field_help() -> dict[str, str]:
    """Flat field name -> its docstring ('' where there is none; a test checks that none is missing)."""
    helps = {name: "" for name in _FIELDS}
    for cls in {cls for _, cls in _iter_fields()}:
        helps.update({k: v for k, v in _docstrings(cls).items() if k in helps})
    return helps


def _coerce(name: str, value: Any) -> Any:
    """``value`` (maybe a command-line string) as field ``name``'s type; :class:`ConfigError` if it is not one."""
    hint = _hints()[name]
    typ = _base_type(hint)
    if isinstance(value, str) and typ is not str:
        text = value.strip().lower()
        try:
            if typ is bool:
                _require(text in ("1", "true", "yes", "on", "0", "false", "no", "off"), f"cannot parse {value!r}")
                value = text in ("1", "true", "yes", "on")
            else:
                value = typ(value)
        except (ValueError, ConfigError) as error:
            raise ConfigError(f"{name}: cannot parse {value!r} as {typ.__name__}") from error
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    _require(
        isinstance(value, typ) and not (typ is int and isinstance(value, bool)),
        f"{name} expects {typ.__name__}, got {value!r}",
    )
    choices = _choices(hint)
    _require(choices is None or value in choices, f"{name}={value!r} is not one of {list(choices or ())}")
    return value


# ---------------------------------------------------------------------- flags
def add_config_arguments(
    parser: argparse.ArgumentParser, defaults: TrainConfig | None = None, prefix: str = ""
) -> argparse.ArgumentParser:
    """Add a ``--<prefix><field>`` flag per field (``-`` for ``_``; dest ``<prefix><field>`` with ``_``), defaults
    from ``defaults`` (or ``TrainConfig()``), help from the field docstrings."""
    flat = (defaults or TrainConfig()).to_flat()
    helps, hints = field_help(), _hints()
    group = parser.add_argument_group("learner (PPO / DAgger)")
    for name in _FIELDS:
        typ, default = _base_type(hints[name]), flat[name]
        flag, dest = "--" + (prefix + name).replace("_", "-"), (prefix + name).replace("-", "_")
        text = f"{helps[name]} (default: {default!r})"
        if typ is bool:
            group.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction, default=default, help=text)
        else:
            choices, metavar = _choices(hints[name]), typ.__name__.upper()
            group.add_argument(flag, dest=dest, type=typ, default=default, choices=choices, help=text, metavar=metavar)
    return parser


def config_from_args(args: argparse.Namespace, prefix: str = "") -> TrainConfig:
    """The :class:`TrainConfig` of a namespace parsed with :func:`add_config_arguments`."""
    return TrainConfig.from_flat({name: getattr(args, (prefix + name).replace("-", "_")) for name in _FIELDS})
