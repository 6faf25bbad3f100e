"""Small SO(3) / SE(3) helpers on numpy arrays (batched, float64).

Transforms are (..., 4, 4) homogeneous matrices ``T_a_from_b`` that map points given in frame b to
frame a: ``p_a = R p_b + t``. Quaternions use scipy's scalar-last order ``(x, y, z, w)``.
Rotation conversions go through ``scipy.spatial.transform.Rotation`` (well-kept, handles the
numerically delicate branches of matrix -> quaternion).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from edgegrasp.errors import InputError


def _as_transforms(transform: np.ndarray, name: str = "transform") -> np.ndarray:
    t = np.asarray(transform, dtype=np.float64)
    if t.ndim < 2 or t.shape[-2:] != (4, 4):
        raise InputError(f"{name}: expected (..., 4, 4) homogeneous transforms, got shape {t.shape}")
    return t


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Stack ``R`` (..., 3, 3) and ``t`` (..., 3, metres) into (..., 4, 4) float64 transforms.

    Batch dims of ``R`` and ``t`` broadcast against each other.
    """
    r = np.asarray(rotation, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    if r.shape[-2:] != (3, 3) or t.shape[-1:] != (3,):
        raise InputError(f"make_transform: expected (..., 3, 3) and (..., 3), got {r.shape} and {t.shape}")
    batch = np.broadcast_shapes(r.shape[:-2], t.shape[:-1])
    out = np.zeros(batch + (4, 4))
    out[..., :3, :3] = r
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def invert_transform(transform: np.ndarray) -> np.ndarray:
    """Inverse of rigid (..., 4, 4) transforms: ``[Rᵀ, −Rᵀ t]`` (exact for rigid T, no general inverse)."""
    t = _as_transforms(transform)
    r_inv = np.swapaxes(t[..., :3, :3], -1, -2)
    return make_transform(r_inv, -np.einsum("...ij,...j->...i", r_inv, t[..., :3, 3]))


def compose_transforms(*transforms: np.ndarray) -> np.ndarray:
    """Product ``T_1 @ T_2 @ ... @ T_k`` (apply the last one first), batch dims broadcast."""
    if not transforms:
        raise InputError("compose_transforms: needs at least one transform")
    out = _as_transforms(transforms[0])
    for t in transforms[1:]:
        out = out @ _as_transforms(t)
    return out


def apply_transform(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map points through one transform ``T_a_from_b``.

    Args:
        transform: (4, 4) rigid transform, metres.
        points: (N, 3) points, metres, frame b.
    Returns:
        (N, 3) float64 points, metres, frame a.
    """
    t = _as_transforms(transform)
    if t.shape != (4, 4):
        raise InputError(f"apply_transform: expected one (4, 4) transform, got {t.shape}")
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"apply_transform: expected (N, 3) points, got {p.shape}")
    return p @ t[:3, :3].T + t[:3, 3]


def rotation_angle(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, ``arccos((tr(R1 R2ᵀ) − 1) / 2)``, radians in [0, π].

    Args:
        r1, r2: (..., 3, 3) rotation matrices; batch dims broadcast.
    Returns:
        (...) float64 angles.
    """
    a = np.asarray(r1, dtype=np.float64)
    b = np.asarray(r2, dtype=np.float64)
    if a.shape[-2:] != (3, 3) or b.shape[-2:] != (3, 3):
        raise InputError(f"rotation_angle: expected (..., 3, 3) matrices, got {a.shape} and {b.shape}")
    trace = np.einsum("...ij,...ij->...", a, b)  # tr(A Bᵀ) = sum of the elementwise product
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) float64 unit quaternions ``(x, y, z, w)`` with ``w ≥ 0``."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise InputError(f"matrix_to_quaternion: expected (..., 3, 3) matrices, got {r.shape}")
    batch = r.shape[:-2]
    q = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat(canonical=True)
    return q.reshape(batch + (4,))


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions ``(x, y, z, w)`` (normalised here) -> (..., 3, 3) float64 rotation matrices."""
    q = np.asarray(quaternion, dtype=np.float64)
    if q.ndim < 1 or q.shape[-1] != 4:
        raise InputError(f"quaternion_to_matrix: expected (..., 4) quaternions (x, y, z, w), got {q.shape}")
    if np.any(np.linalg.norm(q, axis=-1) == 0):
        raise InputError("quaternion_to_matrix: a quaternion has zero norm")
    batch = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(batch + (3, 3))


def random_rotations(n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """(n, 3, 3) float64 rotations drawn uniformly (Haar measure) on SO(3)."""
    return Rotation.random(n, random_state=np.random.default_rng(rng)).as_matrix().reshape(n, 3, 3)


def random_transforms(
    n: int, max_translation: float = 1.0, rng: np.random.Generator | int | None = None
) -> np.ndarray:
    """(n, 4, 4) rigid transforms: uniform rotations, translations uniform in ±``max_translation`` m."""
    gen = np.random.default_rng(rng)
    return make_transform(random_rotations(n, gen), gen.uniform(-max_translation, max_translation, (n, 3)))
