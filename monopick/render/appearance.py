"""Visual randomisation and held-out perturbations of the eye-in-hand image, drawn per world at every episode start
and applied inside the ray caster's kernels (:mod:`monopick.kernels.look`): light direction and strength, shape
colour tints, sensor noise, zoom (field of view) and the camera's mount offset.

``EnvConfig(appearance="train")`` randomises all of them mildly, for training (``"train_camera"`` its zoom and mount
offset alone; ``EnvConfig.appearance_share`` leaves a share of the episodes plain). The other names are held out:
each pushes one aspect outside the training ranges, for ``monopick eval --perturb NAME``. Off by default
(``"none"``): the benchmark scene renders exactly as without this module. Draws are seeded by the env's seed and
happen on the device, without a host sync; the drawn values, the generator's state and the noise seed are part of
the env's ``state_dict``, so a resumed run renders what an unbroken one would. The named ranges are
:data:`monopick.render.perturbations.PERTURBATIONS`.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp

from .perturbations import ASPECTS, Perturbation, Range
from .raycaster import RayCastCamera


class Appearance:
    """The per-world perturbation arrays of ``spec`` for ``camera``'s views, and their draws.

    Args:
        camera: the env's ray caster (its slots get the tints).
        spec: what to draw.
        num_envs: N.
        seed: seeds every draw.
        device: the env's torch device.
        strength: the first :attr:`strength`.
        share: chance (0..1] that a world's episode draws from ``spec``; the others render the plain scene.
        scaled: the aspects (:data:`~monopick.render.perturbations.ASPECTS`) that :attr:`strength` scales; the others
            are drawn from ``spec``'s whole ranges.
    """

    def __init__(
        self,
        camera: RayCastCamera,
        spec: Perturbation,
        num_envs: int,
        seed: int,
        device: torch.device,
        strength: float = 1.0,
        share: float = 1.0,
        scaled: frozenset[str] = frozenset(ASPECTS),
    ) -> None:
        self.spec, self.n, self.device, self.share, self.scaled = spec, num_envs, device, share, scaled
        self.strength = strength
        """Share (0..1) of each scaled aspect's departure from the plain scene that the next draws keep (a widening
        schedule sets it; 0 draws the plain look, 1 the spec's ranges)."""
        self.generator = torch.Generator(device=device)
        self.reseed(seed)
        self.look = camera.plain_look()
        self.base_to_light = torch.tensor(tuple(camera.to_light), device=device)
        slot_world = np.repeat(np.arange(camera.world_count), np.diff(camera.world_slot_start))
        self.slot_world = torch.as_tensor(slot_world, device=device)
        self.tensors: dict[str, torch.Tensor] = {}
        light = spec.light_elevation_deg or spec.light_scale
        mount = spec.mount_offset_m or spec.mount_angle_deg
        # ViewLook field -> (shape, drawn?): an aspect the spec leaves alone keeps its empty array (off)
        fields = {
            "to_light": ((num_envs, 3), light), "light_scale": ((num_envs,), light), "zoom": ((num_envs,), spec.zoom),
            "mount": ((num_envs, 7), mount), "slot_tint": ((len(slot_world), 3), spec.tint),
            "noise": ((num_envs,), spec.noise),
        }  # fmt: skip
        dtypes = {"to_light": wp.vec3, "mount": wp.transform, "slot_tint": wp.vec3}
        for name, (shape, drawn) in fields.items():
            if drawn is not None:
                self.tensors[name] = torch.zeros(shape, device=device)
                setattr(self.look, name, wp.from_torch(self.tensors[name], dtype=dtypes.get(name, wp.float32)))
        self.draw(torch.ones(num_envs, dtype=torch.bool, device=device))

    def _uniform(self, bounds: Range, *shape: int) -> torch.Tensor:
        lo, hi = bounds
        return lo + (hi - lo) * torch.rand(*shape, generator=self.generator, device=self.device)

    def _sign(self, *shape: int) -> torch.Tensor:
        return torch.randint(0, 2, shape, generator=self.generator, device=self.device) * 2.0 - 1.0

    def _direction(self, n: int) -> torch.Tensor:
        v = torch.randn(n, 3, generator=self.generator, device=self.device)
        return v / v.norm(dim=1, keepdim=True).clamp_min(1e-9)

    def draw(self, worlds: torch.Tensor) -> None:
        """Draw new values for the worlds in ``worlds`` bool (N,) (the others keep theirs): the departure from the
        plain look of each aspect in :attr:`scaled` scaled by :attr:`strength` (the others' by 1), and by 0 in the
        worlds that lose the draw for :attr:`share` (the same random numbers are drawn at any strength)."""
        s, n, t = self.spec, self.n, self.tensors
        drawn_world = torch.ones(n, device=self.device)
        if self.share < 1.0:
            drawn_world = (torch.rand(n, generator=self.generator, device=self.device) < self.share).float()
        kept = {aspect: drawn_world * (self.strength if aspect in self.scaled else 1.0) for aspect in ASPECTS}
        light_k, camera_k = kept["light"], kept["camera"]
        new: dict[str, torch.Tensor] = {}
        if "to_light" in t:
            if s.light_elevation_deg is not None:
                elevation = torch.deg2rad(self._uniform(s.light_elevation_deg, n))
                azimuth = 2.0 * math.pi * torch.rand(n, generator=self.generator, device=self.device)
                drawn = torch.stack((elevation.cos() * azimuth.cos(), elevation.cos() * azimuth.sin(),
                                     elevation.sin()), dim=1)  # fmt: skip
                between = self.base_to_light + light_k[:, None] * (drawn - self.base_to_light)
                new["to_light"] = between / between.norm(dim=1, keepdim=True).clamp_min(1e-9)
            else:
                new["to_light"] = self.base_to_light.expand(n, 3)
            scale = self._uniform(s.light_scale, n) if s.light_scale is not None else torch.ones(n, device=self.device)
            new["light_scale"] = 1.0 + light_k * (scale - 1.0)
        if "zoom" in t:
            new["zoom"] = 1.0 + camera_k * self._sign(n) * self._uniform(s.zoom, n)
        if "mount" in t:
            offset = self._direction(n) * (camera_k * self._uniform(s.mount_offset_m or (0.0, 0.0), n))[:, None]
            half = 0.5 * camera_k * torch.deg2rad(self._uniform(s.mount_angle_deg or (0.0, 0.0), n))
            quat = torch.cat((self._direction(n) * half.sin()[:, None], half.cos()[:, None]), dim=1)
            new["mount"] = torch.cat((offset, quat), dim=1)
        if "noise" in t:
            new["noise"] = kept["noise"] * self._uniform(s.noise, n)
        for name, value in new.items():
            t[name].copy_(torch.where(worlds[:, None] if t[name].ndim == 2 else worlds, value.to(self.device), t[name]))
        if "slot_tint" in t:
            slots = len(self.slot_world)
            tint = 1.0 + kept["tint"][self.slot_world][:, None] * self._sign(slots, 3) * self._uniform(s.tint, slots, 3)
            t["slot_tint"].copy_(torch.where(worlds[self.slot_world][:, None], tint, t["slot_tint"]))

    def next_frame(self) -> None:
        """New sensor noise for the next render."""
        self.look.seed = (self.look.seed + 1) % (1 << 30)

    def reseed(self, seed: int) -> None:
        """Draw from ``seed``'s stream from now on: the next draw is a new object's first, built with ``seed``."""
        self.generator.manual_seed(int(seed) * 7 + 3)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """CPU copies of everything later draws and renders depend on: each world's drawn values (``values.*``, the
        shapes of :attr:`tensors`), the generator's state (``generator``, uint8) and the sensor noise's seed
        (``noise_seed``, int64 scalar)."""
        state = {f"values.{name}": tensor.cpu().clone() for name, tensor in self.tensors.items()}
        state["generator"] = self.generator.get_state()
        state["noise_seed"] = torch.tensor(int(self.look.seed), dtype=torch.int64)
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state_dict` output of an object with the same spec and world count."""
        expected = {f"values.{name}" for name in self.tensors} | {"generator", "noise_seed"}
        missing = sorted(expected - set(state))
        if missing:
            raise ValueError(f"appearance state lacks {missing}: was it saved with another appearance?")
        for name, tensor in self.tensors.items():
            saved = torch.as_tensor(state[f"values.{name}"])
            if saved.shape != tensor.shape:
                raise ValueError(
                    f"appearance state {name} has shape {tuple(saved.shape)}, this env {tuple(tensor.shape)}"
                )
            tensor.copy_(saved)
        self.generator.set_state(torch.as_tensor(state["generator"]).cpu())
        self.look.seed = int(state["noise_seed"])
