"""The evaluator's model points: open3d-style voxel averaging, hand-computed."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.labels.eval_points import voxel_average


def test_voxel_average_by_hand():
    # grid starts half a voxel below the minimum: cells [-0.5, 0.5), [0.5, 1.5) ... in voxel units
    pts = np.array([[0.0, 0, 0], [0.4, 0, 0], [1.0, 0, 0], [1.2, 0, 0], [3.0, 0, 0]])
    out = voxel_average(pts, voxel_size=1.0)
    np.testing.assert_allclose(out, [[0.2, 0, 0], [1.1, 0, 0], [3.0, 0, 0]])


def test_voxel_average_keeps_one_point_per_voxel():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 0.1, (2000, 3))
    out = voxel_average(pts, 0.008)
    assert len(out) < len(pts)
    keys = np.floor((out - (pts.min(0) - 0.004)) / 0.008).astype(int)
    assert len(np.unique(keys, axis=0)) == len(out)  # centroids stay in their voxel


def test_voxel_average_rejects_bad_input():
    with pytest.raises(InputError):
        voxel_average(np.zeros((3, 2)))
    with pytest.raises(InputError):
        voxel_average(np.zeros((3, 3)), voxel_size=0)
