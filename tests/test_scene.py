"""The robot description feeds Newton and pytorch-kinematics identically."""

from pathlib import Path

import newton
import numpy as np
import pytorch_kinematics as pk
import torch
import warp as wp

from monopick.sim.scene import ARM_JOINTS, FINGER_JOINTS, build_scene, robot_urdf_path


def test_urdf_loads_in_both_with_the_standard_names():
    model, index = build_scene(1, device="cpu")
    chain = pk.build_chain_from_urdf(Path(robot_urdf_path()).read_bytes())
    assert chain.get_joint_parameter_names() == list(ARM_JOINTS + FINGER_JOINTS)
    labels = [label.rsplit("/", 1)[-1] for label in model.body_label]
    for name in ("base_link", "wrist_3_link", "ee_link", "grip_site", "camera_link", "panda_hand"):
        assert name in labels
    assert model.world_count == 1 and index.bodies_per_world == model.body_count


def test_pytorch_kinematics_matches_newton_bodies(rng):
    """Random joint configurations: pk FK of grip site, finger tips and camera equals Newton's body poses (< 1 mm)."""
    worlds = 8
    model, index = build_scene(worlds, device="cpu")
    joint_q = model.joint_q.numpy().reshape(worlds, index.coords_per_world)
    arm = rng.uniform(-np.pi, np.pi, size=(worlds, 6))
    fingers = rng.uniform(0.0, 0.04, size=(worlds, 2))
    joint_q[:, 0:6], joint_q[:, 6:8] = arm, fingers
    state = model.state()
    newton.eval_fk(model, wp.array(joint_q.ravel(), dtype=float), model.joint_qd, state)
    body_q = state.body_q.numpy().reshape(worlds, index.bodies_per_world, 7)

    chain = pk.build_chain_from_urdf(Path(robot_urdf_path()).read_bytes()).to(dtype=torch.float64)
    fk = chain.forward_kinematics(torch.tensor(np.concatenate([arm, fingers], 1)))
    for name, body in (
        ("grip_site", index.grip_site),
        ("panda_leftfinger_tip", index.left_tip),
        ("panda_rightfinger_tip", index.right_tip),
        ("camera_link", index.camera),
    ):
        pk_pos = fk[name].get_matrix()[:, :3, 3].numpy()
        np.testing.assert_allclose(body_q[:, body, :3], pk_pos, atol=1e-3, err_msg=name)
        pk_rot = fk[name].get_matrix()[:, :3, :3].numpy()
        newton_rot = np.stack([np.array(wp.quat_to_matrix(wp.quat(*q))).reshape(3, 3) for q in body_q[:, body, 3:]])
        np.testing.assert_allclose(newton_rot, pk_rot, atol=1e-4, err_msg=name)


def test_pytorch_kinematics_jacobian_matches_finite_differences_of_newtons_fk(rng):
    """The IK's Jacobian (pytorch-kinematics, float32 as the env runs it) against central differences of the grip
    site's pose under Newton's forward kinematics, in float64 arithmetic on float32 poses."""
    worlds, h = 6, 2e-3
    model, index = build_scene(worlds * 12, device="cpu")
    arm = rng.uniform(-np.pi, np.pi, size=(worlds, 6))
    q = model.joint_q.numpy().reshape(worlds, 12, index.coords_per_world).astype(np.float64)
    q[..., 0:6] = arm[:, None, :]
    for j in range(6):  # poses 2j and 2j + 1 of each world: joint j moved by +h and -h
        q[:, 2 * j, j] += h
        q[:, 2 * j + 1, j] -= h
    state = model.state()
    newton.eval_fk(model, wp.array(q.ravel(), dtype=float), model.joint_qd, state)
    grip = state.body_q.numpy().reshape(worlds, 12, index.bodies_per_world, 7)[:, :, index.grip_site]
    grip = grip.astype(np.float64)
    position, rotation = grip[..., :3], np.array([[quat_matrix(x[3:]) for x in w] for w in grip])
    linear = (position[:, 0::2] - position[:, 1::2]) / (2 * h)  # (worlds, 6 joints, 3)
    turn = np.einsum("wjab,wjcb->wjac", rotation[:, 0::2], rotation[:, 1::2])  # R(q + h) R(q - h)^T
    angular = np.stack([turn[..., 2, 1] - turn[..., 1, 2], turn[..., 0, 2] - turn[..., 2, 0],
                        turn[..., 1, 0] - turn[..., 0, 1]], axis=-1) / 2 / (2 * h)  # fmt: skip
    from monopick.sim.kinematics import GripKinematics

    _, _, jacobian = GripKinematics("cpu").pose_and_jacobian(torch.tensor(arm, dtype=torch.float32))
    reference = np.concatenate([linear, angular], axis=2).transpose(0, 2, 1)  # (worlds, 6 rows, 6 joints)
    np.testing.assert_allclose(jacobian.numpy(), reference, atol=2e-3)
    assert np.abs(reference).max() > 0.5  # the poses reach: the comparison is not between zeros


def quat_matrix(xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = xyzw / np.linalg.norm(xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
