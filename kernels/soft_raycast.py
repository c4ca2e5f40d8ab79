"""Warp kernels of the differentiable (soft-coverage) camera, launched by :class:`monopick.diff.camera.SoftCamera`.

A hard ray caster's image is piecewise constant in the poses: a silhouette does not move under a small pose change
until it jumps a whole pixel, so its gradient is zero almost everywhere. Here each shape covers a pixel by

    alpha = 1 where the ray hits the shape,   alpha ~ exp(-(m / w)^2) where it misses (shifted to reach 0 at the
                                              margin, 4 w, beyond which a shape is not listed),
    m = min_t [sdf(o + t d) / t] * focal / forward   [px]

with ``sdf`` the shape's signed distance function, ``o + t d`` the pixel's ray (unit ``d``), ``forward`` the depth
along the viewing axis per unit of ray length and ``w`` the edge width [px]: ``m`` is how far, in pixels, the ray
passes outside the shape. Coverage is 1 up to the silhouette and falls smoothly outside it (slope 0 at the
silhouette, 0.37 at ``w``, 0.02 at ``2 w``), so the band moves with the pose, while inside the silhouette the image
is the hard camera's whatever ``w``. The pixel's colour composites the covering shapes front to back
(nearest first, at most :data:`LAYERS` of them), each lit as the hard camera lights it (hemispheric ambient plus a
Lambertian directional light, no shadows), over the background. As ``w -> 0`` every ``alpha`` becomes 0 or 1 and
the image becomes the hard camera's, pixel for pixel.

Two launches:

1. :func:`soft_layers` (no gradient): per pixel, the nearest hit and, in front of it, the ``LAYERS - 1`` near
   misses that cover most (shapes the ray passes within the margin of), each with the minimiser ``t*`` of its
   pixel gap ``sdf / t`` along the ray (golden-section search: it is quasi-convex for a convex shape);
2. :func:`soft_shade` (differentiable): per pixel, coverage, shading and compositing of those layers as functions of
   the camera pose, the shape poses and the shape colours. Its gradient takes ``t*`` as fixed, which is exact at
   the minimiser (the envelope theorem: ``d/dθ min_t f(t, θ) = ∂f/∂θ`` at ``t*``).

Soft shapes: box, sphere, capsule, straight cylinder (exact SDFs). Planes, cones and ellipsoids cover hard
(``alpha`` 0 or 1, no gradient through their silhouettes; their colours still get gradients).
"""

from __future__ import annotations

import warp as wp

from .raycast import (
    GEO_BOX,
    GEO_CAPSULE,
    GEO_CYLINDER,
    GEO_SPHERE,
    MAX_DISTANCE,
    _bounding_radius,
    _hit_box,
    _hit_cylinder,
    _hit_shape,
    _shape_normal,
)

LAYERS = wp.constant(4)
"""Shapes composited per pixel: the nearest hit and up to three near misses in front of it (those that cover most,
if more pass the ray), nearest first."""
SEARCH_STEPS = wp.constant(40)
"""Golden-section steps of the ``t*`` search: the bracket shrinks to 0.618^40 ~ 4e-9 of the bounding chord."""
NEAR = wp.constant(1.0e-3)
"""Rays start this far [m] in front of the camera."""


@wp.func
def soft_shape(geo_type: int) -> bool:
    return geo_type == GEO_BOX or geo_type == GEO_SPHERE or geo_type == GEO_CAPSULE or geo_type == GEO_CYLINDER  # noqa: SIM109 (Warp kernels have no `in`)


@wp.func
def shape_sdf(geo_type: int, size: wp.vec3, p: wp.vec3) -> float:
    """Signed distance [m] from the shape-frame point ``p`` to a soft shape (negative inside)."""
    d = float(0.0)
    if geo_type == GEO_BOX:
        q = wp.vec3(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
        outside = wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0))
        d = wp.length(outside) + wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
    elif geo_type == GEO_SPHERE:
        d = wp.length(p) - size[0]
    elif geo_type == GEO_CAPSULE:
        d = wp.length(p - wp.vec3(0.0, 0.0, wp.clamp(p[2], -size[1], size[1]))) - size[0]
    elif geo_type == GEO_CYLINDER:
        radial = wp.sqrt(p[0] * p[0] + p[1] * p[1]) - size[0]
        axial = wp.abs(p[2]) - size[1]
        beyond = wp.vec2(wp.max(radial, 0.0), wp.max(axial, 0.0))
        d = wp.length(beyond) + wp.min(wp.max(radial, axial), 0.0)
    return d


@wp.func
def axis_closest(o: wp.vec3, d: wp.vec3, half_height: float) -> wp.vec3:
    """The point of the segment ``z in [-half_height, half_height]`` of the shape's z axis closest to the line
    ``o + t d`` (unit ``d``), in the shape frame: an explicit function of the ray, so that what depends on it
    differentiates exactly."""
    b = d[2]
    denominator = 1.0 - b * b
    s = float(0.0)
    if denominator > 1.0e-9:
        s = (o[2] - b * wp.dot(d, o)) / denominator
    return wp.vec3(0.0, 0.0, wp.clamp(s, -half_height, half_height))


@wp.func
def line_point_closest(o: wp.vec3, d: wp.vec3, q: wp.vec3) -> wp.vec3:
    """The point of the line ``o + t d`` (unit ``d``) closest to ``q``."""
    return o + d * wp.dot(q - o, d)


@wp.func
def near_miss_normal(geo_type: int, size: wp.vec3, p: wp.vec3, o: wp.vec3, d: wp.vec3) -> wp.vec3:
    """Shape-frame unit normal to light a ray ``o + t d`` (shape frame) that passes the shape, with ``p`` its point
    at the minimiser ``t*``. Curved shapes use the ray's closest approach to their centre or axis, an explicit
    function of the ray and the pose (so the gradient is exact; a function of ``t*`` would miss how ``t*`` moves),
    which at the silhouette is the normal where the ray grazes: the colour carries on from the hit inside. A box
    (and a cylinder's caps) lights with the face through which the ray enters the shape grown by the miss distance:
    a front face, constant."""
    n = wp.vec3(0.0, 0.0, 1.0)
    if geo_type == GEO_BOX:
        # The face through which the ray enters the box grown by its miss distance: a front face, the one the hit
        # just inside the silhouette lights with.
        grown = size + wp.vec3(1.0, 1.0, 1.0) * (1.0001 * wp.max(shape_sdf(geo_type, size, p), 0.0) + 1.0e-7)
        t_grown = _hit_box(o, d, grown)
        if t_grown >= 0.0:
            n = _shape_normal(geo_type, grown, o + d * t_grown)
    elif geo_type == GEO_SPHERE:
        n = line_point_closest(o, d, wp.vec3(0.0, 0.0, 0.0))
    elif geo_type == GEO_CAPSULE:
        axis = axis_closest(o, d, size[1])
        n = line_point_closest(o, d, axis) - axis
    elif geo_type == GEO_CYLINDER:
        # A cap or the side, as the ray enters the cylinder grown by its miss distance; the side's normal from the
        # closest approach to the axis (smooth), a cap's is constant.
        grow = 1.0001 * wp.max(shape_sdf(geo_type, size, p), 0.0) + 1.0e-7
        grown = wp.vec3(size[0] + grow, size[1] + grow, 0.0)
        entry = _hit_cylinder(o, d, grown[0], grown[1])
        cap = False
        if entry >= 0.0:
            cap = _shape_normal(geo_type, grown, o + d * entry)[2] != 0.0
        if cap:
            n = wp.vec3(0.0, 0.0, wp.sign(o[2] + d[2] * entry))
        else:
            q = line_point_closest(o, d, axis_closest(o, d, size[1]))
            n = wp.vec3(q[0], q[1], 0.0)
    return wp.normalize(n)


@wp.func
def to_shape(pose: wp.transform, p: wp.vec3) -> wp.vec3:
    """World point -> shape frame."""
    return wp.quat_rotate_inv(wp.transform_get_rotation(pose), p - wp.transform_get_translation(pose))


@wp.func
def pixel_gap(geo_type: int, size: wp.vec3, pose: wp.transform, o: wp.vec3, d: wp.vec3, t: float) -> float:
    """``sdf(o + t d) / t``: the shape's distance from the ray's point at ``t`` over the ray length there, which
    times ``focal / forward`` is pixels; quasi-convex in ``t`` (the sdf of a convex shape is convex along a line)."""
    return shape_sdf(geo_type, size, to_shape(pose, o + d * t)) / t


@wp.func
def pixel_ray_direction(pose: wp.transform, px: int, py: int, width: int, height: int, inv_focal: float) -> wp.vec4:
    """Unit world direction of the ray through pixel centre ``(px, py)`` (xyz) and ``1 / |dir_camera|`` (w): the
    factor that turns ray length into depth along the viewing axis."""
    dir_cam = wp.vec3(
        (float(px) + 0.5 - 0.5 * float(width)) * inv_focal,
        (0.5 * float(height) - float(py) - 0.5) * inv_focal,
        -1.0,
    )
    forward = 1.0 / wp.length(dir_cam)
    d = wp.quat_rotate(wp.transform_get_rotation(pose), dir_cam * forward)
    return wp.vec4(d[0], d[1], d[2], forward)


@wp.kernel(enable_backward=False)
def soft_layers(
    camera_pose_in: wp.array(dtype=wp.transform),
    shape_pose_in: wp.array2d(dtype=wp.transform),
    shape_type_in: wp.array(dtype=wp.int32),
    shape_size_in: wp.array(dtype=wp.vec3),
    inv_focal_in: float,
    margin_px_in: float,
    width_in: int,
    layer_shape_out: wp.array4d(dtype=wp.int32),
    layer_t_cover_out: wp.array4d(dtype=float),
    layer_t_shade_out: wp.array4d(dtype=float),
):
    """Per pixel of view ``v`` (world ``v``): the nearest :data:`LAYERS` shapes whose ray passes within
    ``margin_px_in`` pixels of them, by the depth at which they are seen; ``layer_shape_out`` -1 past the last.

    Shapes: ``shape_pose_in`` (V, S) world poses, ``shape_type_in`` / ``shape_size_in`` (S,) ``newton.GeoType`` and
    size parameters. ``layer_t_cover_out``: the ray parameter [m] where coverage is measured (``t*``; -1 for a hard
    hit, covered fully), ``layer_t_shade_out``: the hit's ``t``, or for a miss its centre's distance along the ray
    (for :func:`soft_shade`'s depth). All layer arrays (V, H, W, LAYERS).
    """
    view, index = wp.tid()
    height = layer_shape_out.shape[1]
    px = index % width_in
    py = index // width_in
    camera = camera_pose_in[view]
    ray = pixel_ray_direction(camera, px, py, width_in, height, inv_focal_in)
    d = wp.vec3(ray[0], ray[1], ray[2])
    forward = ray[3]
    o = wp.transform_get_translation(camera)
    focal = 1.0 / inv_focal_in

    # Pass 1: the nearest hit; nothing behind it shows, whatever passes near the ray there.
    hit_t = float(MAX_DISTANCE)
    hit_shape = int(-1)
    for s in range(shape_pose_in.shape[1]):
        pose = shape_pose_in[view, s]
        local_o = to_shape(pose, o)
        local_d = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
        t_hit = _hit_shape(shape_type_in[s], shape_size_in[s], local_o, local_d)
        if t_hit >= NEAR and t_hit < hit_t:
            hit_t = t_hit
            hit_shape = s
    # Pass 2: the near misses in front of it, up to LAYERS - 1 of them (t* of each found by a golden-section
    # search of its quasi-convex pixel gap along the ray, inside the bounding sphere widened by the margin).
    keep_shape = wp.vec4i(-1, -1, -1, -1)
    keep_gap = wp.vec4(MAX_DISTANCE, MAX_DISTANCE, MAX_DISTANCE, MAX_DISTANCE)
    keep_cover = wp.vec4(0.0, 0.0, 0.0, 0.0)
    keep_shade = wp.vec4(MAX_DISTANCE, MAX_DISTANCE, MAX_DISTANCE, MAX_DISTANCE)
    for s in range(shape_pose_in.shape[1]):
        geo_type = shape_type_in[s]
        if not soft_shape(geo_type):
            continue
        pose = shape_pose_in[view, s]
        size = shape_size_in[s]
        centre = wp.transform_get_translation(pose)
        along = wp.dot(centre - o, d)
        if along <= NEAR:
            continue
        radius = _bounding_radius(geo_type, size) + margin_px_in * along * forward / focal
        perp = wp.length(o + d * along - centre)
        if perp > radius:
            continue
        half = wp.sqrt(radius * radius - perp * perp)
        lo = wp.max(along - half, NEAR)
        hi = along + half
        golden = 0.6180339887
        a = hi - golden * (hi - lo)
        b = lo + golden * (hi - lo)
        fa = pixel_gap(geo_type, size, pose, o, d, a)
        fb = pixel_gap(geo_type, size, pose, o, d, b)
        for _step in range(SEARCH_STEPS):
            if fa < fb:
                hi = b
                b = a
                fb = fa
                a = hi - golden * (hi - lo)
                fa = pixel_gap(geo_type, size, pose, o, d, a)
            else:
                lo = a
                a = b
                fa = fb
                b = lo + golden * (hi - lo)
                fb = pixel_gap(geo_type, size, pose, o, d, b)
        t_star = 0.5 * (lo + hi)
        m_px = pixel_gap(geo_type, size, pose, o, d, t_star) * focal / forward
        if s == hit_shape:
            continue
        if m_px <= 0.0 or m_px > margin_px_in or t_star >= hit_t:
            continue
        # Keep the LAYERS - 1 that cover most (smallest gap): the one about to become the hit is never dropped.
        if m_px < keep_gap[LAYERS - 2]:
            slot = int(LAYERS - 2)
            for k in range(LAYERS - 2):
                j = LAYERS - 3 - k
                if m_px < keep_gap[j]:
                    keep_gap[j + 1] = keep_gap[j]
                    keep_cover[j + 1] = keep_cover[j]
                    keep_shape[j + 1] = keep_shape[j]
                    slot = j
            keep_gap[slot] = m_px
            keep_cover[slot] = t_star
            keep_shape[slot] = s
    # Composite order: nearest first (a bubble sort of the kept misses by t*; empty slots sort last).
    for _sweep in range(LAYERS - 2):
        for j in range(LAYERS - 2):
            if keep_shape[j + 1] >= 0 and (keep_shape[j] < 0 or keep_cover[j + 1] < keep_cover[j]):
                shape_j = keep_shape[j]
                cover_j = keep_cover[j]
                keep_shape[j] = keep_shape[j + 1]
                keep_cover[j] = keep_cover[j + 1]
                keep_shape[j + 1] = shape_j
                keep_cover[j + 1] = cover_j
    # A miss's shade slot holds its centre's distance along the ray, off the tape: soft_shade moves the miss's
    # depth with its centre by the difference (the ray's depth at t* stays where the search found it).
    for j in range(LAYERS - 1):
        if keep_shape[j] >= 0:
            keep_shade[j] = wp.dot(wp.transform_get_translation(shape_pose_in[view, keep_shape[j]]) - o, d)
    # The hit closes the list, after the misses kept in front of it.
    if hit_shape >= 0:
        placed = int(0)
        for k in range(LAYERS - 1):
            if keep_shape[k] >= 0:
                placed = k + 1
        keep_shape[placed] = hit_shape
        keep_cover[placed] = -1.0  # marks the hit: it covers fully, and soft_shade finds its hit point again
        keep_shade[placed] = hit_t
    for k in range(LAYERS):
        layer_shape_out[view, py, px, k] = keep_shape[k]
        layer_t_cover_out[view, py, px, k] = keep_cover[k]
        layer_t_shade_out[view, py, px, k] = keep_shade[k]


@wp.kernel
def soft_shade(
    camera_pose_in: wp.array(dtype=wp.transform),
    shape_pose_in: wp.array2d(dtype=wp.transform),
    shape_color_in: wp.array2d(dtype=wp.vec3),
    shape_type_in: wp.array(dtype=wp.int32),
    shape_size_in: wp.array(dtype=wp.vec3),
    layer_shape_in: wp.array4d(dtype=wp.int32),
    layer_t_cover_in: wp.array4d(dtype=float),
    layer_t_shade_in: wp.array4d(dtype=float),
    inv_focal_in: float,
    edge_px_in: float,
    margin_px_in: float,
    up_in: wp.vec3,
    ambient_sky_in: wp.vec3,
    ambient_ground_in: wp.vec3,
    to_light_in: wp.vec3,
    light_color_in: wp.vec3,
    background_in: wp.vec3,
    rgb_out: wp.array4d(dtype=float),
    depth_out: wp.array3d(dtype=float),
):
    """Composite the layers of :func:`soft_layers`: linear RGB (V, 3, H, W) in ``rgb_out`` and the expected depth
    along the viewing axis [m] (V, H, W) in ``depth_out`` (0 where nothing covers). ``shape_color_in`` (V, S) is
    linear-RGB albedo, ``background_in`` linear RGB, ``edge_px_in`` the edge width ``w`` [px] (> 0)."""
    view, index = wp.tid()
    height = rgb_out.shape[2]
    width = rgb_out.shape[3]
    px = index % width
    py = index // width
    camera = camera_pose_in[view]
    ray = pixel_ray_direction(camera, px, py, width, height, inv_focal_in)
    d = wp.vec3(ray[0], ray[1], ray[2])
    forward = ray[3]
    o = wp.transform_get_translation(camera)
    focal = 1.0 / inv_focal_in
    cutoff = wp.exp(-(margin_px_in / edge_px_in) * (margin_px_in / edge_px_in))

    color = wp.vec3(0.0, 0.0, 0.0)
    depth = float(0.0)
    transmittance = float(1.0)
    for k in range(LAYERS):
        s = layer_shape_in[view, py, px, k]
        if s >= 0:
            pose = shape_pose_in[view, s]
            geo_type = shape_type_in[s]
            size = shape_size_in[s]
            t_cover = layer_t_cover_in[view, py, px, k]
            t_shade = layer_t_shade_in[view, py, px, k]
            t_depth = t_shade
            alpha = float(1.0)
            if t_cover > 0.0:  # a near miss, at the t* that minimises its pixel gap (fixed: the envelope theorem)
                m_px = pixel_gap(geo_type, size, pose, o, d, t_cover) * focal / forward
                # Its depth: t* moved as its centre moves along the ray (t_shade holds where the centre was).
                t_depth = t_cover + wp.dot(wp.transform_get_translation(pose) - o, d) - t_shade
                t_shade = t_cover
                # A Gaussian falloff: 1 with zero slope at the silhouette (no kink where the hit takes over),
                # shifted to reach 0 exactly at the margin, where soft_layers stops listing the shape (no jump).
                u = m_px / edge_px_in
                alpha = wp.max((wp.exp(-u * u) - cutoff) / (1.0 - cutoff), 0.0)
            else:  # the hit, found again as a function of the poses, so that its depth and shading differentiate
                local_o = to_shape(pose, o)
                local_d = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
                t_again = _hit_shape(geo_type, size, local_o, local_d)
                if t_again >= NEAR:
                    t_shade = t_again
                t_depth = t_shade
            local = to_shape(pose, o + d * t_shade)
            local_normal = wp.vec3(0.0, 0.0, 1.0)
            if t_cover > 0.0:
                local_d = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
                local_normal = near_miss_normal(geo_type, size, local, to_shape(pose, o), local_d)
            else:
                local_normal = _shape_normal(geo_type, size, local)
            normal = wp.quat_rotate(wp.transform_get_rotation(pose), local_normal)
            sky_weight = 0.5 * (wp.dot(normal, up_in) + 1.0)
            irradiance = ambient_ground_in + (ambient_sky_in - ambient_ground_in) * sky_weight
            irradiance = irradiance + light_color_in * wp.max(wp.dot(normal, to_light_in), 0.0)
            weight = transmittance * alpha
            color = color + wp.cw_mul(shape_color_in[view, s], irradiance) * weight
            depth = depth + t_depth * forward * weight
            transmittance = transmittance * (1.0 - alpha)
    color = color + background_in * transmittance
    rgb_out[view, 0, py, px] = color[0]
    rgb_out[view, 1, py, px] = color[1]
    rgb_out[view, 2, py, px] = color[2]
    depth_out[view, py, px] = depth
