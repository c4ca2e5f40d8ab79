"""USD export of the simulated scene and of recorded episodes (usd-core, UsdPhysics schemas).

Layout of a written stage (Z up, metres, kilograms; ``timeCodesPerSecond`` = the policy rate)::

    /World                         PhysicsScene at /World/physicsScene
    /World/ground                  the floor plane (collider)
    /World/env_<w>                 one Xform per exported world, offset by ``spacing`` so worlds sit side by side
    /World/env_<w>/<body>          one rigid body per Newton body (RigidBodyAPI + MassAPI), posed by
                                   xformOp:translate + xformOp:orient, time-sampled when an episode is recorded
    /World/env_<w>/<body>/<shape>  its primitive shapes: CollisionAPI on colliders (purpose ``guide`` when they
                                   are not drawn), a UsdPreviewSurface material per colour on drawn ones
    /World/env_<w>/static/<shape>  the table and the stand (static colliders)
    /World/env_<w>/joints/<joint>  Revolute / Prismatic / Fixed joints; the arm's articulation root is its base
    /World/env_<w>/camera_link/eye_in_hand   a UsdGeom.Camera with the env's field of view

Newton's own USD writer (``newton.viewer.ViewerUSD``) records point instancers for viewing; it writes no physics
schemas, so what a re-import into ``ModelBuilder.add_usd`` needs is written here.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import newton
import numpy as np
import torch
import warp as wp
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdShade

from .sim.env import PickPlaceEnv

CAMERA_FOCAL_LENGTH = 18.0
"""Focal length of the exported camera [mm]; the apertures follow from the field of view."""


def _name(label: str) -> str:
    """A valid prim name from a Newton label (``ur10_franka_hand/base_link`` -> ``base_link``)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", label.rsplit("/", 1)[-1])
    return name if name and not name[0].isdigit() else f"_{name}"


def _quatf(q_xyzw) -> Gf.Quatf:
    return Gf.Quatf(float(q_xyzw[3]), float(q_xyzw[0]), float(q_xyzw[1]), float(q_xyzw[2]))


def _set_pose(prim: Usd.Prim, position, quat_xyzw, time: float | None = None) -> None:
    """Pose ``prim`` by a translate and an orient op, at ``time`` when given (time samples) else as defaults."""
    xform = UsdGeom.Xformable(prim)
    ops = {op.GetOpName(): op for op in xform.GetOrderedXformOps()}
    translate = ops.get("xformOp:translate") or xform.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
    orient = ops.get("xformOp:orient") or xform.AddOrientOp(UsdGeom.XformOp.PrecisionFloat)
    code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    translate.Set(Gf.Vec3d(*(float(v) for v in position)), code)
    orient.Set(_quatf(quat_xyzw), code)


class _Materials:
    """One UsdPreviewSurface material per distinct colour."""

    def __init__(self, stage: Usd.Stage) -> None:
        self.stage = stage
        self.by_color: dict[tuple[float, float, float], UsdShade.Material] = {}
        stage.DefinePrim("/World/Looks", "Scope")

    def bind(self, prim: Usd.Prim, color) -> None:
        key = tuple(round(float(c), 4) for c in color)
        material = self.by_color.get(key)
        if material is None:
            path = f"/World/Looks/color_{len(self.by_color)}"
            material = UsdShade.Material.Define(self.stage, path)
            shader = UsdShade.Shader.Define(self.stage, path + "/surface")
            shader.CreateIdAttr("UsdPreviewSurface")
            shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*key))
            shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6)
            material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
            self.by_color[key] = material
        UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)
        UsdGeom.Gprim(prim).CreateDisplayColorAttr([Gf.Vec3f(*key)])


def _define_shape(stage: Usd.Stage, path: str, geo_type: int, scale, xform, flags: int, color, materials) -> None:
    """One primitive shape at ``path``, posed by its transform relative to the parent prim."""
    sx, sy, sz = (float(v) for v in scale)
    if geo_type == newton.GeoType.BOX:
        gprim = UsdGeom.Cube.Define(stage, path)
        gprim.CreateSizeAttr(2.0)
    elif geo_type == newton.GeoType.SPHERE:
        gprim = UsdGeom.Sphere.Define(stage, path)
        gprim.CreateRadiusAttr(sx)
    elif geo_type == newton.GeoType.CYLINDER:
        gprim = UsdGeom.Cylinder.Define(stage, path)
        gprim.CreateRadiusAttr(sx), gprim.CreateHeightAttr(2.0 * sy), gprim.CreateAxisAttr("Z")
    elif geo_type == newton.GeoType.CAPSULE:
        gprim = UsdGeom.Capsule.Define(stage, path)
        gprim.CreateRadiusAttr(sx), gprim.CreateHeightAttr(2.0 * sy), gprim.CreateAxisAttr("Z")
    elif geo_type == newton.GeoType.PLANE:
        gprim = UsdGeom.Plane.Define(stage, path)
        gprim.CreateWidthAttr(2.0 * sx if sx > 0 else 100.0), gprim.CreateLengthAttr(2.0 * sy if sy > 0 else 100.0)
        gprim.CreateAxisAttr("Z")
    else:
        raise ValueError(f"USD export: shape type {geo_type} at {path} is not a primitive this exporter writes")
    prim = gprim.GetPrim()
    _set_pose(prim, xform[:3], xform[3:])
    if geo_type == newton.GeoType.BOX:
        UsdGeom.Xformable(prim).AddScaleOp().Set(Gf.Vec3f(sx, sy, sz))
    if flags & int(newton.ShapeFlags.COLLIDE_SHAPES):
        UsdPhysics.CollisionAPI.Apply(prim)
    if flags & int(newton.ShapeFlags.VISIBLE):
        materials.bind(prim, color)
    else:
        gprim.CreatePurposeAttr(UsdGeom.Tokens.guide)


def _axis_frame(axis) -> tuple[str, np.ndarray]:
    """USD joint axis token and the rotation (x, y, z, w) that turns that token's axis onto ``axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    x = np.array([1.0, 0.0, 0.0])
    cross, dot = np.cross(x, axis), float(np.dot(x, axis))
    if dot < -1.0 + 1e-9:
        return "X", np.array([0.0, 0.0, 1.0, 0.0])  # half a turn about z
    quat = np.array([*cross, 1.0 + dot])
    return "X", quat / np.linalg.norm(quat)


def _compose(q_a, q_b) -> np.ndarray:
    """Quaternion product ``a * b`` in (x, y, z, w)."""
    return np.array(wp.quat(*q_a) * wp.quat(*q_b), dtype=np.float64)


class SceneWriter:
    """Writes the scene of ``env`` (chosen worlds) to a USD stage and, step by step, time samples of its bodies."""

    def __init__(self, env: PickPlaceEnv, path: str | Path, worlds: list[int] | None = None, spacing: float = 2.0):
        worlds = [0] if worlds is None else list(worlds)
        bad = [w for w in worlds if not 0 <= w < env.num_envs]
        if bad or not worlds:
            raise ValueError(
                f"worlds {bad or worlds} out of range: the env has {env.num_envs} worlds (0..{env.num_envs - 1})"
            )
        self.env, self.path, self.worlds, self.spacing = env, Path(path), worlds, spacing
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stage = Usd.Stage.CreateNew(str(self.path))
        self.stage.SetMetadata("comment", "monopick scene: UR10 + Franka-style hand, table, white and purple cubes")
        UsdGeom.SetStageUpAxis(self.stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(self.stage, 1.0)
        UsdPhysics.SetStageKilogramsPerUnit(self.stage, 1.0)
        self.stage.SetTimeCodesPerSecond(1.0 / env.cfg.policy_dt)
        world = UsdGeom.Xform.Define(self.stage, "/World").GetPrim()
        self.stage.SetDefaultPrim(world)
        scene = UsdPhysics.Scene.Define(self.stage, "/World/physicsScene")
        scene.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
        scene.CreateGravityMagnitudeAttr(9.81)
        self.materials = _Materials(self.stage)
        self.body_prims: dict[int, list[Usd.Prim]] = {}
        self._write_model()
        self.frames = 0

    # ----------------------------------------------------------------------------------------------------------

    def _write_model(self) -> None:
        model, idx = self.env.model, self.env.index
        a = {
            name: getattr(model, name).numpy()
            for name in (
                "body_mass", "body_com", "body_inertia", "shape_type", "shape_scale", "shape_transform", "shape_body",
                "shape_flags", "shape_color", "shape_world", "joint_type", "joint_parent", "joint_child", "joint_X_p",
                "joint_X_c", "joint_axis", "joint_qd_start", "joint_limit_lower", "joint_limit_upper", "joint_world",
                "joint_q_start",
            )
        }  # fmt: skip
        a["joint_q"] = self.env.state.joint_q.numpy()
        body_q = self.env.state.body_q.numpy()
        for shape in np.flatnonzero(a["shape_world"] == -1):
            _define_shape(
                self.stage, f"/World/ground_{shape}", a["shape_type"][shape], a["shape_scale"][shape],
                a["shape_transform"][shape], a["shape_flags"][shape], a["shape_color"][shape], self.materials,
            )  # fmt: skip
        for w in self.worlds:
            root = f"/World/env_{w}"
            env_prim = UsdGeom.Xform.Define(self.stage, root)
            env_prim.AddTranslateOp().Set(Gf.Vec3d(self.spacing * self.worlds.index(w), 0.0, 0.0))
            first = w * idx.bodies_per_world
            prims = []
            for local in range(idx.bodies_per_world):
                body = first + local
                prim = UsdGeom.Xform.Define(self.stage, f"{root}/{_name(model.body_label[body])}").GetPrim()
                _set_pose(prim, body_q[body][:3], body_q[body][3:])
                UsdPhysics.RigidBodyAPI.Apply(prim)
                self._write_mass(prim, a["body_mass"][body], a["body_com"][body], a["body_inertia"][body])
                prims.append(prim)
            self.body_prims[w] = prims
            UsdPhysics.ArticulationRootAPI.Apply(prims[0])
            counts: dict[str, int] = {}
            for shape in np.flatnonzero(a["shape_world"] == w):
                body = a["shape_body"][shape]
                parent = str(prims[body - first].GetPath()) if body >= 0 else f"{root}/static"
                label = _name(model.shape_label[shape] or f"shape_{shape}")
                counts[f"{parent}/{label}"] = counts.get(f"{parent}/{label}", 0) + 1
                suffix = "" if counts[f"{parent}/{label}"] == 1 else f"_{counts[f'{parent}/{label}'] - 1}"
                _define_shape(
                    self.stage, f"{parent}/{label}{suffix}", a["shape_type"][shape], a["shape_scale"][shape],
                    a["shape_transform"][shape], a["shape_flags"][shape], a["shape_color"][shape], self.materials,
                )  # fmt: skip
            for joint in np.flatnonzero(a["joint_world"] == w):
                self._write_joint(root, joint, first, prims, a)
            self._write_camera(prims[idx.camera])

    @staticmethod
    def _write_mass(prim: Usd.Prim, mass: float, com, inertia) -> None:
        api = UsdPhysics.MassAPI.Apply(prim)
        api.CreateMassAttr(float(mass))
        api.CreateCenterOfMassAttr(Gf.Vec3f(*(float(v) for v in com)))
        moments, axes = np.linalg.eigh(np.asarray(inertia, dtype=np.float64).reshape(3, 3))
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        rotation = Gf.Matrix3d(*axes.T.ravel().tolist()).ExtractRotation().GetQuat()
        api.CreateDiagonalInertiaAttr(Gf.Vec3f(*(float(max(m, 0.0)) for m in moments)))
        api.CreatePrincipalAxesAttr(Gf.Quatf(rotation))

    def _write_joint(self, root: str, joint: int, first: int, prims: list[Usd.Prim], a: dict) -> None:
        joint_type = int(a["joint_type"][joint])
        if joint_type == int(newton.JointType.FREE):
            return  # a free body needs no joint in USD
        name = _name(self.env.model.joint_label[joint])
        path = f"{root}/joints/{name}"
        parent, child = int(a["joint_parent"][joint]), int(a["joint_child"][joint])
        x_p, x_c = a["joint_X_p"][joint], a["joint_X_c"][joint]
        rot_p, rot_c = x_p[3:], x_c[3:]
        if joint_type == int(newton.JointType.REVOLUTE):
            usd_joint = UsdPhysics.RevoluteJoint.Define(self.stage, path)
        elif joint_type == int(newton.JointType.PRISMATIC):
            usd_joint = UsdPhysics.PrismaticJoint.Define(self.stage, path)
        elif joint_type == int(newton.JointType.FIXED):
            usd_joint = UsdPhysics.FixedJoint.Define(self.stage, path)
        else:
            raise ValueError(f"USD export: joint {name} has a type ({joint_type}) this exporter does not write")
        if joint_type in (int(newton.JointType.REVOLUTE), int(newton.JointType.PRISMATIC)):
            dof = int(a["joint_qd_start"][joint])
            token, turn = _axis_frame(a["joint_axis"][dof])
            rot_p, rot_c = _compose(rot_p, turn), _compose(rot_c, turn)
            usd_joint.CreateAxisAttr(token)
            lower, upper = float(a["joint_limit_lower"][dof]), float(a["joint_limit_upper"][dof])
            position = float(a["joint_q"][int(a["joint_q_start"][joint])])
            kind = "linear"
            if joint_type == int(newton.JointType.REVOLUTE):
                lower, upper, position, kind = (
                    math.degrees(lower),
                    math.degrees(upper),
                    math.degrees(position),
                    "angular",
                )
            usd_joint.CreateLowerLimitAttr(lower)
            usd_joint.CreateUpperLimitAttr(upper)
            # The joint state in PhysX's JointStateAPI convention, which Newton's importer reads as the initial q.
            usd_joint.GetPrim().CreateAttribute(f"state:{kind}:physics:position", Sdf.ValueTypeNames.Float).Set(
                position
            )
        if parent >= 0:
            usd_joint.CreateBody0Rel().SetTargets([prims[parent - first].GetPath()])
        usd_joint.CreateBody1Rel().SetTargets([prims[child - first].GetPath()])
        usd_joint.CreateLocalPos0Attr(Gf.Vec3f(*(float(v) for v in x_p[:3])))
        usd_joint.CreateLocalRot0Attr(_quatf(rot_p))
        usd_joint.CreateLocalPos1Attr(Gf.Vec3f(*(float(v) for v in x_c[:3])))
        usd_joint.CreateLocalRot1Attr(_quatf(rot_c))

    def _write_camera(self, camera_body: Usd.Prim) -> None:
        cfg = self.env.cfg
        camera = UsdGeom.Camera.Define(self.stage, camera_body.GetPath().AppendChild("eye_in_hand"))
        aperture = 2.0 * CAMERA_FOCAL_LENGTH * math.tan(math.radians(cfg.fov_deg) / 2.0)
        camera.CreateFocalLengthAttr(CAMERA_FOCAL_LENGTH)
        camera.CreateHorizontalApertureAttr(aperture)
        camera.CreateVerticalApertureAttr(aperture)  # square images
        camera.CreateClippingRangeAttr(Gf.Vec2f(0.01, 100.0))
        camera.CreateProjectionAttr(UsdGeom.Tokens.perspective)

    # ----------------------------------------------------------------------------------------------------------

    def record(self, pending: torch.Tensor | None = None) -> None:
        """Time-sample the exported bodies at the next time code (one per policy step); ``pending`` (bool per
        exported world, default all) leaves the others unsampled. Host copy: not for training."""
        body_q = self.env.state.body_q.numpy()
        first_of = self.env.index.bodies_per_world
        pending = [True] * len(self.worlds) if pending is None else pending.tolist()
        for slot, (w, prims) in enumerate(self.body_prims.items()):
            if not pending[slot]:
                continue
            for local, prim in enumerate(prims):
                pose = body_q[w * first_of + local]
                _set_pose(prim, pose[:3], pose[3:], time=float(self.frames))
        self.frames += 1

    def save(self) -> Path:
        """Write the stage; with recorded frames, its time range covers them."""
        if self.frames:
            self.stage.SetStartTimeCode(0.0)
            self.stage.SetEndTimeCode(float(self.frames - 1))
        self.stage.GetRootLayer().Save()
        return self.path


def export_scene(env: PickPlaceEnv, path: str | Path, worlds: list[int] | None = None) -> Path:
    """Write the current scene of ``env`` (default: world 0) to ``path`` (``.usda`` for text, ``.usd(c)`` binary)."""
    return SceneWriter(env, path, worlds).save()


def record_rollout(env: PickPlaceEnv, policy, steps: int, path: str | Path, worlds: list[int] | None = None) -> Path:
    """Reset ``env``, then run ``policy`` for at most ``steps`` policy steps, recording the chosen worlds at every
    step (time code 0 is the reset state, time code k the state after step k). Recording stops once every chosen
    world has finished its first episode; a finished world is not sampled any more (its last step ends in the
    auto-reset, so the file holds each episode up to the state before its final step, and no reset jump)."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    obs = env.reset()
    writer = SceneWriter(env, path, worlds)
    chosen = torch.tensor(writer.worlds, device=env.device)
    finished = torch.zeros(len(writer.worlds), dtype=torch.bool, device=env.device)
    writer.record(pending=~finished)
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        finished |= (terminated | truncated)[chosen]
        writer.record(pending=~finished)
        if bool(finished.all()):
            break
    return writer.save()


def import_options() -> dict:
    """Keyword arguments for ``ModelBuilder.add_usd`` that restore an exported scene exactly: the PhysX resolver
    reads the joint positions the exporter writes (``state:*:physics:position``)."""
    from newton.usd import SchemaResolverNewton, SchemaResolverPhysx

    return {"schema_resolvers": [SchemaResolverNewton(), SchemaResolverPhysx()]}
