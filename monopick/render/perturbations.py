"""The named image perturbations :mod:`monopick.render.appearance` draws from (``EnvConfig.appearance``): plain
data (the standard library only, so that :mod:`monopick.sim.config` can check a name without loading a renderer)."""

from __future__ import annotations

from dataclasses import dataclass

Range = tuple[float, float]


@dataclass(frozen=True)
class Perturbation:
    """Uniform ranges of what is drawn per world (``None``: that aspect is left alone). A magnitude range
    (``tint``, ``mount_*``) is applied with a random sign or direction."""

    light_elevation_deg: Range | None = None
    """Elevation of the light above the table's plane (azimuth uniform), replacing the camera's light."""
    light_scale: Range | None = None
    """Multiplier of the light's radiance (with the camera's direction unless an elevation is drawn too)."""
    tint: Range | None = None
    """Relative change of each shape's albedo, per channel."""
    noise: Range | None = None
    """Standard deviation of Gaussian noise per sRGB byte."""
    zoom: Range | None = None
    """Relative change of the focal length, with a random sign (|1 - zoom|)."""
    mount_offset_m: Range | None = None
    """Length of the camera's offset in its own frame, random direction [m]."""
    mount_angle_deg: Range | None = None
    """Angle of the camera's rotation about a random axis in its own frame."""


PERTURBATIONS: dict[str, Perturbation] = {
    "train": Perturbation(
        light_elevation_deg=(30.0, 75.0),
        light_scale=(0.75, 1.25),
        tint=(0.0, 0.1),
        noise=(0.0, 3.0),
        zoom=(0.0, 0.04),
        mount_offset_m=(0.0, 0.004),
        mount_angle_deg=(0.0, 1.0),
    ),  # fmt: skip
    "train_camera": Perturbation(zoom=(0.0, 0.04), mount_offset_m=(0.0, 0.004), mount_angle_deg=(0.0, 1.0)),
    "train_camera_wide": Perturbation(zoom=(0.0, 0.06), mount_offset_m=(0.0, 0.006), mount_angle_deg=(0.0, 1.5)),
    "low_sun": Perturbation(light_elevation_deg=(10.0, 22.0)),
    "dim": Perturbation(light_scale=(0.4, 0.55)),
    "bright": Perturbation(light_scale=(1.5, 1.8)),
    "tint": Perturbation(tint=(0.2, 0.3)),
    "noise": Perturbation(noise=(6.0, 10.0)),
    "zoom": Perturbation(zoom=(0.08, 0.12)),
    "mount": Perturbation(mount_offset_m=(0.008, 0.012), mount_angle_deg=(2.0, 3.0)),
    "mount_offset": Perturbation(mount_offset_m=(0.008, 0.012)),
    "mount_angle": Perturbation(mount_angle_deg=(2.0, 3.0)),
}
"""``train`` for training (its light elevations include the benchmark scene's 35 deg), ``train_camera`` its camera
geometry alone (zoom and mount offset: what no transform of the learner's images imitates), ``train_camera_wide``
the same at 1.5 times its ranges (still three quarters of the held-out ``zoom``'s and ``mount``'s smallest); every
other entry lies outside every training look's ranges in the aspect it perturbs (held out); ``mount_offset`` and
``mount_angle`` are ``mount``'s two parts alone (which of them a policy fails)."""

ASPECTS: tuple[str, ...] = ("light", "tint", "noise", "camera")
"""What ``EnvConfig.appearance_scaled`` names: the light (direction and strength), the shapes' tints, the sensor noise,
and the camera's geometry (zoom and mount offset)."""


def parse_aspects(text: str) -> frozenset[str]:
    """``"all"`` or comma-separated names of :data:`ASPECTS` as a set; ``ValueError`` naming the problem otherwise."""
    names = {name.strip() for name in text.split(",")}
    if names == {"all"}:
        return frozenset(ASPECTS)
    unknown = sorted(names - set(ASPECTS))
    if unknown:
        raise ValueError(f"{unknown} in {text!r}: expected 'all' or comma-separated names of {ASPECTS}")
    return frozenset(names)


TRAINING_LOOKS: tuple[str, ...] = ("train", "train_camera", "train_camera_wide")
"""The entries of :data:`PERTURBATIONS` meant for training."""
HELD_OUT: tuple[str, ...] = tuple(name for name in PERTURBATIONS if name not in TRAINING_LOOKS)
"""The held-out perturbations (``monopick eval --perturb``)."""
