"""``grasp.table_lift``: the lowest point of the collision detector's boxes above a plane, by hand and
against the boxes' corners; a lift that ends exactly ``margin`` above a tilted plane; what is left alone."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.grasp.table_lift import LIFT_MIN_DEPTH, clearing_depths, lift_clear_of_plane, lowest_box_height

G = GRASPNET_GRIPPER
UP = np.array([0.0, 0.0, 1.0])
"""The plane z = 0 of these tests' frame, its normal up (``offset`` 0)."""


def _grasps(rotations: np.ndarray, translations: np.ndarray, depths, widths) -> GraspSet:
    n = len(rotations)
    return GraspSet(np.linspace(1, 0.5, n), np.asarray(widths, float) * np.ones(n), np.full(n, G.height),
                    np.asarray(depths, float) * np.ones(n), rotations, translations, np.full(n, -1, np.int64))


def _box_corners(g: GraspSet) -> np.ndarray:
    """(N, 16, 3): the corners of the fingers' and the palm's joint box, x ∈ [d − L − F, d],
    |y| ≤ w/2 + F, |z| ≤ h/2, in the grasps' frame."""
    out = []
    for r, t, d, w, h in zip(g.rotations, g.translations, g.depths, g.widths, g.heights):
        half = w / 2 + G.finger_width
        xs, ys, zs = (d - G.finger_length - G.finger_width, d), (-half, half), (-h / 2, h / 2)
        local = np.array([[x, y, z] for x in xs for y in ys for z in zs])
        out.append(local @ r.T + t)
    return np.array(out)


def test_a_straight_down_grasp_by_hand():
    # approach −z (straight down), closing x, height y: the tips, 2 cm below a centre 1 cm up, are lowest
    approach, closing = np.array([0, 0, -1.0]), np.array([1.0, 0, 0])
    r = np.stack([approach, closing, np.cross(approach, closing)], axis=1)[None]
    g = _grasps(r, np.array([[0.0, 0.0, 0.01]]), 0.02, 0.05)
    np.testing.assert_allclose(lowest_box_height(g, UP, 0.0, G), [-0.01], atol=1e-12)
    lifted = lift_clear_of_plane(g, UP, 0.0, G, margin=0.006)
    np.testing.assert_allclose(lifted.depths, [0.004], atol=1e-12)  # 1 cm − 6 mm


def test_lowest_point_matches_the_boxes_corners_for_random_poses():
    rng = np.random.default_rng(3)
    n = 200
    r = Rotation.random(n, random_state=4).as_matrix()
    g = _grasps(r, rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(0.0, 0.04, n), rng.uniform(0.0, 0.1, n))
    np.testing.assert_allclose(lowest_box_height(g, UP, 0.0, G), _box_corners(g)[:, :, 2].min(axis=1),
                               atol=1e-12)


def test_a_lift_ends_exactly_margin_above_a_tilted_plane():
    # a plane tilted 25° about x, 3 cm below the origin; grasps approaching within 56° of straight at it,
    # centres 1–4 cm above it: every lifted one ends with its lowest corner 5 mm above it
    tilt = Rotation.from_euler("x", 25, degrees=True).as_matrix()
    normal, offset = tilt @ UP, 0.03
    rng = np.random.default_rng(5)
    n = 300
    approach = -normal + rng.uniform(-0.5, 0.5, (n, 3))
    approach /= np.linalg.norm(approach, axis=1, keepdims=True)
    helper = np.cross(approach, rng.normal(size=(n, 3)))
    closing = helper / np.linalg.norm(helper, axis=1, keepdims=True)
    r = np.stack([approach, closing, np.cross(approach, closing)], axis=2)
    centres = rng.uniform(-0.05, 0.05, (n, 3))
    centres += (rng.uniform(0.01, 0.04, n) - (centres @ normal + offset))[:, None] * normal  # 1–4 cm up
    g = _grasps(r, centres, 0.03, 0.04)
    lifted = lift_clear_of_plane(g, normal, offset, G, margin=0.005)
    moved = lifted.depths != g.depths
    assert 0.2 * n < moved.sum() < n  # most were too low; some needed a depth below the least
    np.testing.assert_allclose(lowest_box_height(lifted[moved], normal, offset, G), 0.005, atol=1e-12)
    assert (lifted.depths[moved] >= LIFT_MIN_DEPTH).all() and (lifted.depths[moved] < 0.03).all()
    left = ~moved  # left alone: already clear, or no depth ≥ the least clears it
    low = lowest_box_height(g[left], normal, offset, G) < 0.005
    needed = clearing_depths(g.depths[left], lowest_box_height(g[left], normal, offset, G),
                             -(g.rotations[left][:, :, 0] @ normal), 0.005)
    assert (needed[low] < LIFT_MIN_DEPTH).all()
    np.testing.assert_array_equal(lifted.translations, g.translations)
    np.testing.assert_array_equal(lifted.rotations, g.rotations)


def test_clearing_depths_by_hand_and_the_unliftable():
    # 1 cm short at rise 0.5 per m: 2 cm shallower; already clear: unchanged; rising 0 or less: −inf
    got = clearing_depths(np.array([0.03, 0.03, 0.03, 0.03]), np.array([-0.005, 0.01, -0.005, -0.005]),
                          np.array([0.5, 0.5, 0.0, -0.3]), 0.005)
    np.testing.assert_allclose(got[:2], [0.01, 0.03], atol=1e-12)
    assert got[2] == -np.inf and got[3] == -np.inf


def test_a_bad_margin_is_named():
    g = _grasps(np.eye(3)[None], np.zeros((1, 3)), 0.02, 0.05)
    for bad in (-0.001, float("nan")):
        with pytest.raises(InputError, match="margin"):
            lift_clear_of_plane(g, UP, 0.0, G, margin=bad)
    assert len(lift_clear_of_plane(GraspSet.empty(), UP, 0.0, G, margin=0.005)) == 0
