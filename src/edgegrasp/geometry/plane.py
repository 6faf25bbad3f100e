"""The dominant plane of a point cloud (the table under a tabletop or bin scene): a seeded RANSAC and a
least-squares refit, its normal towards the camera. Used by the real-frame benchmark's object mask
(``eval.real_frame``) and by the network image's height-above-table channel (``models.inputs``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edgegrasp.errors import InputError

PLANE_RANSAC_ITERATIONS = 300
"""Random 3-point hypotheses tried by :func:`fit_plane_ransac`."""
PLANE_INLIER_THRESHOLD_M = 0.005
"""Largest point-to-plane distance (5 mm) of a table inlier, during RANSAC and the refit."""
PLANE_RANSAC_SEED = 0
"""Seed of the RANSAC sampling (the fit is deterministic for one frame)."""
PLANE_SCORE_POINTS = 20_000
"""Hypotheses are scored on a seeded random subset of this many points (the refit uses them all)."""
PLANE_REFIT_ROUNDS = 2
"""Least-squares refits on the inliers after the best hypothesis."""
MIN_PLANE_POINTS = 3


@dataclass(frozen=True)
class Plane:
    """The plane ``normal · x + offset = 0`` (camera frame, metres), ``normal`` a unit (3,) vector.

    Oriented so that the camera (the origin) lies on the positive side: ``offset > 0``, and
    :meth:`height` is positive above the table as seen from the camera.
    """

    normal: np.ndarray
    offset: float

    def height(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points, metres → (N,) float64 signed distance to the plane, metres (+: camera side)."""
        return np.asarray(points, dtype=np.float64) @ self.normal + self.offset

    def oriented_towards_camera(self) -> Plane:
        """The same plane with its normal turned towards the camera (the origin)."""
        return self if self.offset >= 0 else Plane(-self.normal, -self.offset)


@dataclass(frozen=True)
class PlaneFit:
    """Result of :func:`fit_plane_ransac`.

    Attributes:
        plane: the refitted plane, normal towards the camera.
        inliers: (N,) bool, the points within the inlier threshold of ``plane``.
    """

    plane: Plane
    inliers: np.ndarray

    @property
    def inlier_share(self) -> float:
        return float(self.inliers.mean()) if self.inliers.size else 0.0


def _least_squares_plane(points: np.ndarray) -> Plane:
    """Total-least-squares plane of (N ≥ 3, 3) points: through the centroid, normal = smallest PCA axis."""
    centroid = points.mean(axis=0)
    centred = points - centroid
    _, vectors = np.linalg.eigh(centred.T @ centred)
    normal = vectors[:, 0]
    return Plane(normal, float(-normal @ centroid)).oriented_towards_camera()


def fit_plane_ransac(
    points: np.ndarray,
    iterations: int = PLANE_RANSAC_ITERATIONS,
    threshold_m: float = PLANE_INLIER_THRESHOLD_M,
    seed: int = PLANE_RANSAC_SEED,
    score_points: int = PLANE_SCORE_POINTS,
) -> PlaneFit:
    """The dominant plane of a point cloud (the table), by RANSAC then a least-squares refit.

    Args:
        points: (N, 3) points, metres (camera frame), N ≥ 3.
        iterations: 3-point hypotheses tried.
        threshold_m: inlier distance, metres.
        seed: seed of the sampling.
        score_points: hypotheses are counted on at most this many randomly chosen points.
    Returns:
        PlaneFit: the plane (normal towards the camera) and the (N,) inlier mask over all points.
    Raises:
        InputError: fewer than 3 points, or all hypotheses degenerate (collinear points).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"fit_plane_ransac: expected (N, 3) points, got {p.shape}")
    if len(p) < MIN_PLANE_POINTS:
        raise InputError(f"fit_plane_ransac: need at least {MIN_PLANE_POINTS} points, got {len(p)}")
    rng = np.random.default_rng(seed)
    subset = p if len(p) <= score_points else p[rng.choice(len(p), score_points, replace=False)]
    triples = subset[rng.integers(0, len(subset), size=(iterations, 3))]  # (I, 3, 3)
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    good = lengths > 1e-12
    if not good.any():
        raise InputError("fit_plane_ransac: every sampled triple is degenerate (collinear points)")
    normals = normals[good] / lengths[good, None]
    offsets = -np.einsum("ij,ij->i", normals, triples[good, 0])
    counts = (np.abs(subset @ normals.T + offsets) < threshold_m).sum(axis=0)  # (I,)
    best = int(np.argmax(counts))
    plane = Plane(normals[best], float(offsets[best])).oriented_towards_camera()
    inliers = np.abs(plane.height(p)) < threshold_m
    for _ in range(PLANE_REFIT_ROUNDS):
        if inliers.sum() < MIN_PLANE_POINTS:
            break
        plane = _least_squares_plane(p[inliers])
        inliers = np.abs(plane.height(p)) < threshold_m
    return PlaneFit(plane, inliers)
