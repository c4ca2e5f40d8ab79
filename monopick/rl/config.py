"""PPO hyper-parameters, their command-line flags and override handling.

Every field of :class:`PPOConfig` carries a docstring right under it (CleanRL
style). That docstring is the *only* place the help text lives: :func:`field_help`
parses the class source with :mod:`ast` and :func:`add_config_arguments` turns the
fields into argparse flags (type, default, choices from ``Literal[...]`` hints,
help from the docstring).

Defaults follow the paper's rl_games configuration (adaptive-KL learning rate,
``critic_coef`` 4, bounds loss, value normalisation ...).

Typical use::

    parser = argparse.ArgumentParser()
    add_config_arguments(parser)               # --lr, --horizon, --clip-value/--no-clip-value ...
    cfg = config_from_args(parser.parse_args())
    cfg = apply_overrides(cfg, {"lr": "3e-4"})  # strings are parsed with the field's type
    cfg.minibatch_size(num_envs)               # ValueError unless num_minibatches divides T*N
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import textwrap
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

__all__ = [
    "PPOConfig",
    "ConfigError",
    "field_help",
    "add_config_arguments",
    "config_from_args",
    "config_to_argv",
    "apply_overrides",
]


class ConfigError(ValueError):
    """Raised for an invalid value or an unknown field of :class:`PPOConfig`."""


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters of the PPO learner (network, rollout and optimisation)."""

    # ---------------------------------------------------------------- general
    seed: int = 0
    """seed of the network initialisation, action sampling and minibatch permutations"""
    obs_mode: Literal["pixels", "state"] = "pixels"
    """'pixels': CNN on obs['rgb'] + FC on obs['cpe'] (the paper); 'state': MLP on obs['state']"""
    network: Literal["paper", "fast", "keypoints"] = "paper"
    """CNN preset for pixels mode: 'paper' (4 conv3x3 + max-pool, FC 768), 'fast' (strided convs, shared encoder) or
    'keypoints' (3 convs read by a spatial softmax, shared encoder)"""
    asymmetric_critic: bool = False
    """pixels mode only: the critic is an MLP on the privileged obs['state'] instead of a copy of the actor's network"""
    channels_last: bool = False
    """run the CNN in channels_last memory format (usually faster on GPUs with tensor cores)"""
    frame_stack: int = 1
    """pixels mode: how many of the latest eye-in-hand images the CNN sees, stacked on channels (1 = the paper)"""
    frame_stride: int = 1
    """pixels mode: steps between stacked images (the CNN sees steps t, t-s, ..., t-(frame_stack-1)s)"""
    augment_shift: int = 0
    """pixels mode: in the update, shift each image by up to this many pixels (replicate padding; 0 = off)"""
    init_log_std: float = 0.0
    """initial value of the learned, state-independent log standard deviation of the Gaussian policy"""

    # ---------------------------------------------------------------- rollout
    horizon: int = 32
    """number of environment steps per environment in one rollout (T)"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """lambda of generalised advantage estimation"""
    value_bootstrap: bool = True
    """on time-outs add gamma * V(s_t) * truncated to the reward (V of the pre-step observation, rl_games style)"""

    # ----------------------------------------------------------- optimisation
    mini_epochs: int = 5
    """number of passes over the rollout per update"""
    num_minibatches: int = 4
    """number of minibatches per pass; must divide horizon * num_envs"""
    lr: float = 5e-4
    """initial Adam learning rate"""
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
    max_grad_norm: float = 1.0
    """clip the global gradient norm to this value (<= 0 disables)"""
    normalize_input: bool = True
    """normalise low-dim inputs (cpe, state) with running mean/std; images are only scaled to [0, 1]"""
    normalize_value: bool = True
    """the critic predicts values normalised by running mean/std of the returns"""
    normalize_advantage: bool = True
    """normalise advantages to zero mean, unit std within each minibatch"""

    # -------------------------------------------------------- expert starts (PPO)
    expert_starts: float = 0.0
    """PPO: this share of the episodes begins with the scripted expert driving for a random number of steps (a
    start-state curriculum, monopick.rl.starts); those steps are not trained on, and the success rates count only
    the other episodes. In [0, 1)"""
    expert_start_steps: int = 60
    """PPO: the longest expert start [policy steps]; each one draws its length uniformly from 1 to this"""

    # -------------------------------------------------------- teacher (DAgger)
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
    teacher_lr_decay: int = 0
    """DAgger: the lr falls linearly from lr to teacher_lr_final * lr over this many iterations, then stays there
    (0 = constant lr)"""
    teacher_lr_final: float = 0.1
    """DAgger: the lr at the end of teacher_lr_decay, as a fraction of lr, in (0, 1]"""

    def __post_init__(self) -> None:
        hints = _type_hints()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            choices = _literal_choices(hints[f.name])
            if choices is not None and value not in choices:
                raise ConfigError(f"{f.name}={value!r} is not one of {list(choices)}")
        positive_ints = (
            "horizon",
            "mini_epochs",
            "num_minibatches",
            "frame_stack",
            "frame_stride",
            "teacher_iterations",
            "expert_start_steps",
        )
        if self.expert_starts > 0 and self.teacher != "none":
            raise ConfigError("expert_starts is a PPO curriculum: it cannot be combined with teacher='expert' (DAgger)")
        for name in ("teacher_floor", "teacher_holdout", "expert_starts"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ConfigError(f"{name} must be in [0, 1), got {getattr(self, name)}")
        if self.augment_shift < 0:
            raise ConfigError(f"augment_shift must be >= 0, got {self.augment_shift}")
        if self.teacher_lr_decay < 0:
            raise ConfigError(f"teacher_lr_decay must be >= 0 iterations, got {self.teacher_lr_decay}")
        if not 0.0 < self.teacher_lr_final <= 1.0:
            raise ConfigError(f"teacher_lr_final must be in (0, 1], got {self.teacher_lr_final}")
        for name in positive_ints:
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma must be in (0, 1], got {self.gamma}")
        if not 0.0 <= self.gae_lambda <= 1.0:
            raise ConfigError(f"gae_lambda must be in [0, 1], got {self.gae_lambda}")
        if not 0.0 < self.lr_min <= self.lr_max:
            raise ConfigError(f"need 0 < lr_min <= lr_max, got lr_min={self.lr_min}, lr_max={self.lr_max}")
        if self.lr <= 0:
            raise ConfigError(f"lr must be > 0, got {self.lr}")
        if self.kl_threshold <= 0 or self.lr_factor <= 1.0:
            raise ConfigError(f"need kl_threshold > 0 and lr_factor > 1, got {self.kl_threshold}, {self.lr_factor}")
        if self.clip <= 0:
            raise ConfigError(f"clip must be > 0, got {self.clip}")
        if self.asymmetric_critic and self.obs_mode != "pixels":
            raise ConfigError("asymmetric_critic only makes sense with obs_mode='pixels'")

    def batch_size(self, num_envs: int) -> int:
        """Number of transitions in one rollout: ``horizon * num_envs``."""
        return self.horizon * int(num_envs)

    def minibatch_size(self, num_envs: int) -> int:
        """Transitions per minibatch; raises :class:`ConfigError` (a ValueError) unless
        ``num_minibatches`` divides ``horizon * num_envs``."""
        batch = self.batch_size(num_envs)
        if num_envs < 1 or batch % self.num_minibatches != 0:
            raise ConfigError(
                f"num_minibatches={self.num_minibatches} must divide the batch "
                f"horizon*num_envs = {self.horizon}*{num_envs} = {batch}"
            )
        return batch // self.num_minibatches

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of all fields (for checkpoints and logging)."""
        return dataclasses.asdict(self)


# --------------------------------------------------------------------- helpers
@functools.cache
def _type_hints() -> dict[str, Any]:
    return typing.get_type_hints(PPOConfig)


def _literal_choices(hint: Any) -> tuple[Any, ...] | None:
    if typing.get_origin(hint) is Literal:
        return typing.get_args(hint)
    return None


def _base_type(hint: Any) -> type:
    choices = _literal_choices(hint)
    if choices is not None:
        return type(choices[0])
    if hint in (bool, int, float, str):
        return hint
    raise TypeError(f"unsupported config field type {hint!r}")


@functools.cache
def field_help() -> dict[str, str]:
    """Map field name -> the docstring written under it in the class body (via ``ast``).

    Returns an empty string for a field without docstring (the test-suite checks that
    none is missing)."""
    helps = {f.name: "" for f in dataclasses.fields(PPOConfig)}
    try:
        source = textwrap.dedent(inspect.getsource(PPOConfig))
    except (OSError, TypeError):  # source not available (frozen app): no help text
        return helps
    cls = ast.parse(source).body[0]
    assert isinstance(cls, ast.ClassDef)
    body = cls.body
    for stmt, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            helps[stmt.target.id] = " ".join(nxt.value.value.split())
    return helps


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "y", "on"):
        return True
    if low in ("0", "false", "no", "n", "off"):
        return False
    raise ConfigError(f"cannot parse {text!r} as a bool")


def _coerce(name: str, value: Any) -> Any:
    """Convert ``value`` (possibly a string from a command line) to the field's type."""
    typ = _base_type(_type_hints()[name])
    if isinstance(value, str) and typ is not str:
        try:
            return _parse_bool(value) if typ is bool else typ(value)
        except ValueError as exc:
            raise ConfigError(f"{name}: cannot parse {value!r} as {typ.__name__}") from exc
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if typ is bool and not isinstance(value, bool):
        raise ConfigError(f"{name} expects a bool, got {value!r}")
    if typ is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(f"{name} expects an int, got {value!r}")
    if typ is float and not isinstance(value, float):
        raise ConfigError(f"{name} expects a float, got {value!r}")
    if typ is str and not isinstance(value, str):
        raise ConfigError(f"{name} expects a str, got {value!r}")
    return value


def _flag(name: str, prefix: str) -> str:
    return "--" + prefix + name.replace("_", "-")


def add_config_arguments(
    parser: argparse.ArgumentParser,
    defaults: PPOConfig | None = None,
    prefix: str = "",
) -> argparse.ArgumentParser:
    """Add one flag per :class:`PPOConfig` field to ``parser``.

    ``--horizon 32``, ``--lr 5e-4``, bools as ``--clip-value/--no-clip-value``, ``Literal``
    fields with ``choices``. Defaults come from ``defaults`` (or ``PPOConfig()``), help from
    the field docstrings. The argparse ``dest`` is ``prefix + field`` with '-' -> '_'."""
    defaults = defaults if defaults is not None else PPOConfig()
    helps = field_help()
    hints = _type_hints()
    group = parser.add_argument_group("PPO")
    for f in dataclasses.fields(PPOConfig):
        hint = hints[f.name]
        typ = _base_type(hint)
        default = getattr(defaults, f.name)
        dest = (prefix + f.name).replace("-", "_")
        text = f"{helps[f.name]} (default: {default!r})"
        if typ is bool:
            group.add_argument(
                _flag(f.name, prefix),
                dest=dest,
                action=argparse.BooleanOptionalAction,
                default=default,
                help=text,
            )
        else:
            group.add_argument(
                _flag(f.name, prefix),
                dest=dest,
                type=typ,
                default=default,
                choices=_literal_choices(hint),
                help=text,
                metavar=typ.__name__.upper(),
            )
    return parser


def config_from_args(args: argparse.Namespace, prefix: str = "") -> PPOConfig:
    """Build a :class:`PPOConfig` from a namespace produced by :func:`add_config_arguments`."""
    values = {f.name: getattr(args, (prefix + f.name).replace("-", "_")) for f in dataclasses.fields(PPOConfig)}
    return PPOConfig(**values)


def config_to_argv(cfg: PPOConfig, prefix: str = "") -> list[str]:
    """The command line that :func:`add_config_arguments` parses back into ``cfg``."""
    argv: list[str] = []
    for f in dataclasses.fields(PPOConfig):
        value = getattr(cfg, f.name)
        flag = _flag(f.name, prefix)
        if isinstance(value, bool):
            argv.append(flag if value else "--no-" + prefix + f.name.replace("_", "-"))
        else:
            argv += [flag, repr(value) if isinstance(value, float) else str(value)]
    return argv


def apply_overrides(cfg: PPOConfig, overrides: Mapping[str, Any] | Sequence[str]) -> PPOConfig:
    """Return a copy of ``cfg`` with fields replaced.

    ``overrides`` is a mapping ``{field: value}`` or a list of ``"field=value"`` strings.
    String values are parsed with the field's type (``"1e-3"``, ``"false"``). An unknown
    field raises :class:`ConfigError` naming it and the valid fields; the result is
    validated like any new config."""
    if not isinstance(overrides, Mapping):
        pairs: dict[str, Any] = {}
        for item in overrides:
            if "=" not in item:
                raise ConfigError(f"override {item!r} is not of the form field=value")
            key, value = item.split("=", 1)
            pairs[key.strip().replace("-", "_")] = value
        overrides = pairs
    names = {f.name for f in dataclasses.fields(PPOConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(f"unknown PPOConfig field(s) {unknown}; valid fields: {sorted(names)}")
    values = {k: _coerce(k, v) for k, v in overrides.items()}
    return dataclasses.replace(cfg, **values)
