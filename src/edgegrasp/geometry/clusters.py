"""Euclidean clustering of a point cloud: points closer than a linking radius share a cluster.

The table-top segmentation step of PCL's ``EuclideanClusterExtraction``, written on scipy (a KD-tree's
pairs within the radius, then the connected components of that graph) because PCL and Open3D are not
dependencies here.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from edgegrasp.errors import InputError


def euclidean_clusters(points: np.ndarray, radius: float) -> np.ndarray:
    """(M,) int cluster label of each of (M, 3) points (m): two points within ``radius`` (m) of each other
    share a label, and so, transitively, do chains of them; labels run 0 … K − 1 in order of each
    cluster's first point."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"euclidean_clusters: expected (M, 3) points, got {p.shape}")
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"euclidean_clusters: radius must be > 0 m, got {radius}")
    if len(p) == 0:
        return np.zeros(0, np.int64)
    pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")  # (P, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    _, labels = connected_components(graph, directed=False)
    _, first = np.unique(labels, return_index=True)
    rank = np.argsort(np.argsort(first))  # component k → its place by first point
    return rank[labels].astype(np.int64)
