"""Grasps for one object (``RGBDFrame.target``): on the target only, checked for collisions against the whole
workspace, neighbours included; a target with nothing to grasp gets a named error.

Frame: the demo sample's cluttered frame, its largest object as the target (its label pixels).
"""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.grasp.collision import ModelFreeCollisionDetector
from edgegrasp.predict.config import EmptyWorkspaceError


def largest_object(frame) -> np.ndarray:
    ids, counts = np.unique(frame.label[(frame.label > 0) & frame.valid_mask()], return_counts=True)
    return frame.label == ids[np.argmax(counts)]


def with_target(frame, target):
    from dataclasses import replace

    return replace(frame, target=target)


@pytest.mark.parametrize("seeds_on_target", [True, False])
def test_grasps_lie_on_the_target_and_clear_its_neighbours(predictor, model_under_test, demo_frame,
                                                           seeds_on_target):
    on_target = with_target(demo_frame, largest_object(demo_frame))
    grasps = predictor.with_config(top_k=None, seeds_on_target=seeds_on_target).predict_frame(on_target)
    assert len(grasps) > 0
    assert on_target.on_target(grasps.translations).all()
    assert (np.diff(grasps.scores) <= 1e-7).all()  # best first
    if model_under_test.trained:  # the collision filter (off for an untrained model) saw the neighbours
        cfg = predictor.config
        detector = ModelFreeCollisionDetector(demo_frame.point_cloud(), cfg.collision_voxel_size, cfg.gripper)
        result = detector.detect(grasps, cfg.collision_approach_dist, cfg.collision_thresh)
        assert not result.collision.any()


def test_without_target_seeds_the_target_s_grasps_are_the_whole_frame_s(predictor, demo_frame):
    target = largest_object(demo_frame)
    predictor = predictor.with_config(top_k=None, seeds_on_target=False, target_nms_translation_thresh=None,
                                      target_nms_rotation_thresh=None)
    everything = predictor.predict_frame(demo_frame)
    on_target = with_target(demo_frame, target)
    grasps = predictor.predict_frame(on_target)
    assert len(grasps) > 0
    assert on_target.on_target(grasps.translations).all()
    # the whole frame's grasps on the target are the target's (the network saw the same cloud); NMS among
    # fewer grasps may keep a few more
    expected = everything[on_target.on_target(everything.translations)]
    found = np.isclose(expected.scores[:, None], grasps.scores[None], rtol=1e-5, atol=1e-6).any(axis=1)
    assert len(expected) > 0 and found.mean() >= 0.9 and len(grasps) >= len(expected)
    assert len(everything) > len(grasps)  # others were found, and are not returned


def test_target_seeds_put_every_seed_on_the_target(predictor, demo_frame):
    """All the network's seeds on the target: several times the grasps that seeds over the whole
    workspace leave on it (before NMS and the filter, which would thin both)."""
    on_target = with_target(demo_frame, largest_object(demo_frame))
    raw = dict(top_k=None, nms=False, collision_thresh=None)
    focused = predictor.with_config(**raw).predict_frame(on_target)
    spread = predictor.with_config(**raw, seeds_on_target=False).predict_frame(on_target)
    share = on_target.target_mask().sum() / on_target.valid_mask().sum()
    assert share < 0.5 and on_target.on_target(focused.translations).all()
    assert len(focused) >= 1.5 * len(spread) > 0, (len(focused), len(spread), share)


def test_top_k_counts_the_target_s_grasps(predictor, demo_frame):
    on_target = with_target(demo_frame, largest_object(demo_frame))
    top = predictor.with_config(top_k=3).predict_frame(on_target)
    assert len(top) == 3 and on_target.on_target(top.translations).all()


def test_a_target_without_depth_is_a_named_error(predictor, demo_frame):
    target = np.zeros(demo_frame.shape, bool)
    target[0, 0] = True
    depthless = demo_frame.depth.copy()
    depthless[0, 0] = 0.0
    frame = with_target(demo_frame.with_mask(None), target)
    from dataclasses import replace

    with pytest.raises(EmptyWorkspaceError, match="target mask"):
        predictor.predict_frame(replace(frame, depth=depthless))


def test_the_target_nms_applies_to_frames_with_a_target_only(predictor, demo_frame):
    """``target_nms_*`` (default 1.5 cm / 15°): a frame with a target gets the grasps that those thresholds
    as the NMS give, more than GraspNet's 3 cm / 30° leave; a frame without one keeps GraspNet's NMS."""
    import math

    from edgegrasp.predict.config import TARGET_NMS_ROTATION_THRESH, TARGET_NMS_TRANSLATION_THRESH

    assert (TARGET_NMS_TRANSLATION_THRESH, TARGET_NMS_ROTATION_THRESH) == (0.015, math.radians(15))
    on_target = with_target(demo_frame, largest_object(demo_frame))
    targeted = predictor.with_config(top_k=None)  # the default
    finer = dict(nms_translation_thresh=0.015, nms_rotation_thresh=math.radians(15),
                 target_nms_translation_thresh=None, target_nms_rotation_thresh=None)
    expected = predictor.with_config(top_k=None, **finer).predict_frame(on_target)
    np.testing.assert_array_equal(targeted.predict_frame(on_target).to_array(), expected.to_array())
    graspnet = predictor.with_config(top_k=None, target_nms_translation_thresh=None,
                                     target_nms_rotation_thresh=None)
    assert len(expected) > len(graspnet.predict_frame(on_target))
    np.testing.assert_array_equal(targeted.predict_frame(demo_frame).to_array(),
                                  graspnet.predict_frame(demo_frame).to_array())
