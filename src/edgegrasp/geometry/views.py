"""Approach views and the (view, in-plane angle) -> rotation convention of graspnetAPI.

Gripper frame (graspnetAPI, reference B.2): x = approach direction (from the palm towards the
fingertips), y = closing (width) axis, z = height axis; the origin is the grasp centre.
"""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError

GOLDEN_PHI = (np.sqrt(5.0) - 1.0) / 2.0
"""Fibonacci-lattice constant of graspnetAPI's ``generate_views``."""


def grasp_views(n: int = 300, radius: float = 1.0) -> np.ndarray:
    """Fibonacci lattice on the sphere, exactly graspnetAPI's ``generate_views(N, phi, center=0, r=1)``.

    Args:
        n: number of views (GraspNet uses 300).
        radius: sphere radius.
    Returns:
        (n, 3) float64 unit (times ``radius``) vectors. The grasp *approach* vector is ``-view``.
    """
    if n <= 0:
        raise InputError(f"grasp_views: n must be positive, got {n}")
    i = np.arange(n, dtype=np.float64)
    z = (2.0 * i + 1.0) / n - 1.0
    r_xy = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    x = r_xy * np.cos(2.0 * i * np.pi * GOLDEN_PHI)
    y = r_xy * np.sin(2.0 * i * np.pi * GOLDEN_PHI)
    return radius * np.stack([x, y, z], axis=1)


def views_to_rotation(approach: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrices from approach vectors and in-plane angles (graspnetAPI's convention).

    ``R = [x, y, z] @ Rx(angle)`` with ``x = approach/|approach|``, ``y = normalize(-a_y, a_x, 0)``
    (``[0, 1, 0]`` when the approach is vertical), ``z = x × y``; the angle turns the closing axis
    about the approach axis, starting from a horizontal (z = 0 in that frame) closing axis.

    Args:
        approach: (..., 3) approach vectors (need not be unit length). Labels use ``-grasp_views()``.
        angle: (...) in-plane rotation in radians, broadcastable against ``approach[..., 0]``.
    Returns:
        (..., 3, 3) float64 rotation matrices whose columns are the gripper's x (approach),
        y (closing) and z (height) axes expressed in the input frame.
    """
    a = np.asarray(approach, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise InputError(f"views_to_rotation: approach must have shape (..., 3), got {a.shape}")
    ang = np.asarray(angle, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape[:-1], ang.shape)
    a = np.broadcast_to(a, shape + (3,))
    ang = np.broadcast_to(ang, shape)
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise InputError("views_to_rotation: an approach vector has zero length")
    x = a / norm
    y = np.stack([-a[..., 1], a[..., 0], np.zeros_like(a[..., 0])], axis=-1)
    y_norm = np.linalg.norm(y, axis=-1, keepdims=True)
    vertical = y_norm[..., 0] == 0
    y = np.where(vertical[..., None], np.array([0.0, 1.0, 0.0]), y / np.where(y_norm == 0, 1.0, y_norm))
    z = np.cross(x, y)
    r_view = np.stack([x, y, z], axis=-1)  # (..., 3, 3), columns x, y, z
    c, s = np.cos(ang), np.sin(ang)
    one, zero = np.ones_like(c), np.zeros_like(c)
    r_in_plane = np.stack(
        [np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1), np.stack([zero, s, c], -1)], -2
    )  # (..., 3, 3) rotation about x
    return r_view @ r_in_plane
