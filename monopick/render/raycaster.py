"""Batched ray-cast RGB camera: one pinhole view per world, all views in one render launch."""

from __future__ import annotations

import math
from collections.abc import Sequence

import newton
import numpy as np
import warp as wp

from monopick.kernels import raycast
from monopick.kernels.look import ViewLook
from monopick.render.shape_slots import world_slots

_MAX_IMAGE_SIDE = 4096
_DEFAULT_BACKGROUND = (0.62, 0.75, 0.88)
_DEFAULT_BLOCK_DIM = 128
_DEFAULT_PIXEL_TILE = (4, 8)
"""One GPU warp's 32 pixels as 4 wide x 8 high, in blocks of 128 threads: neighbouring rays meet the same shapes
(the H100 timing against rows is in ``benchmarks/RESULTS.md``)."""

# What SensorCamera renders with create_default_light() and its default ambient light and clear colour.
_SENSOR_AMBIENT_SKY = (0.2, 0.2, 0.225)
_SENSOR_AMBIENT_GROUND = (0.05, 0.05, 0.06)
_SENSOR_SHADOW_LIGHT_FRACTION = 0.3


def _rgb(value: float | Sequence[float], name: str) -> wp.vec3:
    """A non-negative RGB triple from a scalar (grey) or a 3-sequence."""
    rgb = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)) if np.ndim(value) == 0 else np.asarray(value)
    if rgb.shape != (3,) or not np.all(np.isfinite(rgb)) or np.any(rgb < 0.0):
        raise ValueError(f"{name} must be a non-negative finite scalar or RGB triple, got {value!r}")
    return wp.vec3(*(float(c) for c in rgb))


def _check_array(name: str, array: object, dtype: type, shape: tuple[int, ...], device: wp.context.Device) -> None:
    if not isinstance(array, wp.array):
        raise TypeError(f"{name} must be a warp array, got {type(array).__name__}")
    if array.dtype != dtype:
        raise TypeError(f"{name} must have dtype {wp.types.type_repr(dtype)}, got {wp.types.type_repr(array.dtype)}")
    if tuple(array.shape) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {tuple(array.shape)}")
    if array.device != device:
        raise ValueError(f"{name} is on {array.device}, the model is on {device}")


def tile_divides(tile: tuple[int, int], width: int, height: int) -> bool:
    """Whether a ``(tile_width, tile_height)`` pixel tile [px] can walk a ``width x height`` image: both sides
    positive and dividing the image's."""
    tile_width, tile_height = tile
    return tile_width >= 1 and tile_height >= 1 and width % tile_width == 0 and height % tile_height == 0


def _check_pixel_tile(tile: tuple[int, int], width: int, height: int) -> None:
    if not tile_divides(tile, width, height):
        raise ValueError(f"pixel_tile {tile} must divide the {width}x{height} image (width, height)")


def _default_pixel_tile(width: int, height: int) -> tuple[int, int]:
    """:data:`_DEFAULT_PIXEL_TILE` if it divides the image, else rows."""
    return _DEFAULT_PIXEL_TILE if tile_divides(_DEFAULT_PIXEL_TILE, width, height) else (width, 1)


class RayCastCamera:
    """Pinhole RGB(-D) camera for every world of a finalized Newton model, ray cast in Warp.

    View ``i`` renders world ``i``: the visible shapes with ``Model.shape_world == i`` plus the global ones
    (``shape_world == -1``, e.g. a ground plane). Rendered primitives: plane (one-sided, seen from its +Z
    side; ``shape_scale`` = full width and length, 0 = unbounded), sphere, box, capsule, straight cylinder,
    cone and ellipsoid. Shapes without ``newton.ShapeFlags.VISIBLE`` or with zero opacity are skipped. The set
    of shapes is fixed at construction; their poses come from ``body_q`` and their colours and sizes are read
    from the model at every :meth:`render`, so randomising ``Model.shape_color`` takes effect immediately.

    Camera frame: the camera looks along its local ``-Z`` axis, ``+Y`` up and ``+X`` right (USD/OpenGL, the
    same as ``newton.sensors.SensorCamera``); image row 0 is the top. Square pixels, ray through each pixel
    centre, horizontal field of view ``fov_deg``.

    Shading, in linear RGB: ``albedo * (ambient(n) + light_color * max(0, n . l) * visibility)`` with
    ``albedo`` the sRGB ``Model.shape_color`` linearised (Newton's convention), ``ambient(n)`` blending
    ``ambient_ground`` (surface facing down) to ``ambient`` (facing the model's up axis), ``l`` towards the
    light and ``visibility`` 1, or ``shadow_light_fraction`` where a shadow ray hits a shape of the same world.
    The result is encoded to sRGB bytes (rounded, clamped). With the defaults this is
    ``albedo * (ambient + (1 - ambient) * max(0, n . l))``. :meth:`like_sensor_camera` reproduces the look of
    ``SensorCamera`` with ``create_default_light()``.
    """

    def __init__(
        self,
        model: newton.Model,
        width: int = 64,
        height: int = 64,
        fov_deg: float = 75.0,
        shadows: bool = False,
        depth: bool = False,
        light_dir: Sequence[float] | None = None,
        ambient: float | Sequence[float] = 0.35,
        *,
        ambient_ground: float | Sequence[float] | None = None,
        light_color: float | Sequence[float] | None = None,
        shadow_light_fraction: float = 0.0,
        background: Sequence[float] = _DEFAULT_BACKGROUND,
    ) -> None:
        """Precompute each world's list of visible shapes on the model's device.

        Args:
            model: Finalized model; ``model.world_count`` views are rendered.
            width: Image width [px], 1 .. 4096.
            height: Image height [px], 1 .. 4096.
            fov_deg: Horizontal field of view [deg], in (0, 180).
            shadows: Cast a shadow ray towards the light from every lit pixel.
            depth: Produce depth: :meth:`render` then requires ``depth_out`` (and rejects it otherwise).
            light_dir: Direction the directional light travels (world frame, any length). ``None``: Newton's
                default, ``normalize(-1, 1, -1)`` for a Z-up model, rotated for other up axes.
            ambient: Linear ambient radiance reaching surfaces that face up (scalar grey or RGB), non-negative;
                at most 1 unless ``light_color`` is given.
            ambient_ground: Linear ambient radiance reaching surfaces that face down; ``None``: ``ambient``.
            light_color: Linear radiance of the light (scalar grey or RGB); ``None``: ``1 - ambient``.
            shadow_light_fraction: Fraction of direct light kept in shadow, in [0, 1].
            background: sRGB colour in [0, 1] of pixels that hit nothing.

        Raises:
            TypeError: If ``model`` is not a finalized ``newton.Model``.
            ValueError: On an out-of-range setting, a visible shape type this camera does not render (mesh,
                convex hull, heightfield, Gaussian, barrel cylinder), or a shape of an unknown world.
        """
        if not isinstance(model, newton.Model):
            raise TypeError(f"model must be a finalized newton.Model, got {type(model).__name__}")
        for name, side in (("width", width), ("height", height)):
            if isinstance(side, bool) or not isinstance(side, (int, np.integer)):
                raise TypeError(f"{name} must be an int, got {type(side).__name__}")
            if not 1 <= side <= _MAX_IMAGE_SIDE:
                raise ValueError(f"{name} must be in [1, {_MAX_IMAGE_SIDE}] px, got {side}")
        if not isinstance(fov_deg, (int, float, np.floating)) or not 0.0 < float(fov_deg) < 180.0:
            raise ValueError(f"fov_deg must be in (0, 180) degrees, got {fov_deg!r}")
        if not 0.0 <= float(shadow_light_fraction) <= 1.0:
            raise ValueError(f"shadow_light_fraction must be in [0, 1], got {shadow_light_fraction!r}")
        world_count = int(model.world_count)
        if world_count < 1:
            raise ValueError("model has no worlds to render")

        self.model = model
        self.device = model.device
        self.width = int(width)
        self.height = int(height)
        self.fov_deg = float(fov_deg)
        self.shadows = bool(shadows)
        self.depth = bool(depth)
        self.world_count = world_count
        self.focal_px = 0.5 * self.width / math.tan(math.radians(self.fov_deg) / 2.0)
        """Focal length [px], the same horizontally and vertically."""
        self.pixel_tile = _default_pixel_tile(self.width, self.height)
        """``(width, height)`` [px] of the tile that consecutive GPU threads walk; both must divide the image's
        sides. ``(4, 8)`` where it divides the image, else ``(width, 1)``, row by row. A tuning knob
        (``benchmarks/render.py --tiles``)."""
        self.block_dim = _DEFAULT_BLOCK_DIM
        """Threads per GPU block of the per-pixel launch. A tuning knob (``benchmarks/render.py --block-dims``)."""

        up = np.zeros(3)
        up[int(model.up_axis)] = 1.0
        self.up = wp.vec3(*up)
        """The model's up axis, world frame."""
        self.ambient_sky = _rgb(ambient, "ambient")
        """Linear ambient radiance on surfaces facing up."""
        self.ambient_ground = self.ambient_sky if ambient_ground is None else _rgb(ambient_ground, "ambient_ground")
        """Linear ambient radiance on surfaces facing down."""
        if light_color is None:
            if max(self.ambient_sky) > 1.0:
                raise ValueError(f"ambient must be in [0, 1] when light_color is derived from it, got {ambient!r}")
            light_color = [1.0 - c for c in self.ambient_sky]
        self.light_color = _rgb(light_color, "light_color")
        """Linear radiance of the directional light."""
        self.to_light = wp.vec3(*self._light_travel(light_dir, int(model.up_axis)) * -1.0)
        """The unperturbed unit vector towards the light, world frame."""
        self._shadow_light_fraction = float(shadow_light_fraction)
        bg = np.asarray(background, dtype=np.float64)
        if bg.shape != (3,) or not np.all((bg >= 0.0) & (bg <= 1.0)):
            raise ValueError(f"background must be an sRGB triple in [0, 1], got {background!r}")
        self.background = wp.vec3i(*(int(round(c * 255.0)) for c in bg))
        """sRGB bytes (0 .. 255) of pixels that hit nothing."""

        slot_shape, world_slot_start = world_slots(model)
        self.slot_count = len(slot_shape)
        max_slots = max(int(np.diff(world_slot_start).max()), 1)
        self._slot_shape = wp.array(slot_shape, dtype=wp.int32, device=self.device)
        self._world_slot_start = wp.array(world_slot_start, dtype=wp.int32, device=self.device)
        n = max(self.slot_count, 1)
        self._slot_sphere = wp.zeros(n, dtype=wp.vec4, device=self.device)
        self._slot_rot = wp.zeros(n, dtype=wp.mat33, device=self.device)
        self._slot_size = wp.zeros(n, dtype=wp.vec3, device=self.device)
        self._slot_type = wp.zeros(n, dtype=wp.int32, device=self.device)
        self._slot_color = wp.zeros(n, dtype=wp.vec3, device=self.device)
        self._view_slot = wp.zeros((world_count, max_slots), dtype=wp.int32, device=self.device)
        self._view_box = wp.zeros((world_count, max_slots), dtype=wp.vec4i, device=self.device)
        self._view_near = wp.zeros((world_count, max_slots), dtype=wp.float32, device=self.device)
        self._view_slot_count = wp.zeros(world_count, dtype=wp.int32, device=self.device)
        self._srgb_table = wp.array(raycast.srgb_encode_table(), dtype=wp.vec2, device=self.device)
        self._no_depth = wp.empty((0, 0, 0), dtype=wp.float32, device=self.device)
        self._no_index = wp.empty((0, 0, 0), dtype=wp.int32, device=self.device)
        self._no_bodies = wp.empty(0, dtype=wp.transform, device=self.device)
        self.slot_shapes = slot_shape
        """Model shape index of each slot (numpy int32): where a ``ViewLook.slot_tint`` entry applies."""
        self.world_slot_start = world_slot_start
        """CSR offsets of each world's slots (numpy int32, ``world_count + 1``); global shapes have a slot in
        every world."""
        self._no_look = self.plain_look()

    def plain_look(self) -> ViewLook:
        """A :class:`ViewLook` of empty arrays: the unperturbed image (fill its fields to perturb it)."""
        look = ViewLook()
        look.to_light = wp.empty(0, dtype=wp.vec3, device=self.device)
        look.light_scale = wp.empty(0, dtype=float, device=self.device)
        look.zoom = wp.empty(0, dtype=float, device=self.device)
        look.mount = wp.empty(0, dtype=wp.transform, device=self.device)
        look.slot_tint = wp.empty(0, dtype=wp.vec3, device=self.device)
        look.noise = wp.empty(0, dtype=float, device=self.device)
        look.seed = 0
        return look

    @classmethod
    def like_sensor_camera(
        cls,
        model: newton.Model,
        width: int = 64,
        height: int = 64,
        fov_deg: float = 75.0,
        shadows: bool = False,
        depth: bool = False,
    ) -> RayCastCamera:
        """A camera lit like ``SensorCamera`` after ``create_default_light()``.

        That is its default hemispheric ambient light (sky ``(0.2, 0.2, 0.225)``, ground ``(0.05, 0.05,
        0.06)``), a white directional light along Newton's default direction, 30 % of the direct light kept in
        shadow (``RenderConfig.enable_shadows``) and a black background (``ClearData.clear_color = 0``).
        Arguments as for the constructor.
        """
        return cls(
            model,
            width=width,
            height=height,
            fov_deg=fov_deg,
            shadows=shadows,
            depth=depth,
            light_dir=None,
            ambient=_SENSOR_AMBIENT_SKY,
            ambient_ground=_SENSOR_AMBIENT_GROUND,
            light_color=1.0,
            shadow_light_fraction=_SENSOR_SHADOW_LIGHT_FRACTION,
            background=(0.0, 0.0, 0.0),
        )

    @staticmethod
    def _light_travel(light_dir: Sequence[float] | None, up_axis: int) -> np.ndarray:
        """Unit direction the light travels, world frame."""
        if light_dir is None:
            travel = wp.vec3(-1.0, 1.0, -1.0) / math.sqrt(3.0)
            if up_axis != int(newton.Axis.Z):
                travel = wp.quat_rotate(newton.Axis.Z.quat_between_axes(newton.Axis(up_axis)), travel)
            return np.array(travel, dtype=np.float64)
        d = np.asarray(light_dir, dtype=np.float64)
        norm = float(np.linalg.norm(d)) if d.shape == (3,) else 0.0
        if not np.isfinite(norm) or norm < 1.0e-9:
            raise ValueError(f"light_dir must be a finite non-zero 3-vector, got {light_dir!r}")
        return d / norm

    def render(
        self,
        body_q: wp.array | None,
        camera_poses: wp.array,
        rgb_out: wp.array,
        depth_out: wp.array | None = None,
        shape_index_out: wp.array | None = None,
        look: ViewLook | None = None,
    ) -> None:
        """Render the views of worlds 0 .. V-1 into the caller's buffers (no allocation, no host synchronisation);
        V = ``len(camera_poses)``, every world (``world_count``) or fewer.

        Args:
            body_q: ``State.body_q``, world-frame body poses [m], ``wp.transform`` of shape
                ``(model.body_count,)``; may be ``None`` for a model without bodies.
            camera_poses: World-frame camera pose of each view [m], ``wp.transform`` of shape ``(V,)``; view ``i``
                renders world ``i``.
            rgb_out: sRGB colour, ``uint8`` of shape ``(V, 3, height, width)`` (channel-first), written in place,
                e.g. ``wp.from_torch`` of a torch ``uint8`` tensor.
            depth_out: Distance along the camera's viewing axis (-Z) [m], ``float32`` of shape ``(V, height,
                width)``; 0 where nothing is hit (within 1000 m). Required if and only if the camera was built
                with ``depth=True``.
            shape_index_out: Model shape index of the visible surface, ``int32`` of shape ``(V, height, width)``,
                -1 where nothing is hit.
            look: per-view appearance perturbations (:mod:`monopick.render.appearance`); ``None``: none.

        Raises:
            TypeError: If an argument is not a warp array or has the wrong dtype.
            ValueError: If an argument has the wrong shape or device, or ``depth_out`` does not match ``depth``.
        """
        n, h, w = getattr(camera_poses, "shape", (0,))[0], self.height, self.width
        if not 1 <= n <= self.world_count:
            raise ValueError(f"camera_poses must hold 1 to {self.world_count} views (one per world), got {n}")
        if body_q is None and self.model.body_count == 0:
            body_q = self._no_bodies
        _check_array("body_q", body_q, wp.transform, (self.model.body_count,), self.device)
        _check_array("camera_poses", camera_poses, wp.transform, (n,), self.device)
        _check_array("rgb_out", rgb_out, wp.uint8, (n, 3, h, w), self.device)
        if self.depth:
            if depth_out is None:
                raise ValueError("this camera was built with depth=True: render() needs depth_out")
            _check_array("depth_out", depth_out, wp.float32, (n, h, w), self.device)
        elif depth_out is not None:
            raise ValueError("depth_out given but this camera was built with depth=False")
        if shape_index_out is not None:
            _check_array("shape_index_out", shape_index_out, wp.int32, (n, h, w), self.device)

        if self.slot_count > 0:
            wp.launch(
                raycast.prepare_slots,
                dim=self.slot_count,
                inputs=[
                    self._slot_shape,
                    self.model.shape_type,
                    self.model.shape_body,
                    self.model.shape_transform,
                    self.model.shape_scale,
                    self.model.shape_color,
                    body_q,
                ],
                outputs=[self._slot_sphere, self._slot_rot, self._slot_size, self._slot_type, self._slot_color],
                device=self.device,
            )
        look = look if look is not None else self._no_look
        wp.launch(
            raycast.cull_views,
            dim=n,
            inputs=[w, h, self.focal_px, camera_poses, self._world_slot_start, self._slot_sphere, look],
            outputs=[self._view_slot, self._view_box, self._view_near, self._view_slot_count],
            device=self.device,
        )
        _check_pixel_tile(self.pixel_tile, w, h)
        tile_width, tile_height = self.pixel_tile
        wp.launch(
            raycast.render_views,
            dim=(n, h * w),
            inputs=[
                tile_width,
                tile_height,
                1.0 / self.focal_px,
                camera_poses,
                self._world_slot_start,
                self._view_slot,
                self._view_box,
                self._view_near,
                self._view_slot_count,
                self._slot_sphere,
                self._slot_rot,
                self._slot_size,
                self._slot_type,
                self._slot_color,
                self._slot_shape,
                self.up,
                self.ambient_sky,
                self.ambient_ground,
                self.to_light,
                self.light_color,
                int(self.shadows),
                self._shadow_light_fraction,
                self.background,
                self._srgb_table,
                look,
            ],
            outputs=[
                rgb_out,
                depth_out if depth_out is not None else self._no_depth,
                shape_index_out if shape_index_out is not None else self._no_index,
            ],
            device=self.device,
            block_dim=self.block_dim,
        )
