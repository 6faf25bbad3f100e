"""Grasps centred between their fingers (grasp.centring): a box grasped 1.5 cm off its middle moved back
by hand, a ring grasped on a chord converging to its centre, the shift's cap, a neighbour's face between
the fingers that the table-top clusters ignore, nothing observed, the centred copy placed before its
original; the episode rule (``EpisodeConfig.centre_max_shift``) choosing the centred grasp that is free
and keeping the original where the centred one collides; old runs resuming."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.centring import CENTRE_TOLERANCE, across_view, centred_between_fingers, centred_first
from edgegrasp.grasp.contacts import ObservedContacts
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER
from edgegrasp.sim.episode import EpisodeConfig, candidates, choose_grasp
from helpers.clouds import ObservedCloud
from helpers.sim_settings import check_old_run_resumes

CAMERA_HEIGHT = 0.5
"""The test camera looks straight down from this height above the table, m."""
LOOKING_DOWN = np.diag([1.0, -1.0, -1.0, 1.0])
LOOKING_DOWN[2, 3] = CAMERA_HEIGHT
"""Camera → world: camera z (the view direction) is world −z, camera y is world −y."""
TOP = 0.04
"""Height of the objects' top faces above the table, m."""


def _top_face(x0: float, x1: float, y0: float, y1: float, step: float = 0.001) -> np.ndarray:
    """Camera-frame points of a horizontal face TOP above the table over camera x ∈ [x0, x1], y ∈ [y0, y1]."""
    x, y = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step))
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, CAMERA_HEIGHT - TOP)])


def _ring(outer: float = 0.04, inner: float = 0.02) -> np.ndarray:
    """Camera-frame points of a flat ring's top face (a torus seen from above), centred under the camera."""
    p = _top_face(-outer, outer, -outer, outer)
    r = np.hypot(p[:, 0], p[:, 1])
    return p[(r <= outer) & (r >= inner)]


def _down(x: float, width: float = 0.08, score: float = 0.9) -> GraspSet:
    """One grasp straight down (camera +z) with its centre at camera x on the top faces, closing along x."""
    approach, closing, height = [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]
    rotation = np.stack([approach, closing, height], axis=1)
    t = np.array([[x, 0.0, CAMERA_HEIGHT - TOP]])
    return GraspSet(np.array([score]), np.array([width]), np.array([0.02]), np.array([0.02]), rotation[None],
                    t, np.array([-1], np.int64))


def test_a_box_grasped_off_its_middle_is_moved_back_by_hand():
    contacts = ObservedContacts(_top_face(-0.02, 0.02, -0.02, 0.02))  # a 4 cm box's top
    # centre 1.5 cm right of the box's middle: the box spans y ∈ [−3.5, 0.5] cm between the fingers, whose
    # middle is −1.5 cm: one step moves the grasp 1.5 cm left (to the down-sampling voxel's accuracy)
    centring = centred_between_fingers(_down(0.015), contacts, max_shift=0.03)
    np.testing.assert_allclose(centring.shifts, [-0.015], atol=0.002)
    np.testing.assert_allclose(centring.grasps.translations[0], [0.0, 0.0, CAMERA_HEIGHT - TOP], atol=0.002)
    g = centring.grasps
    assert np.array_equal(g.rotations, _down(0.015).rotations) and g.widths[0] == 0.08 and g.depths[0] == 0.02
    capped = centred_between_fingers(_down(0.015), contacts, max_shift=0.005)
    np.testing.assert_allclose(capped.shifts, [-0.005], atol=1e-12)  # never more than max_shift
    centred = centred_between_fingers(_down(0.0), contacts, max_shift=0.03)
    assert centred.shifts[0] == 0.0 and not centred.moved[0]  # already centred: unmoved


def test_a_ring_grasped_on_a_chord_converges_to_its_centre():
    # 2 cm off along the closing axis, the −y finger over the tube: each step halves the offset (the
    # points between the fingers run from the finger to the far outer edge), 2 → 1 → 0.5 → … cm
    centring = centred_between_fingers(_down(0.02), ObservedContacts(_ring()), max_shift=0.03)
    assert abs(centring.grasps.translations[0, 0]) < 0.002 and centring.shifts[0] < -0.018


def test_a_neighbour_between_the_fingers_is_not_centred_on():
    # the 4 cm box and, 1 cm right of it, a 1 cm wide neighbour whose face lies between the fingers
    cloud = np.concatenate([_top_face(-0.02, 0.02, -0.02, 0.02), _top_face(0.03, 0.04, -0.02, 0.02)])
    grasp = _down(0.0, width=0.085)
    segmented = ObservedContacts(cloud, camera_pose=LOOKING_DOWN)  # table-top clusters: the box dominates
    assert centred_between_fingers(grasp, segmented, max_shift=0.03).shifts[0] == 0.0
    unsegmented = ObservedContacts(cloud)  # no camera pose: both faces count, their middle is +1 cm
    assert centred_between_fingers(grasp, unsegmented, max_shift=0.03).shifts[0] > 0.008


def test_only_grasps_across_the_view_are_centred_with_the_gate():
    # the box 30 cm right of the point under the camera, the grasp at x = 0.315: the ray is (0.315, 0, 0.46)
    # / 0.5575, and a closing axis along camera x lies asin(0.315 / 0.5575) = 34.4° from square to it
    contacts = ObservedContacts(_top_face(0.28, 0.32, -0.02, 0.02))
    grasp = _down(0.315)
    assert not across_view(grasp, 34.2)[0] and across_view(grasp, 34.6)[0]
    assert across_view(_down(0.0), 0.5)[0]  # under the camera: square to the ray
    assert centred_between_fingers(grasp, contacts, 0.03, across_view_within_deg=30.0).shifts[0] == 0.0
    moved = centred_between_fingers(grasp, contacts, 0.03, across_view_within_deg=40.0)
    np.testing.assert_allclose(moved.shifts, [-0.015], atol=0.002)  # as without the gate
    ungated = centred_between_fingers(grasp, contacts, 0.03)
    np.testing.assert_allclose(moved.shifts, ungated.shifts, atol=1e-12)
    with pytest.raises(InputError, match="centre_across_view_deg"):
        EpisodeConfig(centre_max_shift=0.02, centre_across_view_deg=0.0)


def test_nothing_observed_leaves_a_grasp_and_bad_shifts_are_named():
    contacts = ObservedContacts(_top_face(0.2, 0.24, -0.02, 0.02))  # far from the grasp
    assert centred_between_fingers(_down(0.0), contacts, max_shift=0.03).shifts.tolist() == [0.0]
    assert len(centred_between_fingers(GraspSet.empty(), contacts, max_shift=0.03).grasps) == 0
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(InputError, match="max_shift"):
            centred_between_fingers(_down(0.0), contacts, max_shift=bad)


def test_the_centred_copy_comes_just_before_its_original():
    contacts = ObservedContacts(_top_face(-0.02, 0.02, -0.02, 0.02))
    grasps = GraspSet.concatenate([_down(0.0, score=0.9), _down(0.015, score=0.8), _down(0.3, score=0.7)])
    out = centred_first(grasps, contacts, max_shift=0.03)
    # the first is centred already, the second gets its copy before it, the third sees nothing
    assert out.scores.tolist() == pytest.approx([0.9, 0.8, 0.8, 0.7])
    np.testing.assert_allclose(out.translations[:, 0], [0.0, 0.0, 0.015, 0.3], atol=0.002)
    assert abs(out.translations[1, 0] - 0.015) > CENTRE_TOLERANCE


def _table_and_box() -> np.ndarray:
    """Camera-frame points of the table (world z = 0, 5 mm grid, 16 cm around the point under the camera)
    and of a 4 cm box's top face under the camera."""
    xs = np.arange(-0.08, 0.0801, 0.005)
    x, y = np.meshgrid(xs, xs)
    table = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, CAMERA_HEIGHT)])
    return np.concatenate([table, _top_face(-0.02, 0.02, -0.02, 0.02)])


def test_the_episode_takes_the_centred_grasp_and_keeps_the_original_as_a_candidate():
    cloud = ObservedCloud(_table_and_box(), LOOKING_DOWN)
    # 2.5 cm off with a 6 cm opening: the −y finger (at −0.5 cm) stands on the box's top, so the grasp
    # collides as it is and is free once centred (fingers at ±3 cm, 1 cm clear of the box)
    grasp = _down(0.025, width=0.06)
    off = EpisodeConfig()
    assert not choose_grasp(grasp, cloud, off, gripper=GRASPNET_GRIPPER).collision_free
    on = EpisodeConfig(centre_max_shift=0.03)
    top = candidates(grasp, cloud, on, gripper=GRASPNET_GRIPPER)
    assert len(top) == 2 and top.translations[1, 0] == 0.025  # the centred copy, then the original
    choice = choose_grasp(grasp, cloud, on, gripper=GRASPNET_GRIPPER)
    assert choice.collision_free
    np.testing.assert_allclose(choice.grasp.translations[0, 0], 0.0, atol=0.002)
    # capped at 5 mm, the copy still collides and so does the original: the fallback is the first
    capped = choose_grasp(grasp, cloud, EpisodeConfig(centre_max_shift=0.005), gripper=GRASPNET_GRIPPER)
    assert not capped.collision_free
    with pytest.raises(InputError, match="centre_max_shift"):
        EpisodeConfig(centre_max_shift=0.0)


@pytest.mark.parametrize(("field", "value"), [("centre_max_shift", 0.02), ("centre_across_view_deg", 30.0)])
def test_a_run_recorded_before_the_setting_resumes_and_another_value_is_refused(tmp_path, field, value):
    check_old_run_resumes(tmp_path, (field,), **{field: value})
