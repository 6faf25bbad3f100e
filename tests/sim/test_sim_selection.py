"""Grasp selection by approach angle (EpisodeConfig.max_approach_deg): the angle by hand, the choice, the
fallback, and old runs resuming without the setting."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.sim.episode import EpisodeConfig, approach_from_down_deg, choose_grasp
from edgegrasp.sim.world import Observation
from helpers.sim_settings import check_old_run_resumes

LOOKING_DOWN = np.diag([1.0, -1.0, -1.0, 1.0])
"""Camera → world of a camera looking straight down (its z, the view direction, is world −z)."""


def _rot_about_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _grasps(approaches: list[list[float]], scores: list[float]) -> GraspSet:
    """Grasps whose rotation has the given approach (x) column, with a closing axis ⟂ to it."""
    rots = []
    for a in approaches:
        x = np.asarray(a, float) / np.linalg.norm(a)
        helper = np.array([0.0, 1.0, 0.0]) if abs(x[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        y = np.cross(helper, x)
        y /= np.linalg.norm(y)
        rots.append(np.stack([x, y, np.cross(x, y)], axis=1))
    n = len(approaches)
    return GraspSet(np.asarray(scores, float), np.full(n, 0.05), np.full(n, 0.02), np.full(n, 0.02),
                    np.asarray(rots), np.tile([0.0, 0.0, 0.5], (n, 1)), np.full(n, -1, np.int64))


def _observation(camera_pose: np.ndarray) -> Observation:
    h, w = 8, 10
    k = CameraIntrinsics(10.0, 10.0, w / 2, h / 2, w, h)
    blank = np.zeros((h, w), np.float32)  # no depth: no cloud, so no collision test
    return Observation(np.zeros((h, w, 3), np.uint8), blank, np.zeros((h, w), np.int32), k, camera_pose,
                       np.ones((h, w), bool), None, None, {})


def test_approach_angle_by_hand():
    g = _grasps([[0, 0, 1], [1, 0, 0], [0, 0, -1], [0, 1, 1]], [1, 1, 1, 1])
    np.testing.assert_allclose(approach_from_down_deg(g, LOOKING_DOWN), [0, 90, 180, 45], atol=1e-9)
    # the camera tilted 30° about its x axis: its view direction is 30° from straight down
    tilted = LOOKING_DOWN.copy()
    tilted[:3, :3] = LOOKING_DOWN[:3, :3] @ _rot_about_x(30.0)
    np.testing.assert_allclose(approach_from_down_deg(g[:1], tilted), [30.0], atol=1e-9)


def test_selection_prefers_the_best_grasp_within_the_cone_and_falls_back_to_the_score_order():
    # ranked by score: a side grasp (60°) first, then a top grasp (10°)
    side = [0, np.sin(np.radians(60)), np.cos(np.radians(60))]
    top = [0, np.sin(np.radians(10)), np.cos(np.radians(10))]
    g = _grasps([side, top], [0.9, 0.5])
    obs = _observation(LOOKING_DOWN)
    assert choose_grasp(g, obs, EpisodeConfig()).grasp.scores[0] == 0.9  # the paper's: score order
    assert choose_grasp(g, obs, EpisodeConfig(max_approach_deg=45)).grasp.scores[0] == 0.5
    assert choose_grasp(g[:1], obs, EpisodeConfig(max_approach_deg=45)).grasp.scores[0] == 0.9  # none within


def test_bad_angle_is_named():
    for bad in (0, -5, 200):
        with pytest.raises(InputError, match="max_approach_deg"):
            EpisodeConfig(max_approach_deg=bad)


def test_a_run_recorded_before_the_setting_resumes_and_another_value_is_refused(tmp_path):
    check_old_run_resumes(tmp_path, ("max_approach_deg",), max_approach_deg=30.0)


def test_turned_to_vertical_by_hand():
    """Looking straight down (camera z = world down): a grasp tilted 30° about the camera x axis with its
    fingers closing along camera x comes to approach along camera z, fingers still along x, centre kept;
    one 60° off is left alone with a 45° limit; the rotations stay proper."""
    from edgegrasp.sim.episode import turned_to_vertical

    tilt = _rot_about_x(30.0)
    approach = tilt @ np.array([0.0, 0.0, 1.0])  # 30° from the view direction
    closing = np.array([1.0, 0.0, 0.0])
    r30 = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    a60 = _rot_about_x(60.0) @ np.array([0.0, 0.0, 1.0])
    r60 = np.stack([a60, closing, np.cross(a60, closing)], axis=1)
    g = GraspSet(np.array([0.9, 0.8]), np.full(2, 0.05), np.full(2, 0.02), np.full(2, 0.02),
                 np.stack([r30, r60]), np.array([[0.1, 0.0, 0.5], [0.0, 0.1, 0.6]]), np.full(2, -1, np.int64))
    np.testing.assert_allclose(approach_from_down_deg(g, LOOKING_DOWN), [30.0, 60.0], atol=1e-9)
    out = turned_to_vertical(g, LOOKING_DOWN, 45.0)
    np.testing.assert_allclose(out.rotations[0], np.diag([1.0, 1.0, 1.0])[:, [2, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(out.rotations[1], r60)
    np.testing.assert_allclose(out.translations, g.translations)
    np.testing.assert_allclose(np.linalg.det(out.rotations), 1.0)
    # a closing axis with a vertical part keeps only its horizontal direction
    t = 0.2  # approach tilted 11.5° towards camera x: the closing axis ⟂ to it dips as much
    a, c = np.array([np.sin(t), 0.0, np.cos(t)]), np.array([np.cos(t), 0.0, -np.sin(t)])
    tipped = np.stack([a, c, np.cross(a, c)], axis=1)
    g2 = GraspSet(np.array([1.0]), np.array([0.05]), np.array([0.02]), np.array([0.02]), tipped[None],
                  np.zeros((1, 3)), np.array([-1]))
    np.testing.assert_allclose(turned_to_vertical(g2, LOOKING_DOWN, 20.0).rotations[0][:, 1], [1.0, 0.0, 0.0],
                               atol=1e-12)
    with pytest.raises(InputError, match="vertical_within_deg"):
        EpisodeConfig(vertical_within_deg=0.0)
