"""voxel_downsample: hand-made voxels, invariants."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.downsample import voxel_downsample


def test_hand_made_voxels():
    # grid origin = min - v/2 = (-0.05, -0.05, -0.05) for v = 0.1; cells are [-0.05, 0.05), [0.05, 0.15), ...
    points = np.array([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.06, 0.0, 0.0], [0.3, 0.3, 0.3]])
    out = voxel_downsample(points, 0.1)
    np.testing.assert_allclose(out, [[0.02, 0.0, 0.0], [0.06, 0.0, 0.0], [0.3, 0.3, 0.3]])


def test_invariants():
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.2, 0.2, (5000, 3))
    out = voxel_downsample(points, 0.02)
    assert len(out) <= 20**3 and len(out) > 1000
    # every output voxel holds exactly one mean, so the means are at least "one cell" apart per key
    cells = np.floor((out - (points.min(0) - 0.01)) / 0.02).astype(int)
    assert len(np.unique(cells, axis=0)) == len(out)
    np.testing.assert_allclose(voxel_downsample(points, 10.0), points.mean(0, keepdims=True))
    sparse = np.arange(30, dtype=float).reshape(10, 3)  # far apart: unchanged, in voxel order
    np.testing.assert_allclose(voxel_downsample(sparse, 0.5), sparse)
    assert voxel_downsample(np.zeros((0, 3)), 0.01).shape == (0, 3)
    huge = np.array([[0.0, 0.0, 0.0], [1e9, 1e9, 1e9]])  # grid too large for one int64 index
    np.testing.assert_allclose(voxel_downsample(huge, 1e-6), huge)


def test_errors():
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        voxel_downsample(np.zeros((4, 2)), 0.01)
    with pytest.raises(InputError, match="voxel_size"):
        voxel_downsample(np.zeros((4, 3)), 0.0)
    with pytest.raises(InputError, match="NaN"):
        voxel_downsample(np.full((2, 3), np.nan), 0.01)
