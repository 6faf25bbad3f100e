"""Voxel-grid down-sampling of point clouds (Open3D ``voxel_down_sample`` semantics, in numpy)."""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError

DENSE_GRID_CELLS_PER_POINT = 8
"""Grids of at most this many cells per point are counted with ``np.bincount`` over every cell (a dense
array of that size, fast) instead of sorting the voxel keys with ``np.unique``; both give the same
voxels in the same (ascending key) order and the same sums, point by point in input order."""


def column_min(values: np.ndarray) -> np.ndarray:
    """(K,) minimum of each column of an (N, K) array, N ≥ 1: the values of ``values.min(axis=0)``.

    Column by column, because numpy reduces a C-ordered (N, 3) array over axis 0 three elements at a
    time (12 ms for 0.5 M points, against 1.5 ms for three strided 1-D reductions).
    """
    return np.array([values[:, k].min() for k in range(values.shape[1])], dtype=values.dtype)


def column_max(values: np.ndarray) -> np.ndarray:
    """(K,) maximum of each column of an (N, K) array, N ≥ 1 (see :func:`column_min`)."""
    return np.array([values[:, k].max() for k in range(values.shape[1])], dtype=values.dtype)


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """One point per occupied voxel: the mean of the points inside it.

    The grid starts half a voxel below the points' minimum corner, as Open3D places it, so the result
    equals Open3D's (and hence GraspNet's / GSNet's) down-sampled cloud up to row order.
    Hand-written to keep Open3D out of the dependencies.

    Args:
        points: (N, 3) float, metres, any frame.
        voxel_size: voxel edge, metres, > 0.
    Returns:
        (M, 3) float64 voxel means, metres, same frame, M ≤ N, rows sorted by voxel index.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"voxel_downsample: expected (N, 3) points, got {p.shape}")
    if not voxel_size > 0:
        raise InputError(f"voxel_downsample: voxel_size must be > 0 m, got {voxel_size}")
    if not np.isfinite(p).all():
        raise InputError("voxel_downsample: points contain NaN or inf")
    if len(p) == 0:
        return np.zeros((0, 3))
    grid_origin = column_min(p) - 0.5 * voxel_size
    scaled = np.subtract(p, grid_origin)  # the same three float64 operations as floor((p − o) / v),
    np.divide(scaled, voxel_size, out=scaled)  # in place: one temporary instead of three
    cells = np.floor(scaled, out=scaled).astype(np.int64)  # (N, 3) ≥ 0
    dims = column_max(cells) + 1
    if float(np.prod(dims, dtype=np.float64)) <= DENSE_GRID_CELLS_PER_POINT * len(p):
        keys = np.ravel_multi_index(cells.T, dims)  # one int64 per voxel
        all_counts = np.bincount(keys, minlength=int(np.prod(dims)))  # (cells,)
        occupied = np.flatnonzero(all_counts)  # ascending keys: np.unique's order
        slot = np.zeros(len(all_counts), dtype=np.int64)
        slot[occupied] = np.arange(len(occupied))
        inverse, counts = slot[keys], all_counts[occupied]
    else:
        try:
            keys = np.ravel_multi_index(cells.T, dims)  # one int64 per voxel
            _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
        except ValueError:  # the grid has more cells than an int64 can index: compare rows instead
            _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.stack([np.bincount(inverse, weights=p[:, i], minlength=len(counts)) for i in range(3)], axis=1)
    return sums / counts[:, None]
