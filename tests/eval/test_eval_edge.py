"""Edge-only AP: boundary pixels of the label image, the pixel band around them, the runner filter."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.data.graspnet import dump_path
from edgegrasp.errors import InputError
from edgegrasp.eval.ap import evaluate_frame
from edgegrasp.eval.edge import boundary_distance, boundary_pixels, edge_grasp_mask
from edgegrasp.eval.runner import EvalSettings, FrameGroundTruth, evaluate_dump
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GraspSet
from helpers.eval_primitives import INTRINSICS, SCENE, cylinder_offset_grasp, good_box_grasp, to_camera


def test_boundary_pixels_hand_made():
    label = np.zeros((6, 7), dtype=np.int32)
    label[2:4, 2:4] = 1  # object 0
    label[2:4, 4:6] = 3  # object 2, touching object 0
    edge = boundary_pixels(label)
    expected = np.zeros_like(edge)
    expected[1, 2:6] = expected[4, 2:6] = True  # background rows above / below the objects
    expected[2:4, 1] = expected[2:4, 6] = True  # background columns left / right
    expected[2:4, 2:6] = True  # every object pixel touches background or the other object here
    np.testing.assert_array_equal(edge, expected)
    assert not boundary_pixels(np.zeros((4, 4), int)).any()
    assert np.isinf(boundary_distance(np.zeros((4, 4), int))).all()
    with pytest.raises(InputError):
        boundary_pixels(np.zeros(5))


def test_boundary_distance_and_band():
    label = np.zeros((21, 21), dtype=np.int32)
    label[:, 11:] = 1  # a vertical contour between columns 10 and 11
    dist = boundary_distance(label)
    np.testing.assert_allclose(dist[5, [10, 11, 13, 3]], [0, 0, 2, 7])
    k = CameraIntrinsics(fx=100.0, fy=100.0, cx=10.0, cy=10.0, width=21, height=21)
    z = 1.0
    cols = np.array([10, 13, 3, 50])  # the last one projects outside the image
    pts = np.stack([(cols - k.cx) * z / k.fx, np.zeros(4), np.full(4, z)], axis=1)
    np.testing.assert_array_equal(edge_grasp_mask(pts, k, label, edge_px=2), [True, True, False, False])
    behind = np.array([[0.0, 0.0, -1.0]])
    assert not edge_grasp_mask(behind, k, label, 2)[0]
    with pytest.raises(InputError):
        edge_grasp_mask(pts, k, label, -1)


def test_eval_settings_check_the_edge_band_once_for_every_caller():
    from edgegrasp.errors import ConfigError
    from edgegrasp.eval.edge import check_edge_px

    assert EvalSettings(edge_px=0.0).edge_px == 0.0  # a band of 0 px (centres on a boundary pixel) is valid
    with pytest.raises(ConfigError, match=r"EvalSettings.edge_px must be ≥ 0, got -1"):
        EvalSettings(edge_px=-1.0)
    with pytest.raises(ConfigError, match="study.edge_px must be ≥ 0, got nan"):
        check_edge_px(float("nan"), "study.edge_px")


def test_runner_edge_filter_equals_filtering_by_hand(primitive_scene, primitive_dataset, tmp_path):
    rows = np.stack([good_box_grasp(1.0), cylinder_offset_grasp(0.0, 0.9), cylinder_offset_grasp(0.025, 0.8)])
    array = to_camera(rows, primitive_scene.table_to_camera(0))
    path = dump_path(tmp_path, SCENE, "realsense", 0)
    path.parent.mkdir(parents=True)
    np.save(path, array)
    settings = EvalSettings(edge_px=1.5)
    report = evaluate_dump(primitive_dataset, tmp_path, "all", [SCENE], settings, progress=False)
    grasps = GraspSet.from_array(array)
    frame = primitive_dataset.frame(SCENE, 0)
    keep = edge_grasp_mask(grasps.translations, INTRINSICS, frame.label, 1.5)
    assert 0 < keep.sum() < len(keep)  # the band drops the centre grasps, keeps the one at the rim
    by_hand = evaluate_frame(
        grasps[keep], FrameGroundTruth(primitive_dataset, settings).scene(SCENE, 0)
    )
    np.testing.assert_allclose(report.frames[0].precision, by_hand.precision)
    assert report.frames[0].num_input == keep.sum()
