"""The dominant plane of a point cloud (RANSAC + least squares), and how much of the cloud stands off it.

Used by the predictor to recognise an empty table: a frame whose workspace points (almost) all lie on
one plane holds nothing to grasp. Deterministic (seeded sampling), numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edgegrasp.errors import InputError

PLANE_INLIER_DIST = 0.005
"""Distance to a candidate plane within which a point supports it, m (a few times a depth camera's noise)."""
PLANE_ITERATIONS = 200
"""RANSAC candidate planes."""
PLANE_SAMPLE = 4000
"""Points the candidates are scored on (a random subset of a larger cloud)."""
MIN_PLANE_POINTS = 3
"""Points that define a plane."""
FRACTION_SAMPLE = 20_000
"""Points on which :func:`off_plane_fraction` counts (a seeded subset of a larger cloud)."""


@dataclass(frozen=True)
class Plane:
    """``normal · p + offset = 0``, unit ``normal`` (pointing towards the camera origin's side)."""

    normal: np.ndarray
    offset: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points, metres → (N,) float64 unsigned distances to the plane, metres."""
        return np.abs(np.asarray(points, dtype=np.float64) @ self.normal + self.offset)


def fit_dominant_plane(
    points: np.ndarray,
    inlier_dist: float = PLANE_INLIER_DIST,
    iterations: int = PLANE_ITERATIONS,
    sample: int = PLANE_SAMPLE,
    seed: int = 0,
) -> Plane:
    """The plane that most points lie on: RANSAC on a seeded subset, refined by least squares.

    Args:
        points: (N, 3) float, metres, N ≥ 3.
        inlier_dist: support distance of a candidate plane, m.
        iterations: candidate planes tried.
        sample: points scored per candidate (all when fewer).
        seed: sampling seed (the same cloud always gives the same plane).
    Raises:
        InputError: fewer than 3 points, or not an (N, 3) array.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < MIN_PLANE_POINTS:
        raise InputError(f"fit_dominant_plane: expected (N ≥ 3, 3) points, got shape {p.shape}")
    rng = np.random.default_rng(seed)
    subset = p if len(p) <= sample else p[rng.integers(0, len(p), sample)]
    triples = rng.integers(0, len(subset), (iterations, MIN_PLANE_POINTS))
    a, b, c = subset[triples[:, 0]], subset[triples[:, 1]], subset[triples[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not ok.any():  # all points on a line or coincident: any plane through them
        return Plane(np.array([0.0, 0.0, 1.0]), -float(p[:, 2].mean()))
    normals = normals[ok] / norms[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, a[ok])
    support = (np.abs(subset @ normals.T + offsets) < inlier_dist).sum(axis=0)
    best = int(np.argmax(support))
    inliers = subset[np.abs(subset @ normals[best] + offsets[best]) < inlier_dist]
    centre = inliers.mean(axis=0)
    normal = np.linalg.svd(inliers - centre, full_matrices=False)[2][2]
    if normal @ centre > 0:  # face the camera at the origin
        normal = -normal
    return Plane(normal, -float(normal @ centre))


def off_plane_fraction(points: np.ndarray, height: float, seed: int = 0,
                       max_points: int = FRACTION_SAMPLE) -> float:
    """Share of ``points`` farther than ``height`` m from the cloud's dominant plane (0 for < 3 points).

    Counted on a seeded subset of at most ``max_points`` points (standard error < 0.03 % at 0.2 %).
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < MIN_PLANE_POINTS:
        return 0.0
    rng = np.random.default_rng(seed)
    if len(p) > max_points:
        p = p[rng.integers(0, len(p), max_points)]  # with replacement: O(max_points)
    plane = fit_dominant_plane(p, seed=seed)
    return float((plane.distance(p) > height).mean())
