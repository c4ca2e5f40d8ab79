"""Which shapes of a Newton model each world's view of :class:`monopick.render.raycaster.RayCastCamera` renders: the
visible ones of the world and the global ones, as slots (a flat list of model shape indices, world after world)."""

from __future__ import annotations

import newton
import numpy as np

RENDERED_TYPES = (
    newton.GeoType.PLANE,
    newton.GeoType.SPHERE,
    newton.GeoType.CAPSULE,
    newton.GeoType.ELLIPSOID,
    newton.GeoType.CYLINDER,
    newton.GeoType.BOX,
    newton.GeoType.CONE,
)
"""The shape types the camera renders."""


def world_slots(model: newton.Model) -> tuple[np.ndarray, np.ndarray]:
    """Per-world shape lists of ``model``: slot -> model shape (int32), and the CSR offsets of each world's slots
    (int32, ``world_count + 1``); the world's own visible shapes first, then the global ones (``shape_world == -1``).
    :class:`ValueError` names visible shapes of a type the camera does not render or of an unknown world."""
    world_count = int(model.world_count)
    if getattr(model, "_has_variant_rows", False):
        # Body variants swap shapes at run time; the slot lists are fixed at construction.
        raise ValueError("models with body variants (ModelBuilder.add_body_variants) are not supported")
    if model.shape_count == 0:
        return np.zeros(0, dtype=np.int32), np.zeros(world_count + 1, dtype=np.int32)
    shape_type = model.shape_type.numpy()
    shape_world = model.shape_world.numpy()
    visible = (model.shape_flags.numpy() & int(newton.ShapeFlags.VISIBLE)) != 0
    if model.shape_opacity is not None:
        visible &= model.shape_opacity.numpy() > 0.0

    unsupported = visible & ~np.isin(shape_type, [int(t) for t in RENDERED_TYPES])
    if np.any(unsupported):
        shapes = np.flatnonzero(unsupported)
        names = sorted({newton.GeoType(int(t)).name for t in shape_type[shapes]})
        raise ValueError(
            f"RayCastCamera renders only {', '.join(t.name for t in RENDERED_TYPES)}; visible shapes "
            f"{shapes[:10].tolist()}{'...' if len(shapes) > 10 else ''} are {', '.join(names)} "
            "(hide them with ShapeConfig.is_visible=False)"
        )
    barrel = visible & (shape_type == int(newton.GeoType.CYLINDER)) & (model.shape_scale.numpy()[:, 2] != 0.0)
    if np.any(barrel):
        raise ValueError(f"barrel cylinders are not supported (shapes {np.flatnonzero(barrel)[:10].tolist()})")
    bad_world = visible & ((shape_world < -1) | (shape_world >= world_count))
    if np.any(bad_world):
        shapes = np.flatnonzero(bad_world)[:10].tolist()
        raise ValueError(f"shapes {shapes} belong to no world in [-1, {world_count})")

    global_shapes = np.flatnonzero(visible & (shape_world == -1))
    local = np.flatnonzero(visible & (shape_world >= 0))
    local = local[np.argsort(shape_world[local], kind="stable")]
    local_world = shape_world[local]
    local_count = np.bincount(local_world, minlength=world_count)
    world_slot_start = np.zeros(world_count + 1, dtype=np.int64)
    np.cumsum(local_count + len(global_shapes), out=world_slot_start[1:])

    slot_shape = np.empty(world_slot_start[-1], dtype=np.int32)
    local_start = np.concatenate(([0], np.cumsum(local_count)[:-1]))
    rank_in_world = np.arange(len(local)) - local_start[local_world]
    slot_shape[world_slot_start[local_world] + rank_in_world] = local
    first_global = world_slot_start[:-1] + local_count
    slot_shape[(first_global[:, None] + np.arange(len(global_shapes))).ravel()] = np.tile(global_shapes, world_count)
    return slot_shape, world_slot_start.astype(np.int32)
