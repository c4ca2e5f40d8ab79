"""Actor-critic networks (pure torch).

Inputs (dict of tensors, batch B):

    obs["rgb"]    uint8   (B, 3, H, W)  eye-in-hand image, H == W >= 32; scaled to [0, 1]
                                         by /255 (no per-pixel normalisation); a larger one (rendered with a
                                         margin) is read at its centre H x W
    obs["cpe"]    float32 (B, 3)        grip-site position [m] (running-mean/std normalised)
    obs["state"]  float32 (B, K)        privileged state (running-mean/std normalised)

Outputs: ``mu`` (B, A) action mean (unsquashed; the bounds loss keeps it near [-1, 1]),
``value`` (B,) *normalised* value when value normalisation is on (see ppo.py), and the
learned state-independent ``log_std`` (A,).

Architectures (``PPOConfig.obs_mode`` / ``PPOConfig.network``):

* ``pixels`` + ``paper`` -- the paper's two-branch network, separately for actor and
  critic: image -> 4 x [conv 3x3 (8, 16, 32, 64 ch, padding 1) -> max-pool 2x2 -> ELU] ->
  FC 768 -> ELU; cpe -> FC 256 -> ELU; concat -> 512-256-128-64 (ELU) -> head.
  (pool-then-ELU equals ELU-then-pool, ELU is monotonic, and is 4x cheaper.)
* ``pixels`` + ``fast`` -- 4 x [conv 3x3 stride 2 (16, 32, 64, 64 ch) -> ELU] -> FC 256,
  cpe -> FC 128, concat -> 256-128-64; the CNN encoder (convs + image FC) is *shared*
  by actor and critic (computed once per forward); the rest is separate.
* ``state`` -- MLP 256-128-64 (ELU) on obs["state"], separately for actor and critic.
* ``asymmetric_critic`` -- pixels actor as above, ``state`` MLP critic.

The flatten size of the CNN is found by a dummy forward at construction, so any image
size >= 32 works. Weights get orthogonal init (gain sqrt 2; mean head 0.01; value head
1) from a generator seeded with ``seed``, built on the CPU and then moved, so the
initial parameters are the same on every device.

``fast`` is the cheap option when the CNN, not the simulator, is the bottleneck (``python -m benchmarks.networks``
times the presets; ``benchmarks/RESULTS.md`` keeps the figures). The default stays ``paper``, the paper's
architecture.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace

import torch
from torch import nn

from .augment import centre_crop
from .config import ModelConfig
from .normalize import RunningMeanStd

__all__ = ["CnnPreset", "PRESETS", "STATE_HIDDEN", "ConvEncoder", "ActorCritic"]

Obs = Mapping[str, torch.Tensor]


@dataclass(frozen=True)
class CnnPreset:
    """Two-branch network shape. ``convs`` rows are (out_channels, kernel, stride, padding)."""

    convs: tuple[tuple[int, int, int, int], ...]
    max_pool: bool
    image_fc: int
    lowdim_fc: int
    head: tuple[int, ...]
    share_encoder: bool
    keypoints: bool = False
    """Read the last conv map by a spatial softmax (each channel's expected image position and mean activation)
    instead of flattening it: sub-cell positions from a coarse map, for the last centimetres of a grasp."""
    relative: bool = False
    """With ``keypoints``: pass on only the keypoints' pairwise offsets (and mean activations), not where they lie
    on the image, so that a move of the whole image (a turned camera mount) leaves the features as they were and
    where the cube lies is read against what moves with the camera (the finger at the image's bottom)."""
    activations: bool = True
    """With ``keypoints``: pass on each channel's mean activation too (whether its feature is in view at all);
    without them, what the image holds reaches the head only through where its features lie."""


PRESETS: dict[str, CnnPreset] = {
    "paper": CnnPreset(
        convs=((8, 3, 1, 1), (16, 3, 1, 1), (32, 3, 1, 1), (64, 3, 1, 1)),
        max_pool=True,
        image_fc=768,
        lowdim_fc=256,
        head=(512, 256, 128, 64),
        share_encoder=False,
    ),
    "fast": CnnPreset(
        convs=((16, 3, 2, 1), (32, 3, 2, 1), (64, 3, 2, 1), (64, 3, 2, 1)),
        max_pool=False,
        image_fc=256,
        lowdim_fc=128,
        head=(256, 128, 64),
        share_encoder=True,
    ),
    "keypoints": CnnPreset(
        convs=((16, 3, 2, 1), (32, 3, 2, 1), (32, 3, 1, 1)),
        max_pool=False,
        image_fc=256,
        lowdim_fc=128,
        head=(256, 128, 64),
        share_encoder=True,
        keypoints=True,
    ),
}
PRESETS["relkeypoints"] = replace(PRESETS["keypoints"], relative=True)
PRESETS["reloffsets"] = replace(PRESETS["relkeypoints"], activations=False)

STATE_HIDDEN: tuple[int, ...] = (256, 128, 64)
"""Hidden sizes of the state-mode MLP."""

MIN_IMAGE_SIZE = 32


def _mlp(in_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ELU()]
        in_dim = h
    return nn.Sequential(*layers)


class SpatialSoftmax(nn.Module):
    """Feature map (B, C, h, w) -> (B, 3C): per channel the softmax-weighted mean x and y in [-1, 1] (image left /
    top is -1) and the channel's mean activation (whether the feature is there at all).

    ``relative``: (B, C (C - 1) + C) instead, the x and y of every keypoint ``j`` minus every ``i < j`` and the
    mean activations: unchanged when the whole map moves (as long as no feature leaves it). ``activations=False``
    leaves the mean activations out (the last C columns)."""

    def __init__(self, relative: bool = False, activations: bool = True) -> None:
        super().__init__()
        self.relative = relative
        self.activations = activations

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        weights = torch.softmax(x.reshape(b, c, h * w).float(), dim=-1).view(b, c, h, w)
        xs = torch.linspace(-1.0, 1.0, w, device=x.device)
        ys = torch.linspace(-1.0, 1.0, h, device=x.device)
        mean_x = (weights.sum(2) * xs).sum(-1)
        mean_y = (weights.sum(3) * ys).sum(-1)
        if self.relative:
            first, second = torch.triu_indices(c, c, offset=1, device=x.device)
            mean_x = mean_x[:, second] - mean_x[:, first]
            mean_y = mean_y[:, second] - mean_y[:, first]
        return torch.cat([mean_x, mean_y, x.mean((2, 3))] if self.activations else [mean_x, mean_y], dim=1)


class ConvEncoder(nn.Module):
    """uint8 image (B, C, H, W) -> features (B, preset.image_fc); C = 3 x stacked frames."""

    def __init__(self, preset: CnnPreset, image_size: int, channels_last: bool = False, channels: int = 3) -> None:
        super().__init__()
        if image_size < MIN_IMAGE_SIZE:
            raise ValueError(f"image_size must be >= {MIN_IMAGE_SIZE}, got {image_size}")
        layers: list[nn.Module] = []
        in_ch = channels
        for out_ch, k, s, p in preset.convs:
            layers.append(nn.Conv2d(in_ch, out_ch, kernel_size=k, stride=s, padding=p))
            if preset.max_pool:
                layers.append(nn.MaxPool2d(2))
            layers.append(nn.ELU())
            in_ch = out_ch
        layers.append(SpatialSoftmax(preset.relative, preset.activations) if preset.keypoints else nn.Flatten())
        self.convs = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self.convs(torch.zeros(1, channels, image_size, image_size)).shape[1]
        self.flat_dim = int(flat)
        self.fc = nn.Sequential(nn.Linear(self.flat_dim, preset.image_fc), nn.ELU())
        self.out_dim = preset.image_fc
        self.image_size = image_size
        self.channels_last = channels_last

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """``rgb`` (B, C, S, S) with S >= ``image_size``: a larger image (rendered with ``EnvConfig.image_margin``)
        is read at its centre ``image_size`` square, the image rendered without the margin."""
        rgb = centre_crop(rgb, self.image_size)
        fmt = torch.channels_last if self.channels_last else torch.contiguous_format
        x = rgb.to(dtype=torch.float32, memory_format=fmt)
        x = x.mul_(1.0 / 255.0) if rgb.dtype == torch.uint8 else x * (1.0 / 255.0)
        return self.fc(self.convs(x))


class _TwoBranchTrunk(nn.Module):
    """(image features, low-dim input) -> head features (B, head[-1])."""

    def __init__(self, image_dim: int, lowdim_dim: int, preset: CnnPreset) -> None:
        super().__init__()
        self.lowdim = nn.Sequential(nn.Linear(lowdim_dim, preset.lowdim_fc), nn.ELU())
        self.head = _mlp(image_dim + preset.lowdim_fc, preset.head)
        self.out_dim = preset.head[-1]

    def forward(self, image_features: torch.Tensor, lowdim: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([image_features, self.lowdim(lowdim)], dim=-1))


class ActorCritic(nn.Module):
    """Gaussian actor and value critic with their input normalisers.

    Args:
        cfg: the networks' inputs and shape.
        action_dim: A.
        image_size: H (== W) of obs["rgb"]; needed in pixels mode.
        state_dim: K of obs["state"]; needed in state mode / with an asymmetric critic.
        cpe_dim: width of obs["cpe"] (3).
        seed: seeds the initial weights.

    Attributes:
        actor_keys / critic_keys / obs_keys: obs entries each part reads.
        normalizers: ``ModuleDict`` of :class:`RunningMeanStd` for the low-dim keys
            (empty when ``normalize_input`` is off).
        log_std: (A,) learned log standard deviation (:meth:`action_log_std` is the one the actor samples with).
    """

    def __init__(
        self,
        cfg: ModelConfig,
        action_dim: int,
        image_size: int | None = None,
        state_dim: int | None = None,
        cpe_dim: int = 3,
        seed: int = 0,
    ) -> None:
        super().__init__()
        # layer constructors draw default inits from the global RNG: keep it untouched
        # (the real init below uses a generator seeded with ``seed``)
        with torch.random.fork_rng(devices=[]):
            self._build(cfg, action_dim, image_size, state_dim, cpe_dim, seed)

    def _build(
        self, cfg: ModelConfig, action_dim: int, image_size: int | None, state_dim: int | None, cpe_dim: int, seed: int
    ) -> None:
        self.cfg = cfg
        self.action_dim = int(action_dim)
        pixels = cfg.obs_mode == "pixels"
        state_critic = cfg.obs_mode == "state" or cfg.asymmetric_critic
        if pixels and image_size is None:
            raise ValueError("pixels mode needs image_size")
        if (cfg.obs_mode == "state" or cfg.asymmetric_critic) and not state_dim:
            raise ValueError("state mode / asymmetric critic needs state_dim > 0")

        self.actor_keys: tuple[str, ...] = ("rgb", "cpe") if pixels else ("state",)
        self.critic_keys: tuple[str, ...] = ("state",) if state_critic else ("rgb", "cpe")
        self.obs_keys: tuple[str, ...] = tuple(dict.fromkeys(self.actor_keys + self.critic_keys))
        self.image_size = image_size
        self.state_dim = state_dim
        self.cpe_dim = cpe_dim

        self.shared_encoder = False
        self.actor_encoder: ConvEncoder | None = None
        self.critic_encoder: ConvEncoder | None = None
        if pixels:
            preset = PRESETS[cfg.network]
            assert image_size is not None
            self.actor_encoder = ConvEncoder(preset, image_size, cfg.channels_last, 3 * cfg.frame_stack)
            self.actor_trunk: nn.Module = _TwoBranchTrunk(self.actor_encoder.out_dim, cpe_dim, preset)
            feat = preset.head[-1]
        else:
            assert state_dim is not None
            self.actor_trunk = _mlp(state_dim, STATE_HIDDEN)
            feat = STATE_HIDDEN[-1]
        if state_critic:
            assert state_dim is not None
            self.critic_trunk: nn.Module = _mlp(state_dim, STATE_HIDDEN)
            cfeat = STATE_HIDDEN[-1]
        else:
            preset = PRESETS[cfg.network]
            assert image_size is not None and self.actor_encoder is not None
            self.shared_encoder = preset.share_encoder
            if not self.shared_encoder:
                self.critic_encoder = ConvEncoder(preset, image_size, cfg.channels_last, 3 * cfg.frame_stack)
            self.critic_trunk = _TwoBranchTrunk(self.actor_encoder.out_dim, cpe_dim, preset)
            cfeat = preset.head[-1]
        self.mu = nn.Linear(feat, self.action_dim)
        self.value = nn.Linear(cfeat, 1)
        self.log_std = nn.Parameter(torch.full((self.action_dim,), float(cfg.init_log_std)))
        floor = torch.full((self.action_dim,), -math.inf)
        if cfg.gripper_std_floor > 0.0:
            floor[-1] = math.log(cfg.gripper_std_floor)
        self.register_buffer("log_std_floor", floor, persistent=False)

        lowdim = {"cpe": cpe_dim, "state": state_dim}
        self.normalizers = nn.ModuleDict(
            {k: RunningMeanStd((int(lowdim[k]),)) for k in self.obs_keys if k != "rgb"} if cfg.normalize_input else {}
        )
        self._init_weights(seed)
        if cfg.channels_last:
            self.to(memory_format=torch.channels_last)

    # ------------------------------------------------------------------ init
    def _init_weights(self, seed: int) -> None:
        gen = torch.Generator(device="cpu").manual_seed(int(seed))
        with torch.no_grad():
            for module in self.modules():
                if isinstance(module, (nn.Linear, nn.Conv2d)):
                    gain = math.sqrt(2.0)
                    if module is self.mu:
                        gain = 0.01
                    elif module is self.value:
                        gain = 1.0
                    nn.init.orthogonal_(module.weight, gain=gain, generator=gen)
                    if module.bias is not None:
                        module.bias.zero_()

    def action_log_std(self) -> torch.Tensor:
        """(A,) log standard deviation of the actor's Gaussian: ``log_std``, the gripper's raised to
        ``ModelConfig.gripper_std_floor`` (no gradient below it)."""
        return torch.maximum(self.log_std, self.log_std_floor)

    # ------------------------------------------------------------ parameters
    def _encoders(self) -> list[nn.Module]:
        return [m for m in (self.actor_encoder, self.critic_encoder) if m is not None]

    def actor_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters of the actor path (encoder, trunk, mean head, log_std)."""
        mods = [self.actor_trunk, self.mu] + ([self.actor_encoder] if self.actor_encoder else [])
        for m in mods:
            yield from m.parameters()
        yield self.log_std

    def critic_parameters(self) -> Iterator[nn.Parameter]:
        """Parameters of the critic path (a shared encoder is included in both)."""
        mods: list[nn.Module] = [self.critic_trunk, self.value]
        if self.critic_encoder is not None:
            mods.append(self.critic_encoder)
        elif self.shared_encoder and self.actor_encoder is not None:
            mods.append(self.actor_encoder)
        for m in mods:
            yield from m.parameters()

    # --------------------------------------------------------- normalisation
    def normalize_obs(self, obs: Obs) -> dict[str, torch.Tensor]:
        """The entries of ``obs`` this network reads, low-dim ones normalised (the actor's alone are enough for
        :meth:`actor_mean`)."""
        out: dict[str, torch.Tensor] = {}
        for k in self.obs_keys:
            if k not in obs and k not in self.actor_keys:
                continue
            x = obs[k]
            if k == "state" and self.state_dim is not None and x.shape[-1] > self.state_dim:
                x = x[..., : self.state_dim]  # trained before the state grew at its end: read its first entries
            if k != "rgb":
                x = x.float()
                if k in self.normalizers:
                    x = self.normalizers[k].normalize(x)
            out[k] = x
        return out

    @torch.no_grad()
    def update_normalizers(self, obs: Obs) -> None:
        """Merge a batch of raw obs (``(*batch, dim)`` per key) into the statistics of the keys ``obs`` holds."""
        for k, rms in self.normalizers.items():
            if k in obs:
                rms.update(obs[k])

    # --------------------------------------------------------------- forward
    def _actor_features(self, obs: Obs, image_features: torch.Tensor | None) -> torch.Tensor:
        if self.actor_encoder is None:
            return self.actor_trunk(obs["state"])
        if image_features is None:
            image_features = self.actor_encoder(obs["rgb"])
        return self.actor_trunk(image_features, obs["cpe"])

    def _critic_features(self, obs: Obs, shared_features: torch.Tensor | None) -> torch.Tensor:
        if "state" in self.critic_keys:
            return self.critic_trunk(obs["state"])
        if self.critic_encoder is not None:
            feats = self.critic_encoder(obs["rgb"])
        else:
            assert self.actor_encoder is not None
            feats = shared_features if shared_features is not None else self.actor_encoder(obs["rgb"])
        return self.critic_trunk(feats, obs["cpe"])

    def actor_mean(self, obs: Obs) -> torch.Tensor:
        """Normalised obs -> action mean ``mu`` (B, A)."""
        return self.mu(self._actor_features(obs, None))

    def critic_value(self, obs: Obs) -> torch.Tensor:
        """Normalised obs -> value (B,) (in the value normaliser's space)."""
        return self.value(self._critic_features(obs, None)).squeeze(-1)

    def forward(self, obs: Obs) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised obs -> (mu (B, A), value (B,)); a shared encoder runs once."""
        shared = None
        if self.shared_encoder and self.actor_encoder is not None:
            shared = self.actor_encoder(obs["rgb"])
        mu = self.mu(self._actor_features(obs, shared))
        value = self.value(self._critic_features(obs, shared)).squeeze(-1)
        return mu, value
