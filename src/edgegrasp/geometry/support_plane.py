"""The dominant plane of a point cloud (RANSAC + least squares), and how much of a depth image stands off it.

Used by the predictor to recognise an empty table: a frame whose workspace (almost) all lies on one
plane holds nothing to grasp; and to lift grasps clear of that plane (``grasp.table_lift``).
Deterministic (seeded sampling); numpy, and scipy's median filter.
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
GRID_PIXELS = 40_000
"""Most valid pixels :func:`off_plane_share_image` keeps: it reads every s-th row and column, the least s
that leaves at most this many."""
MEDIAN_WINDOW = 5
"""Side of the square window, in kept pixels, over which :func:`off_plane_share_image` takes the median
height: a sensor's per-pixel noise shrinks about 4× in it, an object a few windows wide keeps its height."""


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


def off_plane_share_image(depth_m: np.ndarray, mask: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                          height: float, seed: int = 0, max_pixels: int = GRID_PIXELS,
                          window: int = MEDIAN_WINDOW) -> float:
    """Share of the masked pixels whose local median height off the depth image's dominant plane exceeds
    ``height`` m: a flat object (a domino 1 cm high) stands out of a noisy table this way, where single
    pixels of noise do not.

    Every s-th row and column is kept (s the least that leaves ≤ ``max_pixels`` masked pixels); the plane is
    fitted to their points (:func:`fit_dominant_plane`, seeded), each pixel's distance to it is replaced by
    the median over a ``window`` × ``window`` neighbourhood of kept pixels (pixels outside the mask count
    as on the plane), and the share above ``height`` is taken over the masked pixels. 0 for < 3 of them.

    Args:
        depth_m: (H, W) depth, metres (0 = no reading); mask: (H, W) bool, the pixels that count.
        fx, fy, cx, cy: the depth camera's intrinsics, pixels.
    """
    from scipy.ndimage import median_filter  # scipy: the median filter is C; numpy has none

    depth, keep = np.asarray(depth_m), np.asarray(mask, bool)
    if depth.shape != keep.shape or depth.ndim != 2:
        raise InputError(f"off_plane_share_image: depth {depth.shape} and mask {keep.shape} must be one "
                         "(H, W) shape")
    s = max(1, int(np.ceil(np.sqrt(np.count_nonzero(keep) / max_pixels))))
    depth = depth[::s, ::s].astype(np.float64)  # the kept pixels only
    keep = keep[::s, ::s] & (depth > 0)
    if keep.sum() < MIN_PLANE_POINTS:
        return 0.0
    rows, cols = np.nonzero(keep)
    z = depth[rows, cols]
    points = np.stack([(cols * s - cx) * z / fx, (rows * s - cy) * z / fy, z], axis=1)
    residual = np.zeros(depth.shape)
    residual[rows, cols] = fit_dominant_plane(points, seed=seed).distance(points)
    local = median_filter(residual, size=window, mode="constant", cval=0.0)
    return float((local[rows, cols] > height).mean())
