"""Collision and empty-grasp box tests, with points placed by hand in the gripper frame."""

from __future__ import annotations

import numpy as np

from edgegrasp.eval.gripper_checks import crop_to_box, gripper_box_checks
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER

WIDTH, DEPTH = 0.06, 0.02
ANGLE = 0.4  # a rotated grasp: the test points are built in the gripper frame and moved out
ROT = np.array([[np.cos(ANGLE), 0, np.sin(ANGLE)], [0, 1, 0], [-np.sin(ANGLE), 0, np.cos(ANGLE)]])
CENTRE = np.array([0.1, -0.2, 0.5])


def world(local: np.ndarray) -> np.ndarray:
    """Gripper-frame points -> the frame the grasp lives in (p = R p_local + t)."""
    return np.atleast_2d(local) @ ROT.T + CENTRE


def check(local_points: np.ndarray):
    return gripper_box_checks(
        ROT[None], CENTRE[None], np.array([WIDTH]), np.array([DEPTH]), world(local_points), GRASPNET_GRIPPER
    )


def inside_points(n: int) -> np.ndarray:
    """n points strictly between the fingers."""
    return np.stack([np.linspace(-0.015, 0.015, n), np.zeros(n), np.zeros(n)], axis=1)


def test_ten_inside_points_are_enough_nine_are_empty():
    ok = check(inside_points(10))
    assert not ok.collision[0] and not ok.empty[0] and ok.inner_points[0] == 10
    few = check(inside_points(9))
    assert few.empty[0] and not few.collision[0] and few.failed[0]


def test_finger_palm_and_outside_points():
    base = inside_points(10)
    half = WIDTH / 2
    f = GRASPNET_GRIPPER.finger_width
    cases = {
        "left finger": ([0.0, -(half + f / 2), 0.0], True),
        "right finger tip": ([DEPTH - 1e-4, half + f / 2, 0.0], True),
        "palm": ([-(GRASPNET_GRIPPER.base_depth + f / 2), 0.0, 0.0], True),
        "beyond the tips": ([DEPTH + 1e-3, half + f / 2, 0.0], False),
        "above the finger height": ([0.0, half + f / 2, GRASPNET_GRIPPER.height / 2 + 1e-3], False),
        "outside the finger": ([0.0, half + f + 1e-3, 0.0], False),
        "behind the palm": ([-(GRASPNET_GRIPPER.base_depth + f + 1e-3), 0.0, 0.0], False),
    }
    for name, (point, collides) in cases.items():
        result = check(np.vstack([base, point]))
        assert result.collision[0] == collides, name
        assert not result.empty[0], name


def test_jaw_plane_counts_as_inside_not_finger():
    # graspnetAPI: inside is |y| <= w/2, the finger starts strictly beyond w/2
    on_jaw = np.array([[0.0, WIDTH / 2, 0.0]])
    result = check(np.vstack([inside_points(9), on_jaw]))
    assert result.inner_points[0] == 10 and not result.collision[0]


def test_vectorised_over_grasps_and_chunks(monkeypatch):
    import edgegrasp.eval.gripper_checks as gc

    points = world(np.vstack([inside_points(12), [[0.0, -(WIDTH / 2 + 0.005), 0.0]]]))
    rots = np.repeat(ROT[None], 3, 0)
    centres = np.stack([CENTRE, CENTRE + [0, 0.5, 0], CENTRE])
    widths = np.array([WIDTH, WIDTH, WIDTH + 0.03])  # grasp 2 is wider: the finger point is inside
    depths = np.full(3, DEPTH)
    full = gc.gripper_box_checks(rots, centres, widths, depths, points)
    monkeypatch.setattr(gc, "POINT_CHUNK", 1)  # one grasp per chunk
    chunked = gc.gripper_box_checks(rots, centres, widths, depths, points)
    for r in (full, chunked):
        np.testing.assert_array_equal(r.collision, [True, False, False])
        np.testing.assert_array_equal(r.empty, [False, True, False])
        np.testing.assert_array_equal(r.inner_points, [12, 0, 13])


def test_crop_to_box_is_strict():
    ref = np.array([[0.0, 0, 0], [0.1, 0.1, 0.1]])
    pts = np.array([[0.05, 0.05, 0.05], [0.1499, 0.0, 0.0], [0.1501, 0.0, 0.0], [-0.0501, 0, 0]])
    np.testing.assert_array_equal(crop_to_box(pts, ref, 0.05), pts[:2])
