"""The occluded shell by hand: layers along the camera rays, thinning, nothing to add, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.occlusion import occluded_shell


def test_layers_along_the_rays_by_hand():
    points = np.array([[0.0, 0.0, 0.5], [0.3, 0.0, 0.4]])  # the second at 0.5 m along (0.6, 0, 0.8)
    shell = occluded_shell(points, depth=0.01, step=0.005)
    expected = [[0.0, 0.0, 0.505], [0.0, 0.0, 0.51], [0.303, 0.0, 0.404], [0.306, 0.0, 0.408]]
    np.testing.assert_allclose(sorted(shell.tolist()), sorted(expected), atol=1e-12)
    # every shell point lies behind its source on the same ray: farther, same direction
    assert (np.linalg.norm(shell, axis=1) > 0.5 - 1e-12).all()


def test_thinning_and_nothing_to_add():
    # 2 mm of points: one 5 mm voxel (the grid starts half a voxel below the minimum, as Open3D places it)
    dense = np.column_stack([np.linspace(0, 0.002, 50), np.zeros(50), np.full(50, 0.5)])
    assert len(occluded_shell(dense, depth=0.005, step=0.005)) == 1
    assert occluded_shell(dense, depth=0.004, step=0.005).shape == (0, 3)  # shallower than one layer
    assert occluded_shell(np.zeros((0, 3)), depth=0.02).shape == (0, 3)


def test_bad_input_is_named():
    with pytest.raises(InputError, match="points"):
        occluded_shell(np.zeros((3, 2)), 0.01)
    with pytest.raises(InputError, match="depth"):
        occluded_shell(np.zeros((3, 3)) + 0.5, -0.01)
