"""Per-frame AP: selection rules, precision@k by hand, and hand-placed grasps on the primitive scene."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.eval.ap import (
    APSummary,
    assign_to_objects,
    clip_widths,
    evaluate_frame,
    precision_at_k,
    select_top_grasps,
)
from edgegrasp.eval.protocol import FRICTION_COEFFICIENTS, EvalProtocol
from edgegrasp.eval.runner import EvalSettings, FrameGroundTruth
from edgegrasp.grasp.grasp_set import GraspSet
from helpers.eval_primitives import (
    BOX,
    CENTRES,
    CYLINDER,
    cylinder_offset_grasp,
    empty_grasp,
    good_box_grasp,
    grasp_row,
    table_collision_grasp,
    to_camera,
)

MU = FRICTION_COEFFICIENTS


def test_precision_at_k_counts_missing_grasps_as_failures():
    friction = np.array([0.2, -1.0, 0.8, 0.4])
    p = precision_at_k(friction, MU, top_k=6)
    hits_02 = np.array([1, 1, 1, 1, 1, 1])
    hits_04 = np.array([1, 1, 1, 2, 2, 2])
    hits_08 = np.array([1, 1, 2, 3, 3, 3])
    k = np.arange(1, 7)
    np.testing.assert_allclose(p[:, 0], hits_02 / k)
    np.testing.assert_allclose(p[:, 1], hits_04 / k)
    np.testing.assert_allclose(p[:, 2], hits_04 / k)
    for col in (3, 4, 5):
        np.testing.assert_allclose(p[:, col], hits_08 / k)
    assert precision_at_k(np.zeros(0), MU, 50).shape == (50, 6)
    assert not precision_at_k(np.zeros(0), MU, 50).any()


def test_precision_at_k_uses_only_the_first_top_k():
    p = precision_at_k(np.array([-1.0] * 3 + [0.2] * 5), MU, top_k=3)
    assert not p.any()


def test_select_top_grasps_per_object_and_min_score_rule():
    # object 0: 12 grasps scored 1.00 .. 0.89; object 1: 3 grasps 0.5, 0.95, 0.3; one unassigned grasp
    scores = np.r_[1.0 - 0.01 * np.arange(12), 0.5, 0.95, 0.3, 2.0]
    owner = np.r_[np.zeros(12, int), 1, 1, 1, -1]
    chosen = select_top_grasps(scores, owner, num_objects=2, per_object=10, top_k=50)
    np.testing.assert_array_equal(chosen, np.r_[np.arange(10), 13, 12, 14])  # grouped by object, by score
    # top_k = 4: the 4th best pooled score is 0.97 -> keep 1.00, 0.99, 0.98, 0.97
    chosen = select_top_grasps(scores, owner, num_objects=2, per_object=10, top_k=4)
    np.testing.assert_array_equal(np.sort(scores[chosen])[::-1], [1.0, 0.99, 0.98, 0.97])
    # ties at the cut all stay (graspnetAPI keeps score >= min_score)
    tied = np.array([0.9, 0.8, 0.8, 0.8, 0.1])
    chosen = select_top_grasps(tied, np.zeros(5, int), num_objects=1, per_object=10, top_k=2)
    np.testing.assert_array_equal(chosen, [0, 1, 2, 3])
    assert len(select_top_grasps(np.zeros(0), np.zeros(0, int), 3, 10, 50)) == 0


def test_assign_to_objects_nearest_model_point_without_threshold():
    posed = [np.array([[0.0, 0, 0], [0.1, 0, 0]]), np.array([[1.0, 0, 0]])]
    centres = np.array([[0.06, 0, 0], [0.9, 5.0, 0], [0.5, 0, 0], [0.6, 0, 0]])
    np.testing.assert_array_equal(assign_to_objects(centres, posed), [0, 1, 0, 1])
    assert (assign_to_objects(centres, []) == -1).all()


def test_clip_widths():
    g = GraspSet.from_array(np.r_[[1.0, 0.15, 0.02, 0.02], np.eye(3).ravel(), [0, 0, 0.5], [-1]][None])
    assert clip_widths(g, 0.1).widths[0] == 0.1
    assert clip_widths(g, 0.2) is g


def test_ap_summary_columns():
    acc = np.zeros((2, 50, 6))
    acc[0, :, 1] = 1.0  # μ = 0.4 column of frame 0
    acc[1, :, 3] = 0.5  # μ = 0.8 column of frame 1
    s = APSummary.from_precision(acc)
    assert s.ap04 == pytest.approx(50.0) and s.ap08 == pytest.approx(25.0)
    assert s.ap == pytest.approx(100 * acc.mean()) and s.num_frames == 2
    assert APSummary.from_precision(np.zeros((0, 50, 6))).ap == 0.0


# ---------------------------------------------------------------------------- on the primitive scene
def frame_scene(dataset, ann, normals="face"):
    return FrameGroundTruth(dataset, EvalSettings(normal_method=normals)).scene(0, ann)


def rotate_about_vertical(row: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """Spin a table-frame grasp row about the vertical axis through ``pivot`` (keeps NMS apart)."""
    c, s = np.cos(angle), np.sin(angle)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    out = row.copy()
    out[4:13] = (rz @ row[4:13].reshape(3, 3)).ravel()
    out[13:16] = rz @ (row[13:16] - pivot) + pivot
    return out


def hand_grasps() -> tuple[np.ndarray, list[float]]:
    """Six grasps (table frame) with their expected μ, in descending score order."""
    pivot = CENTRES[CYLINDER]
    rows = [
        good_box_grasp(1.0),  # μ 0.2
        table_collision_grasp(0.9),  # collides with the table
        empty_grasp(0.8),  # nothing between the fingers
        rotate_about_vertical(cylinder_offset_grasp(0.0, 0.7), pivot, 0.0),  # μ 0.2
        rotate_about_vertical(
            cylinder_offset_grasp(0.018, 0.6), pivot, np.deg2rad(40)
        ),  # tan(asin(.6)) = .75
        rotate_about_vertical(cylinder_offset_grasp(0.026, 0.5), pivot, np.deg2rad(80)),  # 1.73: no closure
    ]
    return np.stack(rows), [0.2, -1.0, -1.0, 0.2, 0.8, -1.0]


@pytest.mark.parametrize("ann", [0, 1])
def test_hand_placed_grasps_give_hand_computed_precision(primitive_scene, primitive_dataset, ann):
    rows, expected_mu = hand_grasps()
    grasps = GraspSet.from_array(to_camera(rows, primitive_scene.table_to_camera(ann)))
    result = evaluate_frame(grasps, frame_scene(primitive_dataset, ann))
    assert result.num_after_nms == 6 and len(result.grasps) == 6
    np.testing.assert_allclose(result.grasps.scores, rows[:, 0])
    np.testing.assert_array_equal(result.friction, expected_mu)
    np.testing.assert_array_equal(result.collision, [False, True, False, False, False, False])
    np.testing.assert_array_equal(result.empty, [False, False, True, False, False, False])
    np.testing.assert_array_equal(result.grasps.object_ids, [BOX, BOX, BOX, CYLINDER, CYLINDER, CYLINDER])
    k = np.arange(1, 51)
    low = np.r_[1, 1, 1, np.full(47, 2)] / k  # μ ≤ 0.6: successes at ranks 1 and 4
    high = np.r_[1, 1, 1, 2, np.full(46, 3)] / k  # μ ≥ 0.8: ... and rank 5
    expected = np.stack([low, low, low, high, high, high], axis=1)
    np.testing.assert_allclose(result.precision, expected)
    assert result.ap == pytest.approx(100 * expected.mean())


def test_nms_then_top_k_per_object(primitive_scene, primitive_dataset):
    """15 copies of a box grasp 1 mm apart collapse to one; 12 spread grasps on the box keep 10."""
    base = good_box_grasp()
    dupes = np.repeat(base[None], 15, 0)
    dupes[:, 13] += 0.001 * np.arange(15)
    dupes[:, 0] = 1.0 - 0.001 * np.arange(15)
    spread = np.stack(
        [
            rotate_about_vertical(good_box_grasp(0.5 - 0.01 * i), CENTRES[BOX], np.deg2rad(32) * i)
            for i in range(12)
        ]
    )
    grasps = GraspSet.from_array(to_camera(np.vstack([dupes, spread]), primitive_scene.table_to_camera(0)))
    result = evaluate_frame(grasps, frame_scene(primitive_dataset, 0))
    assert result.num_input == 27
    assert len(result.grasps) == EvalProtocol().top_k_per_object  # one object: at most 10 evaluated
    assert result.grasps.scores[0] == 1.0  # the best duplicate survived NMS


def test_empty_dump_scores_zero(primitive_dataset):
    result = evaluate_frame(GraspSet.empty(), frame_scene(primitive_dataset, 0))
    assert result.precision.shape == (50, 6) and not result.precision.any() and len(result.grasps) == 0


def test_grasp_row_helper_builds_a_rotation():
    row = grasp_row(np.zeros(3), [0, 0, -1.0], [1.0, 0.2, 0], 0.05, 0.02)
    r = row[4:13].reshape(3, 3)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0)
