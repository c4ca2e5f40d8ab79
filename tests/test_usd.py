"""USD export: the stage opens with the expected prims, re-imports into Newton identically, replays the rollout."""

import math

import newton
import numpy as np
import pytest
import torch
from pxr import Usd, UsdGeom, UsdPhysics

from monopick import EnvConfig, PickPlaceEnv
from monopick.training.expert import ScriptedExpert
from monopick.usd import export_scene, import_options, record_rollout


@pytest.fixture(scope="module")
def env() -> PickPlaceEnv:
    return PickPlaceEnv(EnvConfig(num_envs=2, device="cpu", seed=2, image_size=8, renderer="newton", joint_noise=0.2))


def test_scene_reimports_into_newton_with_the_same_bodies_joints_shapes_and_poses(env, tmp_path):
    env.reset()
    path = export_scene(env, tmp_path / "scene.usda", worlds=[1])
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    base = stage.GetPrimAtPath("/World/env_1/base_link")
    assert base.HasAPI(UsdPhysics.RigidBodyAPI) and base.HasAPI(UsdPhysics.MassAPI)
    assert base.HasAPI(UsdPhysics.ArticulationRootAPI)
    assert stage.GetPrimAtPath("/World/env_1/joints/shoulder_pan_joint").IsA(UsdPhysics.RevoluteJoint)
    assert stage.GetPrimAtPath("/World/env_1/joints/panda_finger_joint2").IsA(UsdPhysics.PrismaticJoint)

    builder = newton.ModelBuilder()
    builder.add_usd(str(path), **import_options())
    model = builder.finalize(device="cpu")
    per_world = env.index.bodies_per_world
    assert model.body_count == per_world
    assert model.joint_count == env.model.joint_count // 2
    assert model.shape_count == (env.model.shape_count - 1) // 2 + 1  # one world's shapes plus the floor
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    original = env.state.body_q.numpy().reshape(2, per_world, 7)[1]
    labels = [label.rsplit("/", 1)[-1] for label in model.body_label]
    order = [labels.index(label.rsplit("/", 1)[-1]) for label in env.model.body_label[:per_world]]
    reimported = state.body_q.numpy()[order]
    np.testing.assert_allclose(reimported[:, :3], original[:, :3], atol=1e-5)
    dots = np.abs((reimported[:, 3:] * original[:, 3:]).sum(1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)  # same rotations (q and -q alike)
    np.testing.assert_allclose(
        np.sort(model.body_mass.numpy()), np.sort(env.model.body_mass.numpy()[:per_world]), rtol=1e-5
    )


def test_camera_and_recorded_trajectory(env, tmp_path):
    trajectory = []
    expert = ScriptedExpert(env)

    def policy(obs):
        trajectory.append(obs["state"][:, 0:3].clone())  # white cube before each step
        return expert(obs)

    steps = 40
    path = record_rollout(env, policy, steps, tmp_path / "episode.usda", worlds=[0, 1])
    trajectory.append(env.obs["state"][:, 0:3].clone())
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == pytest.approx(60.0)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, steps)
    camera = UsdGeom.Camera(stage.GetPrimAtPath("/World/env_0/camera_link/eye_in_hand"))
    fov = 2 * math.degrees(
        math.atan(0.5 * camera.GetHorizontalApertureAttr().Get() / camera.GetFocalLengthAttr().Get())
    )
    assert fov == pytest.approx(env.cfg.fov_deg)
    for world, offset in ((0, 0.0), (1, 2.0)):
        cube = UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/env_{world}/white_cube"))
        translate = next(op for op in cube.GetOrderedXformOps() if op.GetOpName() == "xformOp:translate")
        assert len(translate.GetTimeSamples()) == steps + 1
        recorded = np.array([translate.Get(Usd.TimeCode(t)) for t in range(steps + 1)])
        simulated = torch.stack(trajectory)[:, world].numpy().astype(np.float64)
        np.testing.assert_allclose(recorded, simulated, atol=1e-6)
        # the env's Xform places each world side by side
        env_xform = UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/env_{world}"))
        assert env_xform.ComputeLocalToWorldTransform(0).ExtractTranslation()[0] == pytest.approx(offset)
    grip = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/grip_site"))
    grip_translate = next(op for op in grip.GetOrderedXformOps() if op.GetOpName() == "xformOp:translate")
    grip_path = np.array([grip_translate.Get(Usd.TimeCode(t)) for t in range(steps + 1)])
    assert np.linalg.norm(grip_path[-1] - grip_path[0]) > 0.05  # the arm's motion is in the file too


def test_bad_worlds_and_steps_raise(env, tmp_path):
    with pytest.raises(ValueError, match="out of range"):
        export_scene(env, tmp_path / "x.usda", worlds=[5])
    with pytest.raises(ValueError, match="steps"):
        record_rollout(env, lambda obs: torch.zeros(2, 7), 0, tmp_path / "y.usda")
