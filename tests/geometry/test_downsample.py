"""voxel_downsample: hand-made voxels, invariants, bit-equality with the textbook formula."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.downsample import column_max, column_min, voxel_downsample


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


def _textbook_voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """The formula as written before the speed-ups: axis-0 reductions, np.unique, float64 sums."""
    p = np.asarray(points, dtype=np.float64)
    cells = np.floor((p - (p.min(axis=0) - 0.5 * voxel_size)) / voxel_size).astype(np.int64)
    _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.stack([np.bincount(inverse, weights=p[:, i], minlength=len(counts)) for i in range(3)], axis=1)
    return sums / counts[:, None]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_equals_textbook_formula_bit_for_bit(dtype):
    rng = np.random.default_rng(3)
    # a camera-like cloud: a table plane with boxes on it, 0.4–1.0 m away, float32 as a frame's points
    table = np.c_[rng.uniform(-0.4, 0.4, (60_000, 2)), rng.normal(0.9, 0.002, 60_000)]
    boxes = rng.uniform([-0.1, -0.1, 0.7], [0.1, 0.1, 0.85], (20_000, 3))
    points = np.concatenate([table, boxes]).astype(dtype)
    for voxel in (0.01, 0.005, 0.0137):
        expected = _textbook_voxel_downsample(points, voxel)
        np.testing.assert_array_equal(voxel_downsample(points, voxel), expected)
    before = points.copy()
    voxel_downsample(points, 0.01)
    np.testing.assert_array_equal(points, before)  # the in-place steps work on a copy


def test_column_extremes_equal_axis0_reductions():
    rng = np.random.default_rng(4)
    cases = (rng.normal(size=(1001, 3)), rng.integers(-5, 5, (7, 4)),
             rng.normal(size=(1, 3)).astype(np.float32))
    for values in cases:
        np.testing.assert_array_equal(column_min(values), values.min(axis=0))
        np.testing.assert_array_equal(column_max(values), values.max(axis=0))
        assert column_min(values).dtype == values.dtype
