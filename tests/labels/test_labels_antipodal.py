"""Grasp labels of analytic objects against closed-form widths and μ levels.

Each object is posed so that one grid view (``grasp_views()[VIEW]``) is exactly its surface normal
at the label point and the grid's angle-0 closing axis is a chosen object axis; the expected values
then follow from plane geometry.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.labels.antipodal import (
    NO_GRASP_SCORE,
    AntipodalConfig,
    farthest_point_indices,
    label_object,
    sample_label_points,
)
from edgegrasp.labels.eval_points import voxel_average
from edgegrasp.synth.objects import dense_mesh

VIEW = 299  # the grid view nearest to +z
MARGIN = AntipodalConfig().width_margin
DEPTHS = AntipodalConfig().grid.depths


def grasp_frame() -> np.ndarray:
    """(3, 3) world axes of the angle-0 grasp at VIEW: columns approach, closing, height."""
    return views_to_rotation(-grasp_views()[VIEW], 0.0)


def pose_object(mesh: trimesh.Trimesh, normal_axis: np.ndarray, closing_axis: np.ndarray, point: np.ndarray):
    """Rotate/translate ``mesh`` so that its local ``normal_axis`` is the VIEW direction, its local
    ``closing_axis`` is the angle-0 closing axis, and its local ``point`` lands at the origin."""
    frame = grasp_frame()
    local = np.stack([-normal_axis, closing_axis, np.cross(-normal_axis, closing_axis)], axis=1)
    rot = frame @ local.T
    posed = mesh.copy()
    posed.apply_translation(-point)
    posed.apply_transform(np.block([[rot, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]))
    return posed


def label_at_origin(mesh: trimesh.Trimesh):
    dense = dense_mesh(mesh)
    normal = grasp_views()[VIEW][None]
    return label_object(mesh, voxel_average(dense.vertices), points=(np.zeros((1, 3)), normal))


@pytest.fixture(scope="module")
def box_labels():
    # 4 x 6 x 8 cm box, label point at the centre of the 4 x 6 top face, closing axis 0 along the 4 cm side
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    posed = pose_object(box, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.04]))
    return label_at_origin(posed)


def expected_box_mu(theta: float) -> float:
    """Closing at ``theta`` from the 4 cm axis hits the ±x faces (angle θ) while tan θ < 1.5, else the
    ±y faces (angle 90° − θ); μ = tan of that angle rounded up to 0.1 (at least 0.1)."""
    theta = min(theta, np.pi - theta)  # the closing line is undirected
    angle = theta if np.tan(theta) < 1.5 else np.pi / 2 - theta
    return max(np.ceil(np.tan(angle) * 10 - 1e-4) / 10, 0.1)


def test_box_mu_levels_follow_the_closing_angle(box_labels):
    scores = box_labels.scores[0, VIEW, :, 0].astype(np.float64)
    for a in range(12):
        theta = a * np.pi / 12
        want = expected_box_mu(theta)
        if want > 1.0 + 1e-6:
            assert scores[a] == NO_GRASP_SCORE
        else:
            assert scores[a] == pytest.approx(want, abs=1e-3), f"angle {a}"
    # the hand-checked levels of the study: 0 / 15 / 30 / 45 degrees -> 0.1 / 0.3 / 0.6 / 1.0
    np.testing.assert_allclose(scores[[0, 1, 2, 3]], [0.1, 0.3, 0.6, 1.0], atol=1e-3)


def test_box_widths_are_the_side_lengths_plus_margin(box_labels):
    widths = box_labels.offsets[0, VIEW, :, :, 2].astype(np.float64)
    np.testing.assert_allclose(widths[0], 0.04 + MARGIN, atol=2e-4)  # across the 4 cm side, every depth
    np.testing.assert_allclose(widths[6], 0.06 + MARGIN, atol=2e-4)  # across the 6 cm side
    assert not box_labels.collision[0, VIEW, 0].any()
    np.testing.assert_allclose(box_labels.offsets[0, VIEW, 3, :, 1], DEPTHS, atol=1e-4)
    np.testing.assert_allclose(box_labels.offsets[0, VIEW, :, 0, 0], np.arange(12) * np.pi / 12, atol=2e-3)


def test_views_from_inside_are_collisions(box_labels):
    inside = grasp_views() @ grasp_views()[VIEW] <= 0
    assert box_labels.collision[0, inside].all()
    assert (box_labels.scores[0, inside] == NO_GRASP_SCORE).all()


def test_too_wide_object_collides():
    # 12 cm cube: no opening of the 10 cm gripper fits across it
    cube = trimesh.creation.box((0.12, 0.12, 0.12))
    posed = pose_object(
        cube, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.06])
    )
    labels = label_at_origin(posed)
    assert labels.collision[0, VIEW].all()
    assert (labels.scores[0, VIEW] == NO_GRASP_SCORE).all()


FACET_MU_TOL = 0.02
"""Tessellated spheres/cylinders tilt contact normals by up to ~1°, i.e. ~0.02 in μ at these angles."""


def mu_bins(mu: float) -> set[float]:
    """The 0.1 label bins of μ ± FACET_MU_TOL."""
    return {round(max(np.ceil(m * 10 - 1e-4) / 10, 0.1), 1) for m in (mu - FACET_MU_TOL, mu + FACET_MU_TOL)}


def assert_mu(scores: np.ndarray, mu: np.ndarray) -> None:
    for got, want in zip(scores.astype(float), mu):
        assert round(got, 1) in mu_bins(want), (got, want)


def circle_expectations(r: float):
    """Closing line at distance |r − d| from the centre of a circle of radius r (label point on it).

    Returns the exact μ (tan of the contact angle) and widths per depth.
    """
    mu, widths = [], []
    for d in DEPTHS:
        off = abs(r - d)
        half_chord = np.sqrt(r**2 - off**2)
        mu.append(off / half_chord)
        # widest cross-section within the finger slab x <= d: the chord at x = d, or the diameter past it
        widths.append(2 * (r if d >= r else half_chord) + MARGIN)
    return np.array(mu), np.array(widths)


def test_sphere_closed_form_width_and_mu():
    r = 0.03
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    posed = pose_object(sphere, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, r]))
    labels = label_at_origin(posed)
    mu, widths = circle_expectations(r)
    np.testing.assert_allclose(mu, [0.894, 0.354, 0.0, 0.354], atol=1e-3)  # labels 0.9 / 0.4 / 0.1 / 0.4
    for a in (0, 5, 11):  # any closing direction: the sphere is symmetric
        assert_mu(labels.scores[0, VIEW, a], mu)
        np.testing.assert_allclose(labels.offsets[0, VIEW, a, :, 2].astype(float), widths, atol=5e-4)


def test_cylinder_across_and_along_the_axis():
    r, h = 0.03, 0.12
    cyl = trimesh.creation.cylinder(radius=r, height=h, sections=128)
    # label point on the side wall (normal +x); angle-0 closing axis = the cylinder axis (z)
    posed = pose_object(cyl, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([r, 0.0, 0.0]))
    labels = label_at_origin(posed)
    mu, widths = circle_expectations(r)
    assert_mu(labels.scores[0, VIEW, 6], mu)  # across the axis
    np.testing.assert_allclose(labels.offsets[0, VIEW, 6, :, 2].astype(float), widths, atol=5e-4)
    assert labels.collision[0, VIEW, 0].all()  # along the 12 cm axis: wider than the gripper


def test_grasp_needs_evaluator_points_between_the_fingers():
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    posed = pose_object(box, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.04]))
    far_points = np.full((50, 3), 1.0)  # no model point near the grasp: graspnetAPI calls it empty
    labels = label_object(posed, far_points, points=(np.zeros((1, 3)), grasp_views()[VIEW][None]))
    assert labels.collision[0, VIEW].all()


def test_label_points_are_spaced_surface_points_with_outward_normals():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    pts, normals = sample_label_points(sphere, spacing=0.005, max_points=None, seed=0)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 0.04, atol=5e-4)
    assert (np.einsum("ij,ij->i", pts, normals) > 0).all()
    # one point per 5 mm voxel: about area / 25 mm^2 points, each 5 mm cell holds at most one
    keys = np.floor(pts / 0.005).astype(int)
    assert len(np.unique(keys, axis=0)) == len(pts)
    capped, _ = sample_label_points(sphere, spacing=0.005, max_points=50, seed=0)
    assert len(capped) == 50


def test_farthest_point_sampling_spreads_points():
    pts = np.concatenate([np.zeros((100, 3)), np.eye(3)])
    idx = farthest_point_indices(pts, 4, seed=0)
    assert set(idx.tolist()) >= {100, 101, 102}


def test_gripper_is_the_evaluators():
    g = GRASPNET_GRIPPER
    assert (g.height, g.finger_width, g.base_depth, g.max_width) == (0.02, 0.01, 0.02, 0.10)


def test_empty_slab_widths_are_finite():
    # a label point 10 cm away from a 2 cm cube: no object between the fingers for any grasp there; the
    # stored width used to be -inf (2 · max of nothing), which turned masked training losses into NaN
    cube = trimesh.creation.box((0.02, 0.02, 0.02))
    dense = dense_mesh(cube)
    far = (np.array([[0.1, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    labels = label_object(cube, voxel_average(dense.vertices), points=far)
    assert np.isfinite(labels.offsets).all()
    assert labels.collision.all() and (labels.scores < 0).all()
