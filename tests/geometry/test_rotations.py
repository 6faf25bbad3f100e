"""SE(3)/SO(3) helpers: round trips, hand-computed angles and transforms."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.rotations import (
    apply_transform,
    compose_transforms,
    invert_transform,
    make_transform,
    matrix_to_quaternion,
    quaternion_to_matrix,
    random_rotations,
    random_transforms,
    rotation_angle,
)


def rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_make_and_apply_by_hand():
    # 90° about z then shift by (1, 2, 3): (1, 0, 0) -> (0, 1, 0) + (1, 2, 3) = (1, 3, 3)
    t = make_transform(rot_z(np.pi / 2), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(t[3], [0, 0, 0, 1])
    np.testing.assert_allclose(apply_transform(t, [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), [[1, 3, 3], [1, 2, 3]])
    assert make_transform(random_rotations(5, 0), np.zeros(3)).shape == (5, 4, 4)  # broadcast


def test_invert_round_trip():
    ts = random_transforms(20, rng=1)
    inv = invert_transform(ts)
    np.testing.assert_allclose(inv @ ts, np.tile(np.eye(4), (20, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(inv, np.linalg.inv(ts), atol=1e-12)
    points = np.random.default_rng(2).normal(size=(30, 3))
    back = apply_transform(inv[0], apply_transform(ts[0], points))
    np.testing.assert_allclose(back, points, atol=1e-12)


def test_compose_order():
    a, b = random_transforms(2, rng=3)
    points = np.random.default_rng(4).normal(size=(10, 3))
    # compose(a, b) applies b first
    np.testing.assert_allclose(
        apply_transform(compose_transforms(a, b), points),
        apply_transform(a, apply_transform(b, points)),
        atol=1e-12,
    )
    np.testing.assert_allclose(compose_transforms(a), a)
    np.testing.assert_allclose(compose_transforms(a, invert_transform(a), b), b, atol=1e-12)


def test_rotation_angle_by_hand():
    np.testing.assert_allclose(rotation_angle(rot_z(0.3), rot_z(0.3)), 0.0, atol=1e-7)
    np.testing.assert_allclose(rotation_angle(rot_z(0.1), rot_z(0.6)), 0.5, atol=1e-12)
    np.testing.assert_allclose(rotation_angle(np.eye(3), np.diag([1.0, -1.0, -1.0])), np.pi, atol=1e-12)
    # batches broadcast: angle to a z-rotation by theta is |theta| for theta in [-pi, pi]
    thetas = np.linspace(-3.0, 3.0, 13)
    rs = np.stack([rot_z(t) for t in thetas])
    np.testing.assert_allclose(rotation_angle(rs, np.eye(3)), np.abs(thetas), atol=1e-7)


def test_rotation_angle_is_invariant_and_symmetric():
    r1, r2, g = random_rotations(50, 5), random_rotations(50, 6), random_rotations(50, 7)
    a = rotation_angle(r1, r2)
    assert np.all((a >= 0) & (a <= np.pi))
    np.testing.assert_allclose(rotation_angle(r2, r1), a, atol=1e-9)
    np.testing.assert_allclose(rotation_angle(g @ r1, g @ r2), a, atol=1e-7)
    np.testing.assert_allclose(rotation_angle(r1 @ g, r2 @ g), a, atol=1e-7)


def test_quaternion_round_trip():
    rs = random_rotations(100, 8)
    q = matrix_to_quaternion(rs)
    assert q.shape == (100, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(quaternion_to_matrix(q), rs, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(-3.0 * q), rs, atol=1e-12)  # sign and scale free
    # 90° about z: (x, y, z, w) = (0, 0, sin 45°, cos 45°)
    np.testing.assert_allclose(matrix_to_quaternion(rot_z(np.pi / 2)), [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    assert quaternion_to_matrix(np.zeros((2, 3, 4)) + [0, 0, 0, 1]).shape == (2, 3, 3, 3)


def test_random_rotations_are_rotations():
    rs = random_rotations(200, 9)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", rs, rs), np.tile(np.eye(3), (200, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rs), 1.0, atol=1e-12)
    np.testing.assert_array_equal(random_rotations(3, 10), random_rotations(3, 10))  # seeded


def test_errors():
    with pytest.raises(InputError, match=r"\(\.\.\., 4, 4\)"):
        invert_transform(np.eye(3))
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        apply_transform(np.eye(4), np.zeros((3, 4)))
    with pytest.raises(InputError, match="zero norm"):
        quaternion_to_matrix(np.zeros(4))
    with pytest.raises(InputError, match="at least one"):
        compose_transforms()
