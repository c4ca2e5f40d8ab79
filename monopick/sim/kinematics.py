"""Grip-site kinematics of the arm with pytorch-kinematics, batched on the env's device, and rotation helpers.

Frames: everything is in the robot-base frame (``base_link``), which is also the simulation's world frame.
"""

from __future__ import annotations

import pytorch_kinematics as pk
import torch

from .scene import robot_urdf_path


class GripKinematics:
    """Forward kinematics and geometric Jacobian of ``grip_site`` (the CPE) over the 6 arm joints.

    The chain is read from the same URDF that Newton imports, so the two agree by construction.
    """

    def __init__(self, device: torch.device | str, dtype: torch.dtype = torch.float32) -> None:
        with open(robot_urdf_path(), "rb") as f:
            urdf = f.read()
        self.chain = pk.build_serial_chain_from_urdf(urdf, "grip_site").to(device=device, dtype=dtype)

    def pose_and_jacobian(self, arm_q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Grip-site pose and Jacobian.

        Args:
            arm_q: (N, 6) arm joint angles [rad].

        Returns:
            ``(position (N, 3) [m], rotation (N, 3, 3), jacobian (N, 6, 6))``; Jacobian rows are linear velocity
            then angular velocity, both in the base frame.
        """
        jac, pose = self.chain.jacobian(arm_q, ret_eef_pose=True)
        return pose[:, :3, 3], pose[:, :3, :3], jac


def quat_to_matrix(quat_xyzw: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) stored x, y, z, w (Newton's order)."""
    x, y, z, w = quat_xyzw.unbind(-1)
    return torch.stack(
        (
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ),
        dim=-1,
    ).reshape(*quat_xyzw.shape[:-1], 3, 3)  # fmt: skip


def rotation_error(target: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
    """Axis-angle vector (..., 3) [rad] of the rotation ``target @ current^T`` that takes ``current`` to ``target``."""
    r = target @ current.transpose(-1, -2)
    quat = pk.matrix_to_quaternion(r)  # w, x, y, z
    quat = torch.where(quat[..., :1] < 0, -quat, quat)
    return pk.quaternion_to_axis_angle(quat)


def yaw_of(quat_xyzw: torch.Tensor) -> torch.Tensor:
    """Rotation about z [rad] of quaternions (..., 4) stored x, y, z, w."""
    x, y, z, w = quat_xyzw.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def finger_yaw(rotation: torch.Tensor) -> torch.Tensor:
    """Yaw [rad] (...,) of the finger axis (the hand's y axis) of hand rotations (..., 3, 3); inverse of
    :func:`downward_grip` for a hand pointing down."""
    return torch.atan2(rotation[..., 1, 1], rotation[..., 0, 1])


def downward_grip(finger_yaw: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (N, 3, 3) of a hand pointing down (z to -z) with its finger axis (y) at ``finger_yaw``."""
    c, s = torch.cos(finger_yaw), torch.sin(finger_yaw)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    x_axis = torch.stack((-s, c, zero), -1)
    y_axis = torch.stack((c, s, zero), -1)
    z_axis = torch.stack((zero, zero, -one), -1)
    return torch.stack((x_axis, y_axis, z_axis), -1)
