"""Rigid transforms as torch tensors, differentiable: ``(..., 7)`` = position (3) then quaternion x, y, z, w (4),
Newton's and Warp's layout. Quaternions need not be unit: they are normalised where they rotate."""

from __future__ import annotations

import torch


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``a b`` of quaternions (..., 4) stored x, y, z, w."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        dim=-1,
    )


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``v`` (..., 3) rotated by the normalised quaternion ``q`` (..., 4)."""
    q = q / q.norm(dim=-1, keepdim=True)
    xyz, w = q[..., :3], q[..., 3:]
    t = 2.0 * torch.cross(xyz, v, dim=-1)
    return v + w * t + torch.cross(xyz, t, dim=-1)


def transform_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The pose ``a * b`` (..., 7): ``b`` expressed in ``a``'s frame, then ``a``."""
    qa = a[..., 3:] / a[..., 3:].norm(dim=-1, keepdim=True)
    return torch.cat((a[..., :3] + quat_rotate(qa, b[..., :3]), quat_mul(qa, b[..., 3:])), dim=-1)


def yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    """Quaternions (..., 4) of rotations by ``yaw`` [rad] about +z."""
    half = 0.5 * yaw
    zero = torch.zeros_like(half)
    return torch.stack((zero, zero, torch.sin(half), torch.cos(half)), dim=-1)


def axis_angle_quat(rotvec: torch.Tensor) -> torch.Tensor:
    """Quaternions (..., 4) of axis-angle vectors (..., 3) [rad]; smooth at 0."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(half) / angle -> 1/2 at 0: a series there keeps the gradient finite.
    scale = torch.where(angle > 1e-4, torch.sin(half) / angle.clamp_min(1e-12), 0.5 - angle * angle / 48.0)
    return torch.cat((rotvec * scale, torch.cos(half)), dim=-1)


def quat_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angle [rad] (...,) of the rotation between unit quaternions ``a`` and ``b`` (..., 4)."""
    dot = (a * b).sum(-1).abs() / (a.norm(dim=-1) * b.norm(dim=-1))
    return 2.0 * torch.acos(dot.clamp(max=1.0))
