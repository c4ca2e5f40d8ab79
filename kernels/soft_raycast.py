"""Warp kernels of the differentiable (soft-coverage) camera, launched by :class:`monopick.diff.camera.SoftCamera`.

A hard ray caster's image is piecewise constant in the poses: a silhouette does not move under a small pose change
until it jumps a whole pixel, so its gradient is zero almost everywhere. Here each shape covers a pixel by

    alpha = exp(-(m / w)^2) / 2        where the ray misses the shape (m > 0),
    alpha = 1 - exp(-(m / w)^2) / 2    where it hits it (m < 0),
    m = min_t [sdf(o + t d) / t] * focal / forward   [px]

with ``sdf`` the shape's signed distance function, ``o + t d`` the pixel's ray (unit ``d``), ``forward`` the depth
along the viewing axis per unit of ray length and ``w`` the edge width [px]: ``m`` is how far, in pixels, the ray
passes outside the shape (negative: how deep inside its silhouette). Coverage is 1/2 on the silhouette, symmetric
about it, smooth (zero slope there) and shifted to reach 0 and 1 exactly at the margin ``4 w`` (0.18 and 0.82 at
``w``), so the soft silhouette moves with the pose and stays centred on the hard one: an image loss against a hard
image is least at the true pose. Where two visible faces of a box meet, their light is blended the same way, so
edges inside a silhouette move smoothly too. The pixel's colour composites the covering shapes front to back
(nearest first, at most :data:`LAYERS` of them), each lit as the hard camera lights it (hemispheric ambient plus a
Lambertian directional light, no shadows), over the background. As ``w -> 0`` every ``alpha`` becomes 0 or 1 and
the image becomes the hard camera's, pixel for pixel.

Not smoothed: the curve where two shapes interpenetrate (a resting cube sunk 0.1 mm into the table keeps a hard
sliver at its foot: the ray meets its buried part just behind the table), a cylinder's rim between cap and side,
and planes, cones and ellipsoids (hard coverage, no silhouette gradient; their colours still get gradients).

Two launches:

1. :func:`soft_layers` (no gradient): per pixel, the nearest hit, the :data:`NEAR_MISSES` near misses in front
   of it that cover most (shapes the ray passes within the margin of) and, where the hit is within the margin of
   its silhouette, the second hit behind it; each with the minimiser ``t*`` of its pixel gap ``sdf / t`` along
   the ray (golden-section search: it is quasi-convex for a convex shape);
2. :func:`soft_shade` (differentiable): per pixel, coverage, shading and compositing of those layers as functions of
   the camera pose, the shape poses and the shape colours. Its gradient takes ``t*`` as fixed, which is exact at
   the minimiser (the envelope theorem: ``d/dθ min_t f(t, θ) = ∂f/∂θ`` at ``t*``) for the coverage; what else
   depends on where the ray passes (a curved shape's normal, a box's light) is an explicit function of the ray and
   the pose (:func:`near_miss_normal`, :func:`box_miss_distance`), which moves as ``t*`` moves.

Soft shapes: box, sphere, capsule, straight cylinder (exact SDFs).
"""

from __future__ import annotations

import warp as wp

from .raycast import (
    GEO_BOX,
    GEO_CAPSULE,
    GEO_CYLINDER,
    GEO_SPHERE,
    MAX_DISTANCE,
    bounding_radius,
    pixel_ray_direction,
    shape_hit_distance,
    shape_normal,
)

LAYERS = wp.constant(5)
"""Shapes composited per pixel, nearest first: up to :data:`NEAR_MISSES` near misses in front of the nearest hit
(those that cover most, if more pass the ray), the hit, and the second hit where the first covers partly."""
NEAR_MISSES = wp.constant(3)
layer_ints = wp.types.vector(length=5, dtype=wp.int32)
layer_floats = wp.types.vector(length=5, dtype=wp.float32)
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
def front_face(n: wp.vec3, best: wp.vec3, d: wp.vec3) -> wp.vec3:
    """``n`` if it faces the ray ``d`` more than ``best`` does."""
    if wp.dot(n, d) < wp.dot(best, d):
        return n
    return best


@wp.func
def near_miss_normal(geo_type: int, size: wp.vec3, p: wp.vec3, o: wp.vec3, d: wp.vec3) -> wp.vec3:
    """Shape-frame unit normal to light a ray ``o + t d`` (shape frame) that passes the shape, with ``p`` its point
    at the minimiser ``t*``: the normal the hit just inside the silhouette lights with, so that a pixel's colour
    does not jump as the silhouette crosses it. Curved surfaces use the ray's closest approach to their centre or
    axis, an explicit function of the ray and the pose (so the gradient is exact; a function of ``t*`` would miss
    how ``t*`` moves), which at the silhouette is the normal where the ray grazes. A cylinder's caps: of the faces
    the closest point lies on, the one that faces the ray most, which along a silhouette edge is its front face
    (the other is a back face). Boxes: :func:`box_light`."""
    n = wp.vec3(0.0, 0.0, 1.0)
    if geo_type == GEO_SPHERE:
        n = line_point_closest(o, d, wp.vec3(0.0, 0.0, 0.0))
    elif geo_type == GEO_CAPSULE:
        axis = axis_closest(o, d, size[1])
        n = line_point_closest(o, d, axis) - axis
    elif geo_type == GEO_CYLINDER:
        q = line_point_closest(o, d, axis_closest(o, d, size[1]))
        side = wp.normalize(wp.vec3(q[0], q[1], 0.0))
        n = side
        if wp.abs(p[2]) > size[1]:
            cap = wp.vec3(0.0, 0.0, wp.sign(p[2]))
            n = cap
            if p[0] * p[0] + p[1] * p[1] > size[0] * size[0]:  # beside the rim: the face that faces the ray
                n = front_face(side, cap, d)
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
def irradiance(
    rotation: wp.quat, local_normal: wp.vec3, up: wp.vec3, ambient_sky: wp.vec3, ambient_ground: wp.vec3,
    to_light: wp.vec3, light_color: wp.vec3,
) -> wp.vec3:  # fmt: skip
    """Light reaching a surface of shape-frame normal ``local_normal``, as the hard camera lights it: hemispheric
    ambient plus a Lambertian directional light."""
    normal = wp.quat_rotate(rotation, local_normal)
    sky_weight = 0.5 * (wp.dot(normal, up) + 1.0)
    light = ambient_ground + (ambient_sky - ambient_ground) * sky_weight
    return light + light_color * wp.max(wp.dot(normal, to_light), 0.0)


@wp.func
def soft_falloff(m_px: float, edge_px: float, cutoff: float) -> float:
    """``exp(-(m / w)^2)`` shifted to reach 0 at the margin (where ``exp`` is ``cutoff``): 1 with zero slope at 0."""
    u = m_px / edge_px
    return wp.max((wp.exp(-u * u) - cutoff) / (1.0 - cutoff), 0.0)


@wp.func
def box_face_axis(size: wp.vec3, p: wp.vec3) -> int:
    """The axis of the box face that the surface point ``p`` lies on."""
    face = int(0)
    for k in range(1, 3):
        if wp.abs(p[k]) - size[k] > wp.abs(p[face]) - size[face]:
            face = k
    return face


@wp.func
def box_front_face(size: wp.vec3, p: wp.vec3, d: wp.vec3) -> int:
    """For a ray ``d`` passing a box at ``p`` (outside it): of the faces whose planes ``p`` is beyond, the axis of
    the one that faces the ray most; along a silhouette edge, its front face (the other is a back face), the face
    that the hit just inside the silhouette lies on."""
    face = box_face_axis(size, p)
    facing = float(0.0)
    for k in range(3):
        if wp.abs(p[k]) > size[k] and wp.sign(p[k]) * d[k] < facing:
            face = k
            facing = wp.sign(p[k]) * d[k]
    return face


@wp.func
def box_light(
    rotation: wp.quat, size: wp.vec3, p: wp.vec3, face: int, local_d: wp.vec3, px_per_m: float, edge_px: float,
    cutoff: float, up: wp.vec3, ambient_sky: wp.vec3, ambient_ground: wp.vec3, to_light: wp.vec3,
    light_color: wp.vec3,
) -> wp.vec3:  # fmt: skip
    """Light on the box face of axis ``face`` at its point nearest ``p`` (shape frame), with each neighbouring
    front face across an edge blended in by ``0.5 * falloff`` of the pixel distance to that edge: two visible faces
    meet at an even mix, so an edge inside the silhouette moves smoothly with the pose, and a ray just outside the
    silhouette is lit as the hit just inside it (a near miss passes ``p`` off the box, a hit on it)."""
    q = wp.vec3(wp.clamp(p[0], -size[0], size[0]), wp.clamp(p[1], -size[1], size[1]), wp.clamp(p[2], -size[2], size[2]))
    own_normal = wp.vec3(0.0, 0.0, 0.0)
    own_normal[face] = wp.sign(p[face])
    own = irradiance(rotation, own_normal, up, ambient_sky, ambient_ground, to_light, light_color)
    light = own
    for k in range(3):
        if k != face and wp.sign(q[k]) * local_d[k] < 0.0:
            across = wp.vec3(0.0, 0.0, 0.0)
            across[k] = wp.sign(q[k])
            blend = 0.5 * soft_falloff((size[k] - wp.abs(q[k])) * px_per_m, edge_px, cutoff)
            other = irradiance(rotation, across, up, ambient_sky, ambient_ground, to_light, light_color)
            light = light + (other - own) * blend
    return light


@wp.func
def box_piece(lo: wp.vec3, ld: wp.vec3, size: wp.vec3, piece: int) -> wp.vec2:
    """Piece ``piece`` (0..5: face axis ``piece % 3``, sign + for 0..2, - for 3..5) of a box's gap along a ray in
    the box frame, as ``(a, b)`` of ``a u + b`` in the inverse distance ``u``."""
    k = piece % 3
    sgn = 1.0
    if piece >= 3:
        sgn = -1.0
    return wp.vec2(sgn * lo[k] - size[k], sgn * ld[k])


@wp.func
def box_inside_gap(size: wp.vec3, pose: wp.transform, o: wp.vec3, d: wp.vec3, t_in: float) -> float:
    """``min_t sdf / t`` for a ray through a box, as an explicit function of the pose: with ``u = 1 / t`` each face
    contributes ``|o_k u + d_k| - s_k u`` (shape frame), so the minimum of their maximum sits where two linear
    pieces cross, and there it is solved exactly from the two pieces active near ``1 / t_in`` (a value at fixed
    ``t_in`` would have the wrong derivative: the crossing moves with the pose)."""
    lo = to_shape(pose, o)
    ld = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
    u = 1.0 / t_in
    # The six pieces a u + b: faces k = 0, 1, 2 with the sign of o_k u + d_k either way.
    best = int(-1)
    best_value = float(-MAX_DISTANCE)
    a1 = float(0.0)
    b1 = float(0.0)
    for piece in range(6):
        ab = box_piece(lo, ld, size, piece)
        a = ab[0]
        b = ab[1]
        if a * u + b > best_value:
            best_value = a * u + b
            best = piece
            a1 = a
            b1 = b
    second_value = float(-MAX_DISTANCE)
    a2 = float(0.0)
    b2 = float(0.0)
    for piece in range(6):
        ab = box_piece(lo, ld, size, piece)
        a = ab[0]
        b = ab[1]
        if piece != best and a * a1 < 0.0 and a * u + b > second_value:
            second_value = a * u + b
            a2 = a
            b2 = b
    gap = best_value
    if second_value > -MAX_DISTANCE:
        crossing = (b2 - b1) / (a1 - a2)
        gap = a1 * crossing + b1
    return gap


@wp.func
def cylinder_inside_gap(size: wp.vec3, pose: wp.transform, o: wp.vec3, d: wp.vec3, t_in: float) -> float:
    """:func:`box_inside_gap` for a cylinder (radius ``size[0]``, half height ``size[1]``): in ``u = 1 / t`` the
    side contributes ``|A u + B| - R u`` (smooth), each cap ``+-(o_z u + d_z) - h u``; where the minimum of their
    maximum is a crossing of the side and a cap, or of the two caps, it is solved exactly there."""
    lo = to_shape(pose, o)
    ld = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
    u = 1.0 / t_in
    big_a = wp.vec2(lo[0], lo[1])
    big_b = wp.vec2(ld[0], ld[1])
    radius = size[0]
    side = wp.length(big_a * u + big_b) - radius * u
    # the cap piece that is larger at u, and the other
    c1 = lo[2] - size[1]
    e1 = ld[2]
    c2 = -lo[2] - size[1]
    e2 = -ld[2]
    if c2 * u + e2 > c1 * u + e1:
        c1 = -lo[2] - size[1]
        e1 = -ld[2]
        c2 = lo[2] - size[1]
        e2 = ld[2]
    cap = c1 * u + e1
    tolerance = 1.0e-5
    gap = wp.max(side, cap)
    if wp.abs(side - cap) < tolerance:  # the side crosses a cap: |A u + B|^2 = ((c + R) u + e)^2
        k = c1 + radius
        qa = wp.dot(big_a, big_a) - k * k
        qb = 2.0 * (wp.dot(big_a, big_b) - k * e1)
        qc = wp.dot(big_b, big_b) - e1 * e1
        root = u
        if wp.abs(qa) > 1.0e-12:
            disc = wp.sqrt(wp.max(qb * qb - 4.0 * qa * qc, 0.0))
            r1 = (-qb + disc) / (2.0 * qa)
            r2 = (-qb - disc) / (2.0 * qa)
            root = r1
            if wp.abs(r2 - u) < wp.abs(r1 - u):
                root = r2
        elif wp.abs(qb) > 1.0e-12:
            root = -qc / qb
        gap = c1 * root + e1
    elif cap > side and wp.abs(cap - (c2 * u + e2)) < tolerance:  # the two caps cross (the ray runs along the axis)
        gap = c1 * (e2 - e1) / (c1 - c2) + e1
    return gap


@wp.func
def box_miss_distance(size: wp.vec3, pose: wp.transform, o: wp.vec3, d: wp.vec3, t_star: float) -> float:
    """Where [m along the ray] a ray that passes a box comes closest to it in pixels, as an explicit function of the
    ray and the pose: the ``t*`` of :func:`gap_minimiser`, found again. Beyond two of the box's face planes the
    gap is the distance to an edge's line over ``t``, ``|A u + B|`` in ``u = 1 / t`` (beyond three, to a corner's
    point), least at ``u = -A.B / |A|^2``; the light at a near miss depends on where along the edge the ray passes
    (:func:`box_light` blends faces by the distance to their edges), and a point at a fixed ``t*`` would miss how
    ``t*`` moves with the pose. Elsewhere (beside a face: a minimiser at the chord's end), ``t_star`` itself."""
    lo = to_shape(pose, o)
    ld = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
    p = lo + ld * t_star
    corner = wp.vec3(0.0, 0.0, 0.0)
    along = wp.vec3(0.0, 0.0, 0.0)
    beyond = int(0)
    for k in range(3):
        if wp.abs(p[k]) > size[k]:
            corner[k] = wp.sign(p[k]) * size[k]
            beyond += 1
        else:
            along[k] = 1.0
    big_a = lo - corner
    big_b = ld
    if beyond == 2:  # the edge's line: the components across it
        big_a = wp.cross(big_a, along)
        big_b = wp.cross(big_b, along)
    t = t_star
    ab = wp.dot(big_a, big_b)
    if beyond >= 2 and ab < 0.0:
        t = -wp.dot(big_a, big_a) / ab
    return t


@wp.func
def ray_chord(geo_type: int, size: wp.vec3, pose: wp.transform, o: wp.vec3, d: wp.vec3, widen_per_m: float):
    """The part ``[lo, hi]`` of the ray inside the shape's bounding sphere widened by ``widen_per_m`` per metre of
    depth (``hi < lo`` where it misses)."""
    centre = wp.transform_get_translation(pose)
    along = wp.dot(centre - o, d)
    radius = bounding_radius(geo_type, size) + widen_per_m * wp.max(along, 0.0)
    perp = wp.length(o + d * along - centre)
    lo = float(1.0)
    hi = float(0.0)
    if along > NEAR and perp < radius:
        half = wp.sqrt(radius * radius - perp * perp)
        lo = wp.max(along - half, NEAR)
        hi = along + half
    return wp.vec2(lo, hi)


@wp.func
def gap_minimiser(geo_type: int, size: wp.vec3, pose: wp.transform, o: wp.vec3, d: wp.vec3, lo: float, hi: float):
    """The ``t`` in ``[lo, hi]`` minimising the quasi-convex pixel gap, by golden-section search."""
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
    return 0.5 * (lo + hi)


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
    """Per pixel of view ``v`` (world ``v``): the shapes that cover it, nearest first (:data:`LAYERS` at most;
    ``layer_shape_out`` -1 past the last).

    Shapes: ``shape_pose_in`` (V, S) world poses, ``shape_type_in`` / ``shape_size_in`` (S,) ``newton.GeoType`` and
    size parameters. ``layer_t_cover_out``: where coverage is measured, ``t* > 0`` [m] along the ray for a near
    miss, ``-t*`` for a hit near its silhouette (``t*`` minimises its pixel gap, here negative: the ray's depth
    inside), 0 for a hit that covers fully. ``layer_t_shade_out``: a hit's ``t``, or a miss's centre's distance
    along the ray (for :func:`soft_shade`'s depth). All layer arrays (V, H, W, LAYERS).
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

    # Pass 1: the two nearest hits; nothing behind the second shows, whatever passes near the ray there.
    hit_t = float(MAX_DISTANCE)
    hit_shape = int(-1)
    behind_t = float(MAX_DISTANCE)
    behind_shape = int(-1)
    for s in range(shape_pose_in.shape[1]):
        pose = shape_pose_in[view, s]
        local_o = to_shape(pose, o)
        local_d = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
        t_hit = shape_hit_distance(shape_type_in[s], shape_size_in[s], local_o, local_d)
        if t_hit >= NEAR and t_hit < behind_t:
            if t_hit < hit_t:
                behind_t = hit_t
                behind_shape = hit_shape
                hit_t = t_hit
                hit_shape = s
            else:
                behind_t = t_hit
                behind_shape = s
    # The nearest hit covers partly near its own silhouette (then the second hit shows behind it): t_in is where the
    # ray runs deepest inside it, in pixels.
    hit_t_in = float(0.0)
    seen_to = hit_t
    if hit_shape >= 0 and soft_shape(shape_type_in[hit_shape]):
        geo_type = shape_type_in[hit_shape]
        size = shape_size_in[hit_shape]
        pose = shape_pose_in[view, hit_shape]
        chord = ray_chord(geo_type, size, pose, o, d, 0.0)
        t_in = gap_minimiser(geo_type, size, pose, o, d, chord[0], chord[1])
        if -pixel_gap(geo_type, size, pose, o, d, t_in) * focal / forward < margin_px_in:
            hit_t_in = t_in
            seen_to = behind_t
    # Pass 2: the near misses in front of what shows (the nearest hit, or the second behind a partial one), up to
    # NEAR_MISSES of them.
    keep_shape = layer_ints(-1)
    keep_gap = layer_floats(MAX_DISTANCE)
    keep_cover = layer_floats(0.0)
    keep_shade = layer_floats(MAX_DISTANCE)
    for s in range(shape_pose_in.shape[1]):
        geo_type = shape_type_in[s]
        if s == hit_shape or not soft_shape(geo_type):
            continue
        pose = shape_pose_in[view, s]
        size = shape_size_in[s]
        chord = ray_chord(geo_type, size, pose, o, d, margin_px_in * forward / focal)
        # Only what is in front of the hit shows: just past the foot of a cube on the table, the ray's part before
        # the table passes nearest the cube at its end (without this bound the pixel would jump from the cube's
        # face to the table's colour as the foot crosses it).
        hi = wp.min(chord[1], seen_to)
        if hi <= chord[0]:
            continue
        # A shape the ray hits further on is occluded, not missed: where two surfaces meet (a cube's face and the
        # table under it) the ray passes within a hair of the one it does not hit first, which must not cover it.
        local_o = to_shape(pose, o)
        local_d = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
        if shape_hit_distance(geo_type, size, local_o, local_d) >= NEAR:
            continue
        t_star = gap_minimiser(geo_type, size, pose, o, d, chord[0], hi)
        m_px = pixel_gap(geo_type, size, pose, o, d, t_star) * focal / forward
        if m_px <= 0.0 or m_px > margin_px_in:
            continue
        # Keep the NEAR_MISSES that cover most (smallest gap): the one about to become the hit is never dropped.
        if m_px < keep_gap[NEAR_MISSES - 1]:
            slot = int(NEAR_MISSES - 1)
            for n in range(NEAR_MISSES - 1):
                j = NEAR_MISSES - 2 - n
                if m_px < keep_gap[j]:
                    keep_gap[j + 1] = keep_gap[j]
                    keep_cover[j + 1] = keep_cover[j]
                    keep_shape[j + 1] = keep_shape[j]
                    slot = j
            keep_gap[slot] = m_px
            keep_cover[slot] = t_star
            keep_shape[slot] = s
    # Composite order: nearest first (empty slots last).
    for _sweep in range(NEAR_MISSES - 1):
        for j in range(NEAR_MISSES - 1):
            if keep_shape[j + 1] >= 0 and (keep_shape[j] < 0 or keep_cover[j + 1] < keep_cover[j]):
                shape_j = keep_shape[j]
                cover_j = keep_cover[j]
                keep_shape[j] = keep_shape[j + 1]
                keep_cover[j] = keep_cover[j + 1]
                keep_shape[j + 1] = shape_j
                keep_cover[j + 1] = cover_j
    # A miss's shade slot holds its centre's distance along the ray, off the tape: soft_shade moves the miss's
    # depth with its centre by the difference (the ray's depth at t* stays where the search found it).
    for j in range(NEAR_MISSES):
        if keep_shape[j] >= 0:
            keep_shade[j] = wp.dot(wp.transform_get_translation(shape_pose_in[view, keep_shape[j]]) - o, d)
    # The hit goes in depth order among the misses (t_cover: minus its t_in where it covers partly, else 0); the
    # second hit, covering fully, closes the list behind a partial one.
    out_shape = layer_ints(-1)
    out_cover = layer_floats(0.0)
    out_shade = layer_floats(MAX_DISTANCE)
    n = int(0)
    hit_placed = hit_shape < 0
    for j in range(NEAR_MISSES):
        if keep_shape[j] >= 0:
            if not hit_placed and keep_cover[j] > hit_t:
                out_shape[n] = hit_shape
                out_cover[n] = -hit_t_in
                out_shade[n] = hit_t
                n += 1
                hit_placed = True
            out_shape[n] = keep_shape[j]
            out_cover[n] = keep_cover[j]
            out_shade[n] = keep_shade[j]
            n += 1
    if not hit_placed:
        out_shape[n] = hit_shape
        out_cover[n] = -hit_t_in
        out_shade[n] = hit_t
        n += 1
    if hit_t_in > 0.0 and behind_shape >= 0:
        out_shape[n] = behind_shape
        out_shade[n] = behind_t
    for k in range(LAYERS):
        layer_shape_out[view, py, px, k] = out_shape[k]
        layer_t_cover_out[view, py, px, k] = out_cover[k]
        layer_t_shade_out[view, py, px, k] = out_shade[k]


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
            # Coverage at the t* that minimises the pixel gap (held fixed: the envelope theorem): 1/2 at the
            # silhouette, falling to 0 at the margin outside (where soft_layers stops listing the shape: no jump)
            # and rising to 1 at the margin inside, with zero slope at both ends.
            if t_cover > 0.0:  # a near miss
                m_px = pixel_gap(geo_type, size, pose, o, d, t_cover) * focal / forward
                # Its depth: t* moved as its centre moves along the ray (t_shade holds where the centre was).
                t_depth = t_cover + wp.dot(wp.transform_get_translation(pose) - o, d) - t_shade
                t_shade = t_cover
                if geo_type == GEO_BOX:
                    t_shade = box_miss_distance(size, pose, o, d, t_cover)
                alpha = 0.5 * soft_falloff(m_px, edge_px_in, cutoff)
            else:  # a hit, found again as a function of the poses, so that its depth and shading differentiate
                if t_cover < 0.0:  # near its silhouette
                    gap = float(0.0)
                    if geo_type == GEO_BOX:
                        gap = box_inside_gap(size, pose, o, d, -t_cover)
                    elif geo_type == GEO_CYLINDER:
                        gap = cylinder_inside_gap(size, pose, o, d, -t_cover)
                    else:
                        gap = pixel_gap(geo_type, size, pose, o, d, -t_cover)
                    alpha = 1.0 - 0.5 * soft_falloff(-gap * focal / forward, edge_px_in, cutoff)
                local_o = to_shape(pose, o)
                local_d = wp.quat_rotate_inv(wp.transform_get_rotation(pose), d)
                t_again = shape_hit_distance(geo_type, size, local_o, local_d)
                if t_again >= NEAR:
                    t_shade = t_again
                t_depth = t_shade
            rotation = wp.transform_get_rotation(pose)
            local = to_shape(pose, o + d * t_shade)
            local_d = wp.quat_rotate_inv(rotation, d)
            light = wp.vec3(0.0, 0.0, 0.0)
            if geo_type == GEO_BOX:
                face = box_face_axis(size, local)
                if t_cover > 0.0:
                    face = box_front_face(size, local, local_d)
                light = box_light(
                    rotation, size, local, face, local_d, focal / (forward * t_shade), edge_px_in, cutoff, up_in,
                    ambient_sky_in, ambient_ground_in, to_light_in, light_color_in,
                )  # fmt: skip
            else:
                local_normal = shape_normal(geo_type, size, local)
                if t_cover > 0.0:
                    local_normal = near_miss_normal(geo_type, size, local, to_shape(pose, o), local_d)
                light = irradiance(rotation, local_normal, up_in, ambient_sky_in, ambient_ground_in, to_light_in,
                                   light_color_in)  # fmt: skip
            weight = transmittance * alpha
            color = color + wp.cw_mul(shape_color_in[view, s], light) * weight
            depth = depth + t_depth * forward * weight
            transmittance = transmittance * (1.0 - alpha)
    color = color + background_in * transmittance
    rgb_out[view, 0, py, px] = color[0]
    rgb_out[view, 1, py, px] = color[1]
    rgb_out[view, 2, py, px] = color[2]
    depth_out[view, py, px] = depth
