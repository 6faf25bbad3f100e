"""The model points graspnetAPI's evaluator sees: a model's ply vertices, voxel-averaged at 8 mm.

The evaluator's empty-grasp test counts these points between the fingers (reference E.3d), so the
labeller uses the same points to avoid labelling grasps that the metric would call empty.
"""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError

EVAL_VOXEL_SIZE = 0.008
"""Voxel edge of ``eval_scene``'s ``voxel_sample_points`` on model points, m."""


def voxel_average(points: np.ndarray, voxel_size: float = EVAL_VOXEL_SIZE) -> np.ndarray:
    """Mean of the points in each occupied voxel, with open3d's ``voxel_down_sample`` grid.

    The grid starts half a voxel below the points' minimum corner, as open3d's does, so the result
    matches the evaluator's point set (up to order). Hand-written to keep open3d out of the dependencies.

    Args:
        points: (N, 3) float, metres, any frame.
        voxel_size: voxel edge, m.
    Returns:
        (M, 3) float64 voxel centroids, M ≤ N, sorted by voxel index.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"voxel_average: expected (N, 3) points, got {p.shape}")
    if voxel_size <= 0:
        raise InputError(f"voxel_average: voxel_size must be > 0 m, got {voxel_size}")
    if len(p) == 0:
        return np.zeros((0, 3))
    origin = p.min(axis=0) - 0.5 * voxel_size
    keys = np.floor((p - origin) / voxel_size).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, p)
    return sums / counts[:, None]
