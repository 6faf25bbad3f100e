"""Euclidean clusters by hand: chains link, gaps split, labels by first appearance, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.clusters import euclidean_clusters


def test_chains_link_and_gaps_split():
    # x: 0, 5, 10 mm (a chain at a 6 mm radius), then 100 and 105 mm; the last point alone at 300 mm
    x = [0.1, 0.0, 0.005, 0.105, 0.01, 0.3]
    points = np.column_stack([x, np.zeros(6), np.zeros(6)])
    assert euclidean_clusters(points, 0.006).tolist() == [0, 1, 1, 0, 1, 2]  # by first appearance
    assert euclidean_clusters(points, 0.004).tolist() == [0, 1, 2, 3, 4, 5]  # 5 mm apart: no link
    assert euclidean_clusters(points, 1.0).tolist() == [0] * 6


def test_empty_and_bad_input():
    assert euclidean_clusters(np.zeros((0, 3)), 0.01).shape == (0,)
    with pytest.raises(InputError, match="points"):
        euclidean_clusters(np.zeros((4, 2)), 0.01)
    with pytest.raises(InputError, match="radius"):
        euclidean_clusters(np.zeros((4, 3)), 0.0)
