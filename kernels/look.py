"""Per-view appearance perturbations read by the ray caster's kernels (:mod:`monopick.kernels.raycast`): the light's
direction and strength, a zoom (focal length scale), a camera-mount offset, a colour tint per shape slot and
sensor noise. :mod:`monopick.render.appearance` draws them; an empty array leaves that aspect as the camera's own, so a
:class:`ViewLook` of empty arrays renders exactly the unperturbed image.
"""

from __future__ import annotations

import warp as wp


@wp.struct
class ViewLook:
    """Per-view arrays, each of shape ``(view_count,)`` or empty (the aspect is off)."""

    to_light: wp.array(dtype=wp.vec3)
    """Unit vector from surfaces towards the directional light, world frame."""
    light_scale: wp.array(dtype=float)
    """Multiplier of the directional light's radiance (read with ``to_light``)."""
    zoom: wp.array(dtype=float)
    """Multiplier of the focal length (> 1 narrows the field of view)."""
    mount: wp.array(dtype=wp.transform)
    """Offset of the camera in its own frame: the view is rendered from ``camera_pose * mount``."""
    slot_tint: wp.array(dtype=wp.vec3)
    """Linear-RGB multiplier of each shape slot's albedo, shape ``(slot_count,)``."""
    noise: wp.array(dtype=float)
    """Standard deviation of Gaussian noise added to each sRGB byte."""
    seed: int
    """Seeds the noise; a new value per frame gives new noise."""


@wp.func
def look_pose(look: ViewLook, view: int, pose: wp.transform) -> wp.transform:
    if look.mount.shape[0] > 0:
        return wp.transform_multiply(pose, look.mount[view])
    return pose


@wp.func
def look_focal(look: ViewLook, view: int, focal: float) -> float:
    if look.zoom.shape[0] > 0:
        return focal * look.zoom[view]
    return focal


@wp.func
def look_albedo(look: ViewLook, slot: int, albedo: wp.vec3) -> wp.vec3:
    if look.slot_tint.shape[0] > 0:
        return wp.cw_mul(albedo, look.slot_tint[slot])
    return albedo


@wp.func
def look_noise(look: ViewLook, view: int, pixel: int, channel: int, byte: wp.uint8) -> wp.uint8:
    """``byte`` plus the view's sensor noise, rounded and clamped to [0, 255]."""
    if look.noise.shape[0] == 0:
        return byte
    sigma = look.noise[view]
    if sigma <= 0.0:
        return byte
    rng = wp.rand_init(look.seed ^ (view * 40503), pixel * 3 + channel)
    value = float(byte) + sigma * wp.randn(rng)
    return wp.uint8(int(wp.clamp(wp.round(value), 0.0, 255.0)))
