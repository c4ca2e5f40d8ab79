"""Warp kernels of the batched ray-cast RGB camera (launched by :class:`monopick.render.raycaster.RayCastCamera`).

Every world owns a contiguous run of *slots* (CSR layout, ``world_slot_start``): one slot per visible shape of
that world followed by one slot per visible global shape (``shape_world == -1``), so a pixel only ever walks its
own world's few dozen primitives, brute force, with a bounding-sphere cull in front of every exact test.

Three launches per frame:

1. :func:`prepare_slots` (``dim = slot_count``) gathers each slot's shape into compact arrays and composes its
   world pose once, so the per-pixel loop never multiplies body and shape transforms.
2. :func:`cull_views` (``dim = view_count``) lists, per view, the slots whose bounding sphere can be in the image,
   nearest first, each with the pixel rectangle it may cover: a pixel then skips most shapes with four integer
   compares and stops at the first shape that lies wholly behind its current hit.
3. :func:`render_views` (``dim = (view_count, height * width)``) casts one primary ray per pixel centre and writes
   the shaded colour (and optionally depth and the hit shape index). Consecutive threads walk the image tile by
   tile (:func:`_tiled_pixel`; a tile of a whole row walks it row by row): a warp-sized tile keeps the 32 rays of a
   GPU warp close together, so that they tend to meet the same shapes and take the same branches.

Conventions: SI units (metres); the camera looks along its local ``-Z`` axis with ``+Y`` up and ``+X`` right
(USD/OpenGL, as Newton's ``SensorCamera``); image row 0 is the top. Shape colours are sRGB in ``[0, 1]``
(Newton's convention): they are linearised here, lit in linear RGB and encoded back to sRGB bytes.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from newton import GeoType

from .look import ViewLook, look_albedo, look_focal, look_noise, look_pose

GEO_PLANE = wp.constant(int(GeoType.PLANE))
GEO_SPHERE = wp.constant(int(GeoType.SPHERE))
GEO_CAPSULE = wp.constant(int(GeoType.CAPSULE))
GEO_ELLIPSOID = wp.constant(int(GeoType.ELLIPSOID))
GEO_CYLINDER = wp.constant(int(GeoType.CYLINDER))
GEO_BOX = wp.constant(int(GeoType.BOX))
GEO_CONE = wp.constant(int(GeoType.CONE))

MAX_DISTANCE = wp.constant(1000.0)
"""Farthest primary hit [m]; the same cut-off as ``SensorCamera``'s default ``RenderConfig.max_distance``."""

SHADOW_OFFSET = wp.constant(1.0e-4)
"""Shadow-ray origin offset along the surface normal [m], which keeps the ray off the surface it leaves."""

PARALLEL_EPS = wp.constant(1.0e-12)
"""Below this a direction component counts as zero; avoids dividing by ~0 (and infinities under fast math)."""

SRGB_LUT_BINS = 4096
"""Bins over linear [0, 1] of the sRGB encoding table; fine enough that each holds at most one byte step."""


def srgb_encode_table() -> np.ndarray:
    """Table that turns linear intensity into sRGB bytes exactly, without a per-pixel ``pow``.

    Row ``i`` covers linear values ``[i, i + 1) / SRGB_LUT_BINS``: ``(byte at the bin's start, linear value from
    which the byte is one higher, or 2 if it stays)``. The steepest part of the curve (slope 12.92 near 0) rises
    0.8 byte per bin, so one threshold per bin suffices. Shape ``(SRGB_LUT_BINS + 1, 2)``, float32; the last row
    serves linear 1.0.
    """
    # Byte k starts where the encoded value reaches (k - 0.5) / 255: invert the sRGB curve there (float64).
    s = (np.arange(1, 256) - 0.5) / 255.0
    starts = np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4)
    lower = np.arange(SRGB_LUT_BINS + 1) / SRGB_LUT_BINS
    byte = np.searchsorted(starts, lower, side="right")
    next_start = starts[np.minimum(byte, 254)]
    step = np.where((byte < 255) & (next_start < lower + 1.0 / SRGB_LUT_BINS), next_start, 2.0)
    return np.stack([byte, step], axis=1).astype(np.float32)


@wp.func
def _srgb_to_linear(c: float) -> float:
    c = wp.max(c, 0.0)
    if c <= 0.04045:
        return c / 12.92
    return wp.pow((c + 0.055) / 1.055, 2.4)


@wp.func
def _linear_to_srgb_byte(c: float, srgb_table: wp.array(dtype=wp.vec2)) -> wp.uint8:
    """Rounded sRGB byte of a linear intensity (clamped to [0, 1]) via :func:`srgb_encode_table`."""
    c = wp.clamp(c, 0.0, 1.0)
    entry = srgb_table[int(c * float(SRGB_LUT_BINS))]
    byte = entry[0]
    if c >= entry[1]:
        byte += 1.0
    return wp.uint8(byte)


@wp.func
def bounding_radius(geo_type: int, size: wp.vec3) -> float:
    """Radius [m] of a sphere about the shape origin that contains the shape; -1 for an unbounded plane."""
    r = -1.0
    if geo_type == GEO_SPHERE:
        r = size[0]
    elif geo_type == GEO_BOX:
        r = wp.length(size)
    elif geo_type == GEO_CAPSULE:
        r = size[0] + size[1]
    elif geo_type == GEO_CYLINDER or geo_type == GEO_CONE:  # noqa: SIM109 (Warp kernels have no `in`)
        r = wp.sqrt(size[0] * size[0] + size[1] * size[1])
    elif geo_type == GEO_ELLIPSOID:
        r = wp.max(size[0], wp.max(size[1], size[2]))
    elif geo_type == GEO_PLANE and size[0] > 0.0 and size[1] > 0.0:
        r = 0.5 * wp.sqrt(size[0] * size[0] + size[1] * size[1])
    if r >= 0.0:
        # Inflate a little so that grazing rays the exact test would accept are never culled.
        r = r * 1.0001 + 1.0e-6
    return r


@wp.kernel(enable_backward=False)
def prepare_slots(
    slot_shape_in: wp.array(dtype=wp.int32),
    shape_type_in: wp.array(dtype=wp.int32),
    shape_body_in: wp.array(dtype=wp.int32),
    shape_transform_in: wp.array(dtype=wp.transform),
    shape_scale_in: wp.array(dtype=wp.vec3),
    shape_color_in: wp.array(dtype=wp.vec3),
    body_q_in: wp.array(dtype=wp.transform),
    slot_sphere_out: wp.array(dtype=wp.vec4),
    slot_rot_out: wp.array(dtype=wp.mat33),
    slot_size_out: wp.array(dtype=wp.vec3),
    slot_type_out: wp.array(dtype=wp.int32),
    slot_color_out: wp.array(dtype=wp.vec3),
):
    """Compose the world pose of every slot's shape and gather its geometry into compact per-slot arrays.

    Args:
        slot_shape_in: Model shape index of each slot, shape ``(slot_count,)``.
        shape_type_in: ``Model.shape_type`` (``newton.GeoType``), shape ``(shape_count,)``.
        shape_body_in: ``Model.shape_body``, -1 for shapes fixed to the world frame, shape ``(shape_count,)``.
        shape_transform_in: ``Model.shape_transform``, shape pose in its body frame [m], shape ``(shape_count,)``.
        shape_scale_in: ``Model.shape_scale``, per-type size parameters [m], shape ``(shape_count,)``.
        shape_color_in: ``Model.shape_color``, sRGB albedo in [0, 1], shape ``(shape_count,)``.
        body_q_in: ``State.body_q``, world-frame body poses [m], shape ``(body_count,)``.
        slot_sphere_out: World-frame shape origin [m] (xyz) and bounding radius [m] (w, -1 if unbounded),
            shape ``(slot_count,)``.
        slot_rot_out: Rotation from world to shape frame, shape ``(slot_count,)``.
        slot_size_out: Shape size parameters [m] (``Model.shape_scale`` meaning), shape ``(slot_count,)``.
        slot_type_out: ``newton.GeoType`` of the shape, shape ``(slot_count,)``.
        slot_color_out: Linear-RGB albedo, shape ``(slot_count,)``.
    """
    slot = wp.tid()
    shape = slot_shape_in[slot]

    pose = shape_transform_in[shape]
    body = shape_body_in[shape]
    if body >= 0:
        pose = wp.transform_multiply(body_q_in[body], pose)

    geo_type = shape_type_in[shape]
    size = shape_scale_in[shape]
    color = shape_color_in[shape]
    origin = wp.transform_get_translation(pose)

    slot_sphere_out[slot] = wp.vec4(origin[0], origin[1], origin[2], bounding_radius(geo_type, size))
    slot_rot_out[slot] = wp.transpose(wp.quat_to_matrix(wp.transform_get_rotation(pose)))
    slot_size_out[slot] = size
    slot_type_out[slot] = geo_type
    slot_color_out[slot] = wp.vec3(_srgb_to_linear(color[0]), _srgb_to_linear(color[1]), _srgb_to_linear(color[2]))


NO_SLOPE = wp.constant(1.0e30)
"""Slope bound [1] that stands for "unbounded" in :func:`_slope_range` (rays up to parallel to the image plane)."""


@wp.func
def _slope_range(lateral: float, depth: float, radius: float) -> wp.vec2:
    """Slopes ``lateral / depth`` of the forward rays (``depth > 0``) from the camera centre that meet a circle of
    ``radius`` at ``(lateral, depth)``, in the plane of one image axis and the viewing axis, lower first.

    The rays that meet the circle span the angle ``atan2(lateral, depth) +- asin(radius / distance)``; a side beyond
    +-90 degrees is unbounded (``-+NO_SLOPE``), both beyond the same side means no forward ray meets the circle
    (returned as the empty range ``(NO_SLOPE, -NO_SLOPE)``). A circle around the camera centre bounds nothing. Unlike
    tangent lines alone, this also bounds circles that reach behind the camera plane, such as the arm's links seen
    from the wrist.
    """
    distance = wp.sqrt(lateral * lateral + depth * depth)
    if distance <= 1.001 * radius:
        return wp.vec2(-NO_SLOPE, NO_SLOPE)
    centre = wp.atan2(lateral, depth)
    half_width = wp.asin(radius / distance)
    lo = centre - half_width
    hi = centre + half_width
    right_angle = 0.5 * wp.pi
    if lo >= right_angle or hi <= -right_angle:
        return wp.vec2(NO_SLOPE, -NO_SLOPE)
    lower = -NO_SLOPE
    upper = NO_SLOPE
    if lo > -right_angle:
        lower = wp.tan(lo)
    if hi < right_angle:
        upper = wp.tan(hi)
    return wp.vec2(lower, upper)


@wp.kernel(enable_backward=False)
def cull_views(
    width_in: int,
    height_in: int,
    focal_in: float,
    camera_pose_in: wp.array(dtype=wp.transform),
    world_slot_start_in: wp.array(dtype=wp.int32),
    slot_sphere_in: wp.array(dtype=wp.vec4),
    look_in: ViewLook,
    view_slot_out: wp.array2d(dtype=wp.int32),
    view_box_out: wp.array2d(dtype=wp.vec4i),
    view_near_out: wp.array2d(dtype=wp.float32),
    view_slot_count_out: wp.array(dtype=wp.int32),
):
    """List, per view, the slots of its world that may be visible, nearest first, and the pixels they may cover.

    Args:
        width_in: Image width [px].
        height_in: Image height [px].
        focal_in: Focal length [px].
        camera_pose_in: World-frame camera pose per view [m], shape ``(view_count,)``.
        world_slot_start_in: First slot of each world, CSR offsets, shape ``(view_count + 1,)``.
        slot_sphere_in: Bounding sphere of each slot from :func:`prepare_slots`, shape ``(slot_count,)``.
        look_in: Per-view zoom and camera-mount offset (:mod:`.look`; empty arrays: none).
        view_slot_out: Potentially visible slots of each view, first ``view_slot_count_out[view]`` entries valid,
            shape ``(view_count, max_slots_per_world)``.
        view_box_out: Inclusive pixel rectangle (x0, y0, x1, y1) each listed slot may cover, same shape.
        view_near_out: Smallest depth along the viewing axis [m] of each listed slot's bounding sphere, ascending
            per view; -1e30 for unbounded planes, which thus come first. Same shape.
        view_slot_count_out: Number of listed slots per view, shape ``(view_count,)``.
    """
    view = wp.tid()
    pose = look_pose(look_in, view, camera_pose_in[view])
    focal = look_focal(look_in, view, focal_in)
    cam_rot = wp.transform_get_rotation(pose)
    cam_pos = wp.transform_get_translation(pose)
    # Warp mutates only explicitly typed variables inside dynamic loops.
    count = wp.int32(0)
    for k in range(world_slot_start_in[view], world_slot_start_in[view + 1]):
        sphere = slot_sphere_in[k]
        radius = sphere[3]
        box = wp.vec4i(0, 0, width_in - 1, height_in - 1)
        near = -1.0e30
        if radius >= 0.0:
            c = wp.quat_rotate_inv(cam_rot, wp.vec3(sphere[0], sphere[1], sphere[2]) - cam_pos)
            depth = -c[2]
            near = depth - radius
            if depth + radius <= 0.0:
                continue
            sx = _slope_range(c[0], depth, radius)
            sy = _slope_range(c[1], depth, radius)
            if sx[0] > sx[1] or sy[0] > sy[1]:
                continue
            cx = 0.5 * float(width_in) - 0.5
            cy = 0.5 * float(height_in) - 0.5
            # One pixel of margin absorbs rounding; clamping in float keeps unbounded slopes finite as ints.
            lim_x = float(width_in)
            lim_y = float(height_in)
            x0 = int(wp.clamp(wp.ceil(cx + focal * sx[0]) - 1.0, -1.0, lim_x))
            x1 = int(wp.clamp(wp.floor(cx + focal * sx[1]) + 1.0, -1.0, lim_x))
            y0 = int(wp.clamp(wp.ceil(cy - focal * sy[1]) - 1.0, -1.0, lim_y))
            y1 = int(wp.clamp(wp.floor(cy - focal * sy[0]) + 1.0, -1.0, lim_y))
            if x1 < 0 or y1 < 0 or x0 >= width_in or y0 >= height_in:
                continue
            box = wp.vec4i(wp.max(x0, 0), wp.max(y0, 0), wp.min(x1, width_in - 1), wp.min(y1, height_in - 1))
        # Insertion sort by near depth: a few dozen entries at most.
        j = count
        while j > 0 and view_near_out[view, j - 1] > near:
            view_slot_out[view, j] = view_slot_out[view, j - 1]
            view_box_out[view, j] = view_box_out[view, j - 1]
            view_near_out[view, j] = view_near_out[view, j - 1]
            j -= 1
        view_slot_out[view, j] = k
        view_box_out[view, j] = box
        view_near_out[view, j] = near
        count += 1
    view_slot_count_out[view] = count


@wp.func
def _nearest_nonnegative(t_best: float, t: float) -> float:
    """The smaller of two ray parameters, ignoring negative ones (-1 encodes "no hit")."""
    if t >= 0.0 and (t_best < 0.0 or t < t_best):
        return t
    return t_best


@wp.func
def _hit_sphere(o: wp.vec3, d: wp.vec3, radius: float) -> float:
    """First ray parameter ``t >= 0`` where ``o + t d`` (unit ``d``) meets a sphere at the origin, else -1."""
    b = wp.dot(o, d)
    # Distance of the centre from the ray rather than |o|^2 - b^2: no cancellation far from the sphere.
    perp = o - d * b
    disc = radius * radius - wp.dot(perp, perp)
    if disc < 0.0:
        return -1.0
    root = wp.sqrt(disc)
    t = -b - root
    if t < 0.0:
        t = -b + root
    if t < 0.0:
        return -1.0
    return t


@wp.func
def _hit_box(o: wp.vec3, d: wp.vec3, half: wp.vec3) -> float:
    t_near = -1.0e30
    t_far = 1.0e30
    for i in range(3):
        if wp.abs(d[i]) < PARALLEL_EPS:
            if wp.abs(o[i]) > half[i]:
                return -1.0
        else:
            inv = 1.0 / d[i]
            ta = (-half[i] - o[i]) * inv
            tb = (half[i] - o[i]) * inv
            t_near = wp.max(t_near, wp.min(ta, tb))
            t_far = wp.min(t_far, wp.max(ta, tb))
    if t_near > t_far or t_far < 0.0:
        return -1.0
    if t_near >= 0.0:
        return t_near
    return t_far


@wp.func
def _lateral_roots(o: wp.vec3, d: wp.vec3, radius: float) -> wp.vec2:
    """Both ray parameters where the ray meets the infinite cylinder ``x^2 + y^2 = radius^2`` (-1, -1 if none)."""
    a = d[0] * d[0] + d[1] * d[1]
    if a < PARALLEL_EPS:
        return wp.vec2(-1.0, -1.0)
    inv_len = 1.0 / wp.sqrt(a)
    ux = d[0] * inv_len
    uy = d[1] * inv_len
    b = o[0] * ux + o[1] * uy
    px = o[0] - ux * b
    py = o[1] - uy * b
    disc = radius * radius - (px * px + py * py)
    if disc < 0.0:
        return wp.vec2(-1.0, -1.0)
    root = wp.sqrt(disc)
    return wp.vec2((-b - root) * inv_len, (-b + root) * inv_len)


@wp.func
def _hit_capsule(o: wp.vec3, d: wp.vec3, radius: float, half_height: float) -> float:
    """Capsule along local Z: a cylinder of ``half_height`` capped by two hemispheres of ``radius``."""
    t = -1.0
    roots = _lateral_roots(o, d, radius)
    for i in range(2):
        if wp.abs(o[2] + roots[i] * d[2]) <= half_height:
            t = _nearest_nonnegative(t, roots[i])
    # Each cap sphere counts only on its own side of the cylinder; its far root matters when the near one
    # lands inside the cylinder part.
    for side in range(2):
        z_cap = half_height * (2.0 * float(side) - 1.0)
        oc = o - wp.vec3(0.0, 0.0, z_cap)
        b = wp.dot(oc, d)
        perp = oc - d * b
        disc = radius * radius - wp.dot(perp, perp)
        if disc >= 0.0:
            root = wp.sqrt(disc)
            for k in range(2):
                tc = -b + root * (2.0 * float(k) - 1.0)
                if (o[2] + tc * d[2] - z_cap) * z_cap >= 0.0:
                    t = _nearest_nonnegative(t, tc)
    return t


@wp.func
def _hit_cylinder(o: wp.vec3, d: wp.vec3, radius: float, half_height: float) -> float:
    """Straight cylinder along local Z with flat caps at ``z = +-half_height``."""
    t = -1.0
    roots = _lateral_roots(o, d, radius)
    for i in range(2):
        if wp.abs(o[2] + roots[i] * d[2]) <= half_height:
            t = _nearest_nonnegative(t, roots[i])
    if wp.abs(d[2]) >= PARALLEL_EPS:
        inv = 1.0 / d[2]
        for side in range(2):
            tc = (half_height * (2.0 * float(side) - 1.0) - o[2]) * inv
            x = o[0] + tc * d[0]
            y = o[1] + tc * d[1]
            if x * x + y * y <= radius * radius:
                t = _nearest_nonnegative(t, tc)
    return t


@wp.func
def _hit_cone(o: wp.vec3, d: wp.vec3, radius: float, half_height: float) -> float:
    """Cone along local Z, apex at ``z = +half_height``, base disc of ``radius`` at ``z = -half_height``."""
    t = -1.0
    if half_height <= 0.0:
        return t
    slope = radius / (2.0 * half_height)
    k2 = slope * slope
    # q is the height below the apex; the lateral surface is x^2 + y^2 = k2 q^2 with 0 <= q <= 2 h.
    q0 = half_height - o[2]
    a = d[0] * d[0] + d[1] * d[1] - k2 * d[2] * d[2]
    hb = o[0] * d[0] + o[1] * d[1] + k2 * q0 * d[2]
    c = o[0] * o[0] + o[1] * o[1] - k2 * q0 * q0
    roots = wp.vec2(-1.0, -1.0)
    if wp.abs(a) >= PARALLEL_EPS:
        disc = hb * hb - a * c
        if disc >= 0.0:
            root = wp.sqrt(disc)
            roots = wp.vec2((-hb - root) / a, (-hb + root) / a)
    elif wp.abs(hb) >= PARALLEL_EPS:
        roots = wp.vec2(-0.5 * c / hb, -1.0)
    for i in range(2):
        z = o[2] + roots[i] * d[2]
        if z >= -half_height and z <= half_height:
            t = _nearest_nonnegative(t, roots[i])
    if wp.abs(d[2]) >= PARALLEL_EPS:
        tc = (-half_height - o[2]) / d[2]
        x = o[0] + tc * d[0]
        y = o[1] + tc * d[1]
        if x * x + y * y <= radius * radius:
            t = _nearest_nonnegative(t, tc)
    return t


@wp.func
def _hit_plane(o: wp.vec3, d: wp.vec3, size: wp.vec3) -> float:
    """One-sided plane ``z = 0`` facing +Z (back faces culled, as ``SensorCamera`` does by default);
    ``size`` = full width and length along X and Y, 0 = unbounded."""
    if d[2] > -PARALLEL_EPS:
        return -1.0
    t = -o[2] / d[2]
    if t < 0.0:
        return -1.0
    if size[0] > 0.0 and wp.abs(o[0] + t * d[0]) > 0.5 * size[0]:
        return -1.0
    if size[1] > 0.0 and wp.abs(o[1] + t * d[1]) > 0.5 * size[1]:
        return -1.0
    return t


@wp.func
def shape_hit_distance(geo_type: int, size: wp.vec3, o: wp.vec3, d: wp.vec3) -> float:
    """Nearest ray parameter ``t >= 0`` [m] of a shape-frame ray (unit ``d``) on the shape surface, else -1."""
    t = -1.0
    if geo_type == GEO_BOX:
        t = _hit_box(o, d, size)
    elif geo_type == GEO_SPHERE:
        t = _hit_sphere(o, d, size[0])
    elif geo_type == GEO_CAPSULE:
        t = _hit_capsule(o, d, size[0], size[1])
    elif geo_type == GEO_CYLINDER:
        t = _hit_cylinder(o, d, size[0], size[1])
    elif geo_type == GEO_PLANE:
        t = _hit_plane(o, d, size)
    elif geo_type == GEO_ELLIPSOID:
        # Scaling space by 1/size turns the ellipsoid into the unit sphere and keeps the ray parameter.
        ds = wp.cw_div(d, size)
        inv_len = 1.0 / wp.length(ds)
        t = _hit_sphere(wp.cw_div(o, size), ds * inv_len, 1.0)
        if t >= 0.0:
            t = t * inv_len
    elif geo_type == GEO_CONE:
        t = _hit_cone(o, d, size[0], size[1])
    return t


@wp.func
def shape_normal(geo_type: int, size: wp.vec3, p: wp.vec3) -> wp.vec3:
    """Outward unit normal, in the shape frame, at the shape-frame surface point ``p``."""
    n = wp.vec3(0.0, 0.0, 1.0)
    if geo_type == GEO_SPHERE:
        n = p
    elif geo_type == GEO_BOX:
        # The face is the axis along which p is relatively closest to the half-extent.
        rx = wp.abs(p[0]) / size[0]
        ry = wp.abs(p[1]) / size[1]
        rz = wp.abs(p[2]) / size[2]
        if rx >= ry and rx >= rz:
            n = wp.vec3(wp.sign(p[0]), 0.0, 0.0)
        elif ry >= rz:
            n = wp.vec3(0.0, wp.sign(p[1]), 0.0)
        else:
            n = wp.vec3(0.0, 0.0, wp.sign(p[2]))
    elif geo_type == GEO_CAPSULE:
        n = p - wp.vec3(0.0, 0.0, wp.clamp(p[2], -size[1], size[1]))
    elif geo_type == GEO_CYLINDER:
        rho = wp.sqrt(p[0] * p[0] + p[1] * p[1])
        cap = size[1] - wp.abs(p[2]) < size[0] - rho
        n = wp.vec3(0.0, 0.0, wp.sign(p[2])) if cap else wp.vec3(p[0], p[1], 0.0)
    elif geo_type == GEO_ELLIPSOID:
        n = wp.cw_div(p, wp.cw_mul(size, size))
    elif geo_type == GEO_CONE:
        slope = size[0] / (2.0 * size[1])
        rho = wp.sqrt(p[0] * p[0] + p[1] * p[1])
        lateral_gap = (slope * (size[1] - p[2]) - rho) / wp.sqrt(1.0 + slope * slope)
        base = p[2] + size[1] < lateral_gap
        n = wp.vec3(0.0, 0.0, -1.0) if base else wp.vec3(p[0], p[1], slope * rho)
    return wp.normalize(n)


@wp.func
def _occluded(
    start: int,
    end: int,
    skip: int,
    o: wp.vec3,
    d: wp.vec3,
    slot_sphere_in: wp.array(dtype=wp.vec4),
    slot_rot_in: wp.array(dtype=wp.mat33),
    slot_size_in: wp.array(dtype=wp.vec3),
    slot_type_in: wp.array(dtype=wp.int32),
) -> bool:
    """Whether the ray ``o + t d`` (unit ``d``, ``t >= 0``) hits any slot in ``[start, end)`` except ``skip``."""
    for k in range(start, end):
        # A convex primitive lit from the front cannot shadow itself.
        if k == skip:
            continue
        sphere = slot_sphere_in[k]
        center = wp.vec3(sphere[0], sphere[1], sphere[2])
        rel = o - center
        if sphere[3] >= 0.0:
            b = wp.dot(center - o, d)
            perp = rel + d * b
            disc = sphere[3] * sphere[3] - wp.dot(perp, perp)
            if disc < 0.0:
                continue
            if b + wp.sqrt(disc) < 0.0:
                continue
        rot = slot_rot_in[k]
        if shape_hit_distance(slot_type_in[k], slot_size_in[k], rot * rel, rot * d) >= 0.0:
            return True
    return False


@wp.func
def pixel_ray_direction(pose: wp.transform, px: int, py: int, width: int, height: int, inv_focal: float) -> wp.vec4:
    """Unit world direction of the ray through pixel centre ``(px, py)`` (xyz) and ``1 / |dir_camera|`` (w): the
    factor that turns ray length into depth along the viewing axis. Image row 0 is at the top (+Y up in the camera
    frame); the unnormalised direction has unit forward component, so ``1 / |dir|`` converts ray length to depth."""
    dir_cam = wp.vec3(
        (float(px) + 0.5 - 0.5 * float(width)) * inv_focal,
        (0.5 * float(height) - float(py) - 0.5) * inv_focal,
        -1.0,
    )
    forward = 1.0 / wp.length(dir_cam)
    d = wp.quat_rotate(wp.transform_get_rotation(pose), dir_cam * forward)
    return wp.vec4(d[0], d[1], d[2], forward)


@wp.func
def _tiled_pixel(index: int, width: int, tile_width: int, tile_height: int) -> wp.vec2i:
    """Pixel ``(x, y)`` of the ``index``-th thread of a view when the image is walked tile by tile, each tile of
    ``tile_width x tile_height`` pixels row by row, tiles row by row; both sides must divide the image's."""
    per_tile = tile_width * tile_height
    tile = index // per_tile
    within = index - tile * per_tile
    tiles_per_row = width // tile_width
    tile_row = tile // tiles_per_row
    tile_col = tile - tile_row * tiles_per_row
    return wp.vec2i(tile_col * tile_width + within % tile_width, tile_row * tile_height + within // tile_width)


@wp.kernel(enable_backward=False)
def render_views(
    tile_width_in: int,
    tile_height_in: int,
    inv_focal_in: float,
    camera_pose_in: wp.array(dtype=wp.transform),
    world_slot_start_in: wp.array(dtype=wp.int32),
    view_slot_in: wp.array2d(dtype=wp.int32),
    view_box_in: wp.array2d(dtype=wp.vec4i),
    view_near_in: wp.array2d(dtype=wp.float32),
    view_slot_count_in: wp.array(dtype=wp.int32),
    slot_sphere_in: wp.array(dtype=wp.vec4),
    slot_rot_in: wp.array(dtype=wp.mat33),
    slot_size_in: wp.array(dtype=wp.vec3),
    slot_type_in: wp.array(dtype=wp.int32),
    slot_color_in: wp.array(dtype=wp.vec3),
    slot_shape_in: wp.array(dtype=wp.int32),
    up_in: wp.vec3,
    ambient_sky_in: wp.vec3,
    ambient_ground_in: wp.vec3,
    to_light_in: wp.vec3,
    light_color_in: wp.vec3,
    shadows_in: int,
    shadow_light_fraction_in: float,
    background_in: wp.vec3i,
    srgb_table_in: wp.array(dtype=wp.vec2),
    look_in: ViewLook,
    rgb_out: wp.array4d(dtype=wp.uint8),
    depth_out: wp.array3d(dtype=wp.float32),
    shape_index_out: wp.array3d(dtype=wp.int32),
):
    """Ray-cast one pinhole pixel of one view: view ``i`` sees world ``i`` (plus the global shapes).

    Args:
        tile_width_in, tile_height_in: Pixel tile walked by consecutive threads (:func:`_tiled_pixel`); each
            divides the image's width and height respectively. ``(width, 1)`` walks the image row by row.
        inv_focal_in: ``1 / f`` with ``f = (width / 2) / tan(hfov / 2)`` the focal length [px] (square pixels).
        camera_pose_in: World-frame camera pose per view [m], shape ``(view_count,)``; looks along local -Z.
        world_slot_start_in: First slot of each world, CSR offsets, shape ``(view_count + 1,)``; shadow rays test
            all of them.
        view_slot_in, view_box_in, view_near_in, view_slot_count_in: Per-view slot lists of :func:`cull_views`;
            primary rays test only these.
        slot_sphere_in, slot_rot_in, slot_size_in, slot_type_in, slot_color_in: Per-slot outputs of
            :func:`prepare_slots`, shape ``(slot_count,)``.
        slot_shape_in: Model shape index of each slot, shape ``(slot_count,)``.
        up_in: World up unit vector, for the hemispheric ambient term.
        ambient_sky_in: Linear-RGB ambient radiance received by surfaces facing ``up_in``.
        ambient_ground_in: Linear-RGB ambient radiance received by surfaces facing ``-up_in``.
        to_light_in: Unit vector from surfaces towards the directional light (world frame).
        light_color_in: Linear-RGB radiance of the directional light.
        shadows_in: Non-zero to cast a shadow ray per lit pixel.
        shadow_light_fraction_in: Fraction of the direct light kept in shadow, in [0, 1] (0 = hard black).
        background_in: sRGB bytes written where the ray hits nothing.
        srgb_table_in: Linear-to-sRGB byte table of :func:`srgb_encode_table`, shape ``(SRGB_LUT_BINS + 1,)``.
        look_in: Per-view light, zoom, mount offset, per-slot tint and sensor noise (:mod:`.look`; empty arrays:
            the arguments above, unperturbed).
        rgb_out: sRGB colour bytes, shape ``(view_count, 3, height, width)``, channel-first.
        depth_out: Hit distance along the camera's viewing axis [m], 0 on a miss, shape
            ``(view_count, height, width)``; an empty array skips it.
        shape_index_out: Model shape index of the hit, -1 on a miss, shape ``(view_count, height, width)``;
            an empty array skips it.
    """
    view, index = wp.tid()
    height = rgb_out.shape[2]
    width = rgb_out.shape[3]
    pixel = _tiled_pixel(index, width, tile_width_in, tile_height_in)
    px = pixel[0]
    py = pixel[1]

    pose = look_pose(look_in, view, camera_pose_in[view])
    inv_focal = inv_focal_in
    if look_in.zoom.shape[0] > 0:
        inv_focal = inv_focal_in / look_in.zoom[view]
    to_light = to_light_in
    light_color = light_color_in
    if look_in.to_light.shape[0] > 0:
        to_light = look_in.to_light[view]
        light_color = light_color_in * look_in.light_scale[view]
    ray = pixel_ray_direction(pose, px, py, width, height, inv_focal)
    ray_d = wp.vec3(ray[0], ray[1], ray[2])
    forward = ray[3]
    ray_o = wp.transform_get_translation(pose)

    start = world_slot_start_in[view]
    end = world_slot_start_in[view + 1]

    best_t = float(MAX_DISTANCE)
    best = wp.int32(-1)
    for j in range(view_slot_count_in[view]):
        # Slots come nearest first: once one lies wholly behind the hit, so do all the rest.
        if view_near_in[view, j] >= best_t * forward:
            break
        box = view_box_in[view, j]
        if px < box[0] or py < box[1] or px > box[2] or py > box[3]:
            continue
        k = view_slot_in[view, j]
        sphere = slot_sphere_in[k]
        center = wp.vec3(sphere[0], sphere[1], sphere[2])
        rel = ray_o - center
        if sphere[3] >= 0.0:
            b = wp.dot(center - ray_o, ray_d)
            perp = rel + ray_d * b
            disc = sphere[3] * sphere[3] - wp.dot(perp, perp)
            if disc < 0.0:
                continue
            root = wp.sqrt(disc)
            if b + root < 0.0 or b - root >= best_t:
                continue
        rot = slot_rot_in[k]
        t = shape_hit_distance(slot_type_in[k], slot_size_in[k], rot * rel, rot * ray_d)
        if t >= 0.0 and t < best_t:
            best_t = t
            best = k

    pixel_index = py * width + px
    if best < 0:
        rgb_out[view, 0, py, px] = look_noise(look_in, view, pixel_index, 0, wp.uint8(background_in[0]))
        rgb_out[view, 1, py, px] = look_noise(look_in, view, pixel_index, 1, wp.uint8(background_in[1]))
        rgb_out[view, 2, py, px] = look_noise(look_in, view, pixel_index, 2, wp.uint8(background_in[2]))
        if depth_out.shape[0] > 0:
            depth_out[view, py, px] = 0.0
        if shape_index_out.shape[0] > 0:
            shape_index_out[view, py, px] = -1
        return

    hit = ray_o + ray_d * best_t
    sphere = slot_sphere_in[best]
    rot = slot_rot_in[best]
    local_hit = rot * (hit - wp.vec3(sphere[0], sphere[1], sphere[2]))
    # Row vector times matrix applies the transpose: shape-to-world for the normal.
    normal = shape_normal(slot_type_in[best], slot_size_in[best], local_hit) * rot

    sky_weight = 0.5 * (wp.dot(normal, up_in) + 1.0)
    irradiance = ambient_ground_in + (ambient_sky_in - ambient_ground_in) * sky_weight
    n_dot_l = wp.dot(normal, to_light)
    if n_dot_l > 0.0:
        visibility = 1.0
        # Warp short-circuits "and": no shadow ray unless shadows are on.
        if shadows_in != 0 and _occluded(
            start,
            end,
            best,
            hit + normal * SHADOW_OFFSET,
            to_light,
            slot_sphere_in,
            slot_rot_in,
            slot_size_in,
            slot_type_in,
        ):
            visibility = shadow_light_fraction_in
        irradiance = irradiance + light_color * (n_dot_l * visibility)

    color = wp.cw_mul(look_albedo(look_in, best, slot_color_in[best]), irradiance)
    for channel in range(3):
        byte = _linear_to_srgb_byte(color[channel], srgb_table_in)
        rgb_out[view, channel, py, px] = look_noise(look_in, view, pixel_index, channel, byte)
    if depth_out.shape[0] > 0:
        depth_out[view, py, px] = best_t * forward
    if shape_index_out.shape[0] > 0:
        shape_index_out[view, py, px] = slot_shape_in[best]
