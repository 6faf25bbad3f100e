"""Model points (voxel sampling as Open3D does) and the evaluator's table grid."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.eval.model_points import TableGrid, table_points, transform_points, voxel_sample_points


def test_voxel_sample_hand_computed():
    # the grid starts half a voxel below the minimum: x = 0 -> cell 0 covers [-0.004, 0.004)
    pts = np.array([[0.0, 0, 0], [0.0039, 0, 0], [0.0041, 0, 0], [0.0119, 0, 0], [0.0, 0.01, 0]])
    out = voxel_sample_points(pts, 0.008)
    expected = np.array([[0.00195, 0, 0], [0.008, 0, 0], [0.0, 0.01, 0]])
    key = lambda a: a[np.lexsort(a.T[::-1])]  # noqa: E731
    np.testing.assert_allclose(key(out), key(expected), atol=1e-12)


def test_voxel_sample_keeps_one_point_per_voxel_and_mean():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.05, 0.05, (2000, 3))
    out = voxel_sample_points(pts, 0.008)
    cells = np.floor((out - (pts.min(0) - 0.004)) / 0.008).astype(int)
    assert len(np.unique(cells, axis=0)) == len(out)  # each mean stays in its own voxel
    np.testing.assert_allclose(out.mean(0), pts.mean(0), atol=0.01)
    assert voxel_sample_points(np.zeros((0, 3))).shape == (0, 3)
    with pytest.raises(InputError):
        voxel_sample_points(np.zeros((4, 2)))


def test_table_points_match_graspnet_grid():
    t = table_points()
    assert t.shape == (125 * 125 * 6, 3)  # int(1/0.008) x int(1/0.008) x int(0.05/0.008)
    np.testing.assert_allclose(t.min(0), [-0.5, -0.5, -0.05])
    np.testing.assert_allclose(t.max(0), [0.5, 0.5, 0.0], atol=1e-12)
    assert np.isclose(np.diff(np.unique(t[:, 0]))[0], 1.0 / 124)  # linspace over [0, 1], 125 samples


def test_table_grid_crop_equals_brute_force():
    rng = np.random.default_rng(1)
    angle = 0.7
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    pose[:3, :3] = pose[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.1, -0.05, 0.6]
    grid = TableGrid.graspnet(pose)
    everything = grid.points()
    seen = 0
    np.testing.assert_allclose(everything, transform_points(table_points(), pose))
    for _ in range(5):
        centre = rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.6]
        half = rng.uniform(0.02, 0.15, 3)
        lo, hi = centre - half, centre + half
        brute = everything[np.all((everything > lo) & (everything < hi), axis=1)]
        fast = grid.points_in_box(lo, hi)
        key = lambda a: a[np.lexsort(np.round(a, 9).T)]  # noqa: E731
        assert len(fast) == len(brute)
        seen += len(fast)
        np.testing.assert_allclose(key(fast), key(brute))
    assert seen > 0  # the boxes do cut the table
    assert len(grid.points_in_box(np.array([5.0, 5, 5]), np.array([6.0, 6, 6]))) == 0
