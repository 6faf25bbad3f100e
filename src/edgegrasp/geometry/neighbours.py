"""Radius neighbour queries on scipy KD-trees, returned as flat index pairs (vectorised consumers).

* :func:`radius_pairs` — grouped by query, in query order (NMS's greedy pass needs that order);
* :func:`radius_pairs_unordered` — the same pairs in no particular order, without a Python object per
  pair (for consumers that only sum or take maxima over them: the collision checks).
"""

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


def radius_pairs_unordered(
    tree: cKDTree, queries: np.ndarray, radius: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The (query index, tree point index) pairs of :func:`radius_pairs`, in no particular order.

    Found tree against tree (a KD-tree over the queries, scipy's ``sparse_distance_matrix`` out to the
    largest radius, as a structured array: no Python list per query and no Python int per pair, which
    is what ``query_ball_point`` costs), then each pair kept within its own query's radius. 2–3x faster
    than :func:`radius_pairs` on the collision checks' ~200k pairs of a 1280×720 frame.

    Args:
        tree: KD-tree over (M, D) points.
        queries: (Q, D) query points, same units as the tree.
        radius: a scalar or (Q,) per-query radii (≥ 0).
    Returns:
        ``(query_idx, point_idx)``: two (P,) intp arrays.
    """
    q = np.asarray(queries, dtype=np.float64)
    radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(q),))
    if len(q) == 0 or tree.n == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    pairs = cKDTree(q).sparse_distance_matrix(tree, float(radii.max()), output_type="ndarray")
    keep = pairs["v"] <= radii[pairs["i"]]
    return pairs["i"][keep].astype(np.intp), pairs["j"][keep].astype(np.intp)
