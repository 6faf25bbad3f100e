"""``GraspNetDataset.load_grasps`` on the hand-made dataset (tiny_graspnet.LABEL_ENTRIES), against values
worked out on paper."""

from __future__ import annotations

import numpy as np
import pytest
from tiny_graspnet import CAMERA_POSES, LABEL_WIDTH_M, SCENE

from edgegrasp.data.graspnet import GraspNetDataset

C = 299.0 / 300.0
"""View 0 of the 300-view Fibonacci lattice: z = (2·0 + 1)/300 − 1 = −299/300, x = sqrt(1 − z²), y = 0."""
S = np.sqrt(599.0) / 300.0


@pytest.fixture(scope="module")
def grasps0(tiny_dataset):
    return GraspNetDataset(tiny_dataset.root).load_grasps(SCENE, 0, fric_coef_thresh=0.4)


def test_kept_entries_and_order(grasps0):
    # kept: (3, p0, v0, a6, d2, μ0.2), (3, p1, v0, a0, d0, μ0.4 boundary), (7, p2, v150, a3, d1, μ0.1)
    assert len(grasps0) == 3
    np.testing.assert_array_equal(grasps0.object_ids, [3, 3, 7])
    np.testing.assert_allclose(grasps0.scores, [0.9, 0.7, 1.0], atol=1e-6)  # 1.1 − μ (μ stored float32)
    np.testing.assert_allclose(grasps0.depths, [0.03, 0.01, 0.02], atol=1e-7)
    np.testing.assert_allclose(grasps0.widths, LABEL_WIDTH_M, atol=1e-7)
    np.testing.assert_allclose(grasps0.heights, 0.02)


def test_worked_example_values(grasps0):
    """Entry (object 3, point 0, view 0, angle 6, depth 2, μ 0.2), by hand.

    view 0 = (S, 0, −C); approach a = −view = (−S, 0, C).
    y0 = normalize(−a_y, a_x, 0) = (0, −1, 0); z0 = a × y0 = (C, 0, S).
    angle 6 → θ = 6·π/12 = π/2: R = [a, y0, z0]·Rx(π/2) = [a, z0, −y0] (columns).
    R_obj columns: approach (−S, 0, C), closing (C, 0, S), height (0, 1, 0).
    Object → camera 0: Rz(90°) maps (x, y, z) → (−y, x, z), t = (0.1, −0.05, 0.6):
    approach (0, −S, C), closing (0, C, S), height (−1, 0, 0).
    Point (0.01, 0.02, 0.03) → Rz(90°)·p + t = (−0.02, 0.01, 0.03) + t = (0.08, −0.04, 0.63).
    depth index 2 → 0.03 m; width 0.05 m; score 1.1 − 0.2 = 0.9; height 0.02.
    """
    g = grasps0[0]
    expected_r = np.array([[0.0, 0.0, -1.0], [-S, C, 0.0], [C, S, 0.0]])  # columns approach, closing, height
    np.testing.assert_allclose(g.rotations[0], expected_r, atol=1e-6)
    np.testing.assert_allclose(g.translations[0], [0.08, -0.04, 0.63], atol=1e-7)
    np.testing.assert_allclose(g.scores, [0.9], atol=1e-6)
    np.testing.assert_allclose(g.depths, [0.03], atol=1e-7)
    np.testing.assert_allclose(g.widths, [0.05], atol=1e-7)


def test_threshold_and_collision(tiny_dataset):
    ds = GraspNetDataset(tiny_dataset.root)
    # μ ≤ 0.5 adds (3, p2, v299, μ0.5); the collided μ0.3 entry and μ = 0 never appear
    g = ds.load_grasps(SCENE, 0, fric_coef_thresh=0.5)
    assert len(g) == 4
    np.testing.assert_allclose(np.sort(1.1 - g.scores), [0.1, 0.2, 0.4, 0.5], atol=1e-6)
    g = ds.load_grasps(SCENE, 0, fric_coef_thresh=0.15)
    np.testing.assert_array_equal(g.object_ids, [7])
    assert len(ds.load_grasps(SCENE, 0, fric_coef_thresh=0.05)) == 0


def test_frames_differ_by_the_camera_pose(tiny_dataset, grasps0):
    """Grasps of frame 1 = grasps of frame 0 seen from camera 1: inv(camera_poses[1]) applied."""
    g1 = GraspNetDataset(tiny_dataset.root).load_grasps(SCENE, 1)
    expected = grasps0.transformed(np.linalg.inv(CAMERA_POSES[1]))
    np.testing.assert_allclose(g1.rotations, expected.rotations, atol=1e-6)  # meta poses are float32
    np.testing.assert_allclose(g1.translations, expected.translations, atol=1e-6)
    np.testing.assert_array_equal(g1.object_ids, expected.object_ids)


def test_xml_and_meta_poses_agree(tiny_dataset, grasps0):
    gx = GraspNetDataset(tiny_dataset.root).load_grasps(SCENE, 0, pose_source="xml")
    np.testing.assert_allclose(gx.rotations, grasps0.rotations, atol=1e-6)
    np.testing.assert_allclose(gx.translations, grasps0.translations, atol=1e-6)


def test_approach_is_minus_view(grasps0):
    """Rotations are orthonormal and right-handed (to the float32 precision of the meta poses); the
    example's approach is −view 0, posed."""
    r = grasps0.rotations
    identity = np.broadcast_to(np.eye(3), r.shape)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", r, r), identity, atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-6)
    np.testing.assert_allclose(grasps0.approaches[0], [0.0, -S, C], atol=1e-6)
