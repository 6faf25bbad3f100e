"""radius_pairs against brute force."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from edgegrasp.geometry.neighbours import radius_pairs


def test_radius_pairs_matches_brute_force():
    rng = np.random.default_rng(0)
    points, queries = rng.uniform(0, 1, (300, 3)), rng.uniform(0, 1, (40, 3))
    radii = rng.uniform(0.05, 0.2, 40)
    for radius in (0.1, radii):
        qi, pi = radius_pairs(cKDTree(points), queries, radius)
        dist = np.linalg.norm(queries[:, None] - points[None], axis=-1)
        want = np.nonzero(dist <= np.broadcast_to(radius, (40,))[:, None])
        assert set(zip(qi.tolist(), pi.tolist())) == set(zip(*(w.tolist() for w in want)))
        assert np.all(np.diff(qi) >= 0)  # grouped by query


def test_radius_pairs_empty():
    qi, pi = radius_pairs(cKDTree(np.zeros((5, 3))), np.full((2, 3), 10.0), 0.1)
    assert qi.shape == (0,) and pi.shape == (0,)


def test_unordered_radius_pairs_are_the_same_pairs():
    """Per-query radii, duplicate points, zero distances and an empty query set: the same pair set."""
    from edgegrasp.geometry.neighbours import radius_pairs_unordered

    rng = np.random.default_rng(1)
    points = np.round(rng.uniform(0, 1, (400, 3)), 2)  # quantised: exact ties and repeats
    points[200:260] = points[:60]
    queries = np.concatenate([points[:30], rng.uniform(0, 1, (50, 3))])  # some queries on points
    radii = rng.uniform(0.0, 0.25, len(queries))
    tree = cKDTree(points)
    for radius in (0.15, radii, 0.0):
        qi, pi = radius_pairs_unordered(tree, queries, radius)
        ref = radius_pairs(tree, queries, radius)
        assert qi.dtype == np.intp and pi.dtype == np.intp
        assert sorted(zip(qi.tolist(), pi.tolist())) == sorted(zip(*(r.tolist() for r in ref)))
    qi, pi = radius_pairs_unordered(tree, np.zeros((0, 3)), 0.1)
    assert qi.shape == (0,) and pi.shape == (0,)
