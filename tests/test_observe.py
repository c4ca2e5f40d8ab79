"""The privileged state's cube orientation: one of the 24 orientations a cube cannot tell apart, the one nearest the
identity, against a float64 numpy search over the cube's rotation group; through the env as well."""

import itertools

import numpy as np
import torch
import warp as wp

from monopick import EnvConfig, PickPlaceEnv
from monopick.diff.transforms import quat_mul
from monopick.kernels.observe import STATE_SLICES, canonical_cube_quat
from monopick.sim.kinematics import quat_to_matrix


@wp.kernel
def canonicalise(q_in: wp.array(dtype=wp.quat), q_out: wp.array(dtype=wp.quat)):
    i = wp.tid()
    q_out[i] = canonical_cube_quat(q_in[i])


def run_kernel(quats: np.ndarray) -> np.ndarray:
    out = wp.array(np.full_like(quats, np.nan, dtype=np.float32), dtype=wp.quat, device="cpu")  # poisoned
    wp.launch(canonicalise, dim=len(quats), inputs=[wp.array(quats.astype(np.float32), dtype=wp.quat)], outputs=[out])
    return out.numpy().astype(np.float64)


def matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) float64 of unit quaternions (..., 4) x, y, z, w."""
    return quat_to_matrix(torch.from_numpy(q)).numpy()


def cube_group() -> np.ndarray:
    """The 24 signed permutation matrices of determinant +1 (the rotations mapping a cube onto itself)."""
    group = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            s = np.zeros((3, 3))
            s[range(3), perm] = signs
            if np.linalg.det(s) > 0:
                group.append(s)
    return np.stack(group)


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_the_canonical_quaternion_is_the_cube_orientation_nearest_the_identity(rng):
    quats = random_quats(rng, 4096)
    got = run_kernel(quats)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-5)
    assert (got[:, 3] >= 0).all()
    group = cube_group()
    candidates = matrix(quats)[:, None] @ group[None]  # (n, 24, 3, 3): the same cube, every body-frame labelling
    nearest = candidates[np.arange(len(quats)), np.trace(candidates, axis1=2, axis2=3).argmax(1)]
    same_cube = np.abs(matrix(got)[:, None] - candidates).max((2, 3)).min(1)
    assert same_cube.max() < 1e-5  # the output is one of the 24
    trace_gap = np.trace(nearest, axis1=1, axis2=2) - np.trace(matrix(got), axis1=1, axis2=2)
    assert trace_gap.max() < 1e-5  # and as near the identity as the nearest (ties may pick either)


def test_every_labelling_of_one_cube_gives_the_same_quaternion_and_an_upright_cube_its_own(rng):
    quats = random_quats(rng, 512)
    turn = np.array([[0.5, 0.5, 0.5, 0.5], [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)], [1.0, 0.0, 0.0, 0.0]])
    base = run_kernel(quats)
    for s in turn:  # q * s: the cube turned onto itself in its own frame (a 120, 90 and 180 deg turn)
        relabelled = quat_mul(torch.from_numpy(quats), torch.from_numpy(s).expand(len(quats), 4)).numpy()
        np.testing.assert_allclose(run_kernel(-relabelled), base, atol=2e-5)
    yaw = rng.uniform(-0.99, 0.99, 256) * np.pi / 4
    upright = np.stack([0 * yaw, 0 * yaw, np.sin(yaw / 2), np.cos(yaw / 2)], 1)
    np.testing.assert_allclose(run_kernel(upright), upright.astype(np.float32), rtol=0, atol=0)


def test_the_state_reads_a_cube_rolled_a_quarter_turn_as_the_upright_cube_it_equals(rng):
    env = PickPlaceEnv(EnvConfig(num_envs=2, device="cpu", seed=int(rng.integers(1000)), renderer="none"))
    upright = env.reset()["state"][:, STATE_SLICES["white_quat"]].clone()
    coord = env.index.white_coord
    quarter_roll = torch.tensor([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]).expand(2, 4)  # Rx(90 deg)
    env.joint_q[:, coord + 3 : coord + 7] = quat_mul(upright, quarter_roll)  # the same cube, its body axes renamed
    state = env.forward()["state"]
    raw = wp.to_torch(env.state.body_q).reshape(2, -1, 7)[:, env.index.white, 3:7]
    assert (raw - upright).abs().max() > 0.3  # the physics holds the rolled labelling
    torch.testing.assert_close(state[:, STATE_SLICES["white_quat"]], upright, rtol=0, atol=1e-5)
