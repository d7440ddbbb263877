"""Quaternions and rotation matrices: ``sdbd.verify.quaternion_matrix`` (scalar-first
``(w, x, y, z)``, body frame → world, the convention of ``Packing.body_quat``),
``plugins.dem.matrix_to_quat`` / ``random_quaternions`` and the rotations of the template
volume sampler, against known rotations, rotation vectors and a hand-written Hamilton product."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from plugins import dem
from sdbd import templates
from sdbd.verify import quaternion_matrix


def hamilton(p, q):
    """Product of scalar-first quaternions (..., 4): the rotation q, then p."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def axis_angle_quat(u, theta):
    u = np.asarray(u, float) / np.linalg.norm(u)
    return np.array([math.cos(theta / 2), *(math.sin(theta / 2) * u)])


@pytest.mark.parametrize("q, r", [
    ([1, 0, 0, 0], np.eye(3)),
    ([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], [[0, -1, 0], [1, 0, 0], [0, 0, 1]]),  # +90° about z
    ([0, 1, 0, 0], np.diag([1, -1, -1])),  # 180° about x
    ([math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0], [[1, 0, 0], [0, 0, -1], [0, 1, 0]]),  # +90° about x
    ([2, 0, 0, 0], np.eye(3)),  # normalised first
])
def test_known_rotations(q, r):
    np.testing.assert_allclose(quaternion_matrix(q), r, atol=1e-15)
    np.testing.assert_allclose(dem.quat_to_matrix(q), r, atol=1e-15)


def test_axis_angle_and_composition():
    """``(cos θ/2, sin θ/2 u)`` turns by θ about u (right-handed), and the Hamilton product is
    the matrix product."""
    rng = np.random.default_rng(3)
    u = rng.normal(size=(200, 3))
    theta = rng.uniform(-2 * math.pi, 2 * math.pi, 200)
    q = np.array([axis_angle_quat(a, t) for a, t in zip(u, theta)])
    rv = u / np.linalg.norm(u, axis=1, keepdims=True) * theta[:, None]
    R = quaternion_matrix(q)
    np.testing.assert_allclose(R, Rotation.from_rotvec(rv).as_matrix(), atol=1e-14)
    # a point on the axis stays, a perpendicular one turns by theta
    p = np.cross(u, rng.normal(size=(200, 3)))
    rp = np.einsum("nij,nj->ni", R, p)
    cos_t = np.einsum("ni,ni->n", rp, p) / np.einsum("ni,ni->n", p, p)
    np.testing.assert_allclose(cos_t, np.cos(theta), atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, u), u, atol=1e-14)
    q2 = q[::-1]
    np.testing.assert_allclose(quaternion_matrix(hamilton(q, q2)), R @ quaternion_matrix(q2), atol=1e-14)


def test_shapes_and_bad_input():
    q = np.tile([1.0, 0, 0, 0], (2, 3, 1))
    assert quaternion_matrix(q).shape == (2, 3, 3, 3)
    assert quaternion_matrix(np.zeros((0, 4))).shape == (0, 3, 3)
    assert dem.matrix_to_quat(np.zeros((0, 3, 3))).shape == (0, 4)
    assert dem.matrix_to_quat(np.broadcast_to(np.eye(3), (2, 5, 3, 3))).shape == (2, 5, 4)
    with pytest.raises(ValueError, match="length 4"):
        quaternion_matrix([1.0, 0, 0])


def test_matrix_to_quat_inverts_and_is_canonical():
    rng = np.random.default_rng(4)
    q = dem.random_quaternions(500, rng)
    q[::2] *= -1  # the same rotations with w < 0
    q2 = dem.matrix_to_quat(quaternion_matrix(q))
    assert np.all(q2[:, 0] >= 0)
    np.testing.assert_allclose(q2, q * np.sign(q[:, :1]), atol=1e-14)
    np.testing.assert_allclose(dem.matrix_to_quat(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])),
                               [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], atol=1e-15)


@pytest.mark.parametrize("make", ["dem", "templates"])
def test_random_rotations_are_uniform(make):
    """Haar-uniform rotations: E[R] = 0 entry by entry (each entry has variance 1/3, so the
    mean of n has a standard error of 1/sqrt(3n)), E[R_ij²] = 1/3, and det R = 1."""
    n = 20000
    rng = np.random.default_rng(11)
    R = quaternion_matrix(dem.random_quaternions(n, rng)) if make == "dem" else templates._random_rotations(n, rng)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    se = 1 / math.sqrt(3 * n)
    assert np.abs(R.mean(axis=0)).max() < 5 * se
    assert np.abs((R**2).mean(axis=0) - 1 / 3).max() < 5 * math.sqrt(4 / 45 / n)  # var of R_ij² is 4/45


def test_template_rotations_read_the_draws_scalar_first():
    rng = np.random.default_rng(5)
    q = rng.normal(size=(50, 4))
    np.testing.assert_allclose(templates._random_rotations(50, np.random.default_rng(5)), quaternion_matrix(q),
                               atol=1e-15)
