"""Radius neighbour queries on scipy KD-trees, returned as flat index pairs (vectorised consumers)."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree


def radius_pairs(
    tree: cKDTree, queries: np.ndarray, radius: float | np.ndarray, workers: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """All (query index, tree point index) pairs within ``radius`` (inclusive).

    Args:
        tree: KD-tree over (M, D) points.
        queries: (Q, D) query points, same units as the tree.
        radius: a scalar or (Q,) per-query radii.
        workers: threads of the query (scipy's ``workers``; -1 = all cores); the pairs do not depend on it.
    Returns:
        ``(query_idx, point_idx)``: two (P,) intp arrays, grouped by query in query order.
    """
    # query_ball_point returns one Python list per query; flatten them in C through itertools
    hits = tree.query_ball_point(np.asarray(queries, dtype=np.float64), radius, workers=workers)
    counts = np.fromiter(map(len, hits), dtype=np.intp, count=len(hits))
    points = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.intp, count=int(counts.sum()))
    return np.repeat(np.arange(len(hits), dtype=np.intp), counts), points
