"""Grasp selection on a real frame (``grasp.selection``, ``predict.robot_rules``): the camera pose made from
a fitted table plane (hand-computed cases, a round trip with a known pose), and ``rank_for_robot`` on a
hand-made cloud — a table seen from above with a box on it — choosing the grasp the episode would."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.selection import RECOMMENDED_RULES, approach_from_down_deg, camera_pose_from_plane
from edgegrasp.predict.robot_rules import RobotRules, rank_for_robot

TABLE_Z = 0.6
"""Camera-frame depth of the table, m (the camera looks straight down at it)."""
BOX_TOP = 0.05
"""Height of the box's top above the table, m."""


def test_a_pose_from_the_table_plane_measures_heights_and_gravity_by_hand():
    # camera looking straight down at a table 0.6 m away: the plane z = 0.6, normal towards the camera
    pose = camera_pose_from_plane(np.array([0.0, 0.0, -1.0]), TABLE_Z)
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    heights = np.array([[0.0, 0.0, 0.6], [0.1, -0.2, 0.5], [0.0, 0.0, 0.65]]) @ pose[2, :3] + pose[2, 3]
    np.testing.assert_allclose(heights, [0.0, 0.1, -0.05], atol=1e-12)  # table, 10 cm up, under it
    down = _grasp([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    side = _grasp([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    tilted = _grasp([np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))], [0.0, 1.0, 0.0])
    angles = approach_from_down_deg(GraspSet.concatenate([down, side, tilted]), pose)
    np.testing.assert_allclose(angles, [0.0, 90.0, 30.0], atol=1e-9)
    # a normal that is not unit: the same heights
    np.testing.assert_allclose(camera_pose_from_plane(np.array([0.0, 0.0, -2.0]), 2 * TABLE_Z)[2], pose[2])


def test_a_pose_from_a_known_pose_s_table_gives_back_its_heights():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        truth = np.eye(4)
        truth[:3, :3], truth[:3, 3] = q * np.sign(np.linalg.det(q)), rng.normal(size=3)
        up, height0 = truth[2, :3], truth[2, 3]  # world z in the camera frame: the plane up·p + h0 = 0
        pose = camera_pose_from_plane(up, height0)
        p = rng.normal(size=(20, 3))
        np.testing.assert_allclose(p @ pose[2, :3] + pose[2, 3], (p @ truth[:3, :3].T + truth[:3, 3])[:, 2],
                                   atol=1e-9)
    with pytest.raises(InputError, match="normal"):
        camera_pose_from_plane(np.zeros(3), 0.5)
    with pytest.raises(InputError, match="normal"):
        camera_pose_from_plane(np.array([0.0, np.nan, 1.0]), 0.5)


def _grasp(approach, closing, centre=(0.0, 0.0, TABLE_Z - BOX_TOP / 2), width=0.06, score=0.5) -> GraspSet:
    approach, closing = np.asarray(approach, float), np.asarray(closing, float)
    rotation = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    return GraspSet(np.array([score]), np.array([width]), np.array([0.02]), np.array([0.02]), rotation[None],
                    np.array([centre], float), np.array([-1], np.int64))


def _scene() -> np.ndarray:
    """Camera-frame cloud: a 40 × 40 cm table at 0.6 m, a 4 × 4 × 5 cm box's top and sides under the camera,
    and a tall post 1.5 cm off its +y side (where a finger closing along y lands)."""
    step = 0.004
    x, y = np.meshgrid(np.arange(-0.2, 0.2, step), np.arange(-0.2, 0.2, step))
    table = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, TABLE_Z)])
    bx, by = np.meshgrid(np.arange(-0.02, 0.02 + 1e-9, 0.002), np.arange(-0.02, 0.02 + 1e-9, 0.002))
    top = np.column_stack([bx.ravel(), by.ravel(), np.full(bx.size, TABLE_Z - BOX_TOP)])
    sz = np.arange(TABLE_Z - BOX_TOP, TABLE_Z, 0.002)
    s, zz = np.meshgrid(np.arange(-0.02, 0.02 + 1e-9, 0.002), sz)
    sides = [np.column_stack([np.full(s.size, c), s.ravel(), zz.ravel()]) for c in (-0.02, 0.02)]
    px, pz = np.meshgrid(np.arange(-0.01, 0.01 + 1e-9, 0.002), np.arange(TABLE_Z - 0.15, TABLE_Z, 0.002))
    post = np.column_stack([px.ravel(), np.full(px.size, 0.035), pz.ravel()])
    keep = ~((np.abs(table[:, 0]) <= 0.02) & (np.abs(table[:, 1]) <= 0.02))
    return np.concatenate([table[keep], top, *sides, post])


def test_rank_for_robot_takes_the_free_grasp_within_the_cone_first():
    points = _scene()
    # 1: the best score, closing along y: its +y finger lands in the post; 2: from the side (90° off
    # down); 3: straight down, closing along x across the box: free — the one the episode executes
    into_post = _grasp([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], score=0.9)
    sideways = _grasp([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], centre=(-0.03, 0.0, TABLE_Z - 0.03), score=0.8)
    free = _grasp([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], score=0.7)
    grasps = GraspSet.concatenate([into_post, sideways, free])
    rules = RobotRules(max_approach_deg=20.0, collision_clearance=0.005, occlusion_depth=0.01)
    ranked = rank_for_robot(grasps, points, rules)
    assert len(ranked.grasps) == 3  # nothing dropped
    np.testing.assert_allclose(ranked.grasps.scores, [0.7, 0.9, 0.8])  # free, blocked, outside the cone
    assert ranked.clear.tolist() == [True, False, False] and np.isnan(ranked.p_lifted).all()
    np.testing.assert_allclose(ranked.table.normal, [0.0, 0.0, -1.0], atol=1e-4)  # the table, facing up
    assert ranked.table.offset == pytest.approx(TABLE_Z, abs=1e-4)
    # without the cone the side grasp is examined too: free (GSNet's bare check), and first by score
    plain = rank_for_robot(grasps, points, RobotRules())
    np.testing.assert_allclose(plain.grasps.scores, [0.8, 0.7, 0.9])
    assert plain.clear.tolist() == [True, True, False]
    record = ranked.summary(rules)
    assert record["clear"] == [True, False, False] and record["settings"]["max_approach_deg"] == 20.0


def test_recommended_robot_rules_are_the_episode_s_and_rank_by_the_shipped_stability_model():
    rules = RobotRules.recommended()
    for name in ("max_approach_deg", "collision_clearance", "occlusion_depth", "centre_max_shift",
                 "centre_across_view_deg", "stability_model"):
        assert getattr(rules, name) == RECOMMENDED_RULES[name]
    free_a = _grasp([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], score=0.6)
    free_b = _grasp([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], centre=(0.0, 0.0, TABLE_Z - BOX_TOP + 0.005),
                    width=0.07, score=0.5)
    ranked = rank_for_robot(GraspSet.concatenate([free_a, free_b]), _scene(), rules)
    p = ranked.p_lifted[ranked.clear]
    assert len(p) >= 2 and np.all((p > 0) & (p < 1)) and np.all(np.diff(p) <= 0)  # most likely first
    with pytest.raises(InputError, match="max_approach_deg"):
        RobotRules(max_approach_deg=0.0)
    with pytest.raises(InputError, match="collision_clearance"):
        RobotRules(collision_clearance=5.0)  # millimetres for metres


def test_too_few_points_or_no_grasp_leaves_the_order_as_it_is():
    grasps = GraspSet.concatenate([_grasp([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], score=s) for s in (0.9, 0.8)])
    ranked = rank_for_robot(grasps, np.zeros((2, 3)), RobotRules.recommended())
    assert ranked.table is None and np.array_equal(ranked.grasps.scores, grasps.scores)
    assert not ranked.clear.any()
    assert len(rank_for_robot(GraspSet.empty(), _scene(), RobotRules()).grasps) == 0


def test_a_free_grasp_opens_as_wide_as_the_cloud_allows():
    """``RobotRules.open_extra``: the free grasp across the box (6 cm, closing along x; fingers 1 cm
    thick) opens the whole 2 cm where nothing is beside the box; with a wall at x = 4.7 cm it opens to 7 cm
    (its finger spans x = w/2 … w/2 + 1 cm: 3.5–4.5 cm clears the wall, 7.5 cm would reach it)."""
    from edgegrasp.grasp.selection import OPEN_WIDE_STEP

    free = _grasp([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], score=0.7)
    rules = RobotRules(open_extra=0.02)
    assert rank_for_robot(free, _scene(), rules).grasps.widths[0] == pytest.approx(0.08)
    wy, wz = np.meshgrid(np.arange(-0.03, 0.03, 0.002), np.arange(TABLE_Z - 0.08, TABLE_Z, 0.002))
    wall = np.column_stack([np.full(wy.size, 0.047), wy.ravel(), wz.ravel()])
    walled = rank_for_robot(free, np.concatenate([_scene(), wall]), rules).grasps.widths[0]
    assert walled == pytest.approx(0.06 + 2 * OPEN_WIDE_STEP)


def test_a_plane_seen_edge_on_is_warned_about(caplog):
    """A camera looking along a wall (the dominant plane's normal square to the view axis): the rules say
    that 'down' may be wrong for this frame."""
    y, z = np.meshgrid(np.arange(-0.2, 0.2, 0.004), np.arange(0.4, 0.8, 0.004))
    wall = np.column_stack([np.full(y.size, 0.1), y.ravel(), z.ravel()])  # the plane x = 0.1
    grasp = _grasp([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], centre=(0.05, 0.0, 0.6))
    with caplog.at_level("WARNING", logger="edgegrasp.predict.robot_rules"):
        rank_for_robot(grasp, wall, RobotRules())
    assert "dominant plane faces the camera at 90°" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="edgegrasp.predict.robot_rules"):
        rank_for_robot(grasp, _scene(), RobotRules())
    assert "dominant plane" not in caplog.text
