"""Model-free collision detector: hand-drawn configurations, invariance, and a brute-force reference."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.rotations import random_rotations, random_transforms
from edgegrasp.grasp import collision as collision_module
from edgegrasp.grasp.collision import CollisionResult, ModelFreeCollisionDetector
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER

CM = 0.01


def grasps_at(translations, widths, depth=0.02, rotations=None) -> GraspSet:
    t = np.asarray(translations, dtype=np.float64).reshape(-1, 3)
    n = len(t)
    return GraspSet(
        scores=np.ones(n),
        widths=np.broadcast_to(np.asarray(widths, dtype=np.float64), (n,)),
        heights=np.full(n, 0.02),
        depths=np.full(n, depth),
        rotations=np.tile(np.eye(3), (n, 1, 1)) if rotations is None else rotations,
        translations=t,
        object_ids=np.full(n, -1),
    )


def lattice(x_cm, y_cm, z_cm) -> np.ndarray:
    """Points at the 1 cm cell centres (k + 0.5) cm inside [x0, x1] × [y0, y1] × [z0, z1] cm."""
    axes = [(np.arange(lo, hi) + 0.5) * CM for lo, hi in (x_cm, y_cm, z_cm)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


# The grasp: centre at the origin, R = I (x approach, y closing, z height), width 8 cm, depth 2 cm,
# height 2 cm; gripper L = 6 cm fingers, F = 1 cm thick, a = 5 cm approach box. Top view (z up to you):
#
#   y (cm)
#    5 ┤          ┌──────── finger ────────┐          fingers   x ∈ (−4, 2), |y| ∈ (4, 5)
#    4 ┤ ┌────────┼─┬──────────────────────┘          bottom    x ∈ (−5, −4], |y| < 5
#    3 ┤ │        │ │   ┌─────────────┐               approach  x ∈ (−10, −5], |y| < 5
#      │ │approach│b│   │  box        │               |z| < 1 for all parts
#    0 ┤ │  box   │o│   │  x ∈ (−3,1) │  ──> approach
#      │ │        │t│   │  |y| < 3    │
#   −3 ┤ │        │t│   └─────────────┘
#   −4 ┤ └────────┼─┴──────────────────────┐
#   −5 ┤          └──────── finger ────────┘
#      └─┬────────┬─┬───────────────────────┬──> x (cm)
#       −10      −5 −4                      2
#
# The box sits between the fingers: no collision, not empty. Inside the gripper's height (|z| < 1 cm)
# there are 4 (x) × 6 (y) × 2 (z) = 48 box points; the space between the fingers is
# 2 × 6 × 8 cm³ = 96 voxels of 1 cm³, so 48 / 96 = 0.5 of it is occupied.
BOX = lattice((-3, 1), (-3, 3), (-3, 3))
WIDE_BOX = lattice((-3, 1), (-6, 6), (-3, 3))  # reaches |y| = 4.5 cm: inside both fingers
GRIPPER_VOXELS = 2 * 12 + 20 + 100  # fingers 2·(2·6·1) + bottom 2·10·1 + approach 2·10·5, in cm³ (w = 8 cm)


def test_box_between_fingers_is_free_and_not_empty():
    result = ModelFreeCollisionDetector(BOX).detect(grasps_at([0, 0, 0], 0.08))
    assert isinstance(result, CollisionResult)
    assert result.collision.tolist() == [False]
    assert result.empty.tolist() == [False]
    assert result.valid.tolist() == [True]
    assert result.global_iou[0] == 0.0


def test_box_wider_than_the_opening_collides():
    result = ModelFreeCollisionDetector(WIDE_BOX).detect(grasps_at([0, 0, 0], 0.08))
    # finger points: x ∈ {−2.5, −1.5, −0.5, 0.5} × y = ±4.5 × z = ±0.5 -> 16 of 144 voxels
    np.testing.assert_allclose(result.global_iou, [16 / GRIPPER_VOXELS], rtol=1e-6)
    assert result.collision.tolist() == [True] and not result.valid[0]
    # the same box with a 14 cm opening (fingers at |y| ∈ (7, 8) cm) fits again
    assert not ModelFreeCollisionDetector(WIDE_BOX).detect(grasps_at([0, 0, 0], 0.14)).collision[0]


def test_nothing_between_the_fingers_is_empty():
    table = lattice((-20, 20), (-20, 20), (-6, -5))  # a slab 5 cm below the grasp
    result = ModelFreeCollisionDetector(table).detect(grasps_at([0, 0, 0], 0.08))
    assert result.empty.tolist() == [True] and result.collision.tolist() == [False]
    one_point = ModelFreeCollisionDetector(np.array([[0.5 * CM, 0.5 * CM, 0.5 * CM]]))
    assert not one_point.detect(grasps_at([0, 0, 0], 0.08)).empty[0]  # 1/96 ≥ 0.01
    assert one_point.detect(grasps_at([0, 0, 0], 0.08), empty_thresh=0.02).empty[0]  # 1/96 < 0.02


def test_point_just_inside_the_bottom_plate():
    inside = np.array([[-4.5 * CM, 0.0, 0.0]])  # bottom plate x ∈ (−5, −4] cm
    detector = ModelFreeCollisionDetector(inside)
    grasp = grasps_at([0, 0, 0], 0.08)
    result = detector.detect(grasp, collision_thresh=0.0)
    assert result.collision[0]
    np.testing.assert_allclose(result.global_iou, [1 / GRIPPER_VOXELS], rtol=1e-6)
    # one point is 1/144 < 0.01 of the gripper's voxels: GraspNet's default threshold tolerates it ...
    assert not detector.detect(grasp).collision[0]
    # ... three are 3/144 > 0.01
    three = np.array([[-4.5 * CM, y * CM, 0.5 * CM] for y in (-0.5, 0.5, 1.5)])
    assert ModelFreeCollisionDetector(three).detect(grasp).collision[0]
    # just outside every part: beyond the fingertips, behind the approach box, above the fingers
    for outside in ([2.5, 0, 0], [-10.5, 0, 0], [-4.5, 0, 1.5], [-4.5, 5.5, 0]):
        result = ModelFreeCollisionDetector(np.array([outside]) * CM).detect(grasp, collision_thresh=0.0)
        assert not result.collision[0], outside
    # the approach box is optional: with approach_dist = 0 a point in it is harmless
    behind = ModelFreeCollisionDetector(np.array([[-7.5 * CM, 0.0, 0.0]]))
    assert behind.detect(grasp, collision_thresh=0.0).collision[0]
    assert not behind.detect(grasp, approach_dist=0.0, collision_thresh=0.0).collision[0]


def invariance_scene() -> tuple[np.ndarray, GraspSet]:
    """One box and four grasps: A free, B too narrow (finger hits), C far away (empty), D approach hits.

    D sits 6 cm further along x: its fingers span x ∈ (2, 8) cm (nothing there: empty) and its approach
    box x ∈ (−4, 1] cm holds the whole box (collision).
    """
    grasps = GraspSet.concatenate(
        [
            grasps_at([0, 0, 0], 0.08),  # A: as drawn above
            grasps_at([0, 0, 0], 0.04),  # B: fingers at |y| ∈ (2, 3) cm cut through the box
            grasps_at([0.5, 0, 0], 0.08),  # C: nothing near
            grasps_at([0.06, 0, 0], 0.08),  # D: approach box x ∈ (−4, 1] cm holds the box
        ]
    )
    return BOX, grasps


EXPECTED_COLLISION = [False, True, False, True]
EXPECTED_EMPTY = [False, False, True, True]


def test_invariance_scene_by_hand():
    # voxel 5 mm < spacing 1 cm / √3: down-sampling keeps every point, under any rotation
    points, grasps = invariance_scene()
    result = ModelFreeCollisionDetector(points, voxel_size=0.005).detect(grasps)
    assert result.collision.tolist() == EXPECTED_COLLISION
    assert result.empty.tolist() == EXPECTED_EMPTY


def test_random_rigid_motions_give_the_same_result():
    points, grasps = invariance_scene()
    reference = ModelFreeCollisionDetector(points, voxel_size=0.005).detect(grasps)
    for transform in random_transforms(5, max_translation=0.5, rng=0):
        moved_points = points @ transform[:3, :3].T + transform[:3, 3]
        result = ModelFreeCollisionDetector(moved_points, voxel_size=0.005).detect(
            grasps.transformed(transform)
        )
        assert result.collision.tolist() == EXPECTED_COLLISION
        assert result.empty.tolist() == EXPECTED_EMPTY
        np.testing.assert_allclose(result.global_iou, reference.global_iou, rtol=1e-9)


TIE_MARGIN_M = 1e-12
"""The detector and :func:`brute_force` place points against the gripper boxes with different float
operations (cropping, another transform) on inputs that round by CPU; their results are compared exactly
only where no point lies within this of a box face or a ratio within this of its threshold (float64
rounding of coordinates below 0.3 m is ~1e-16 m; the closest point here is 1.3e-9 m from a face), so
that no rounding can move one across, on any CPU."""


def brute_force(points: np.ndarray, grasps: GraspSet, voxel: float, approach: float, clearance: float = 0.0):
    """D.7 written out directly on every (grasp, point) pair, no cropping → (global IoU, inner ratio,
    the smallest distance of any point to a plane of the boxes in any grasp's frame, m). ``clearance`` c
    grows the counted boxes (slab ± c in z, fingertips + c in x, outer faces + c in y), not the volume."""
    c = clearance
    g = GRASPNET_GRIPPER
    local = (
        np.einsum("mk,nkj->nmj", points, grasps.rotations)
        - np.einsum("nk,nkj->nj", grasps.translations, grasps.rotations)[:, None]
    )
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    d, w, h = grasps.depths[:, None], grasps.widths[:, None], grasps.heights[:, None]
    slab = (z > -h / 2) & (z < h / 2)
    height = (z > -h / 2 - c) & (z < h / 2 + c)
    finger_x = (x > d - g.finger_length) & (x < d)
    grown_x = (x > d - g.finger_length) & (x < d + c)
    left = height & grown_x & (y > -(w / 2 + g.finger_width + c)) & (y < -w / 2)
    right = height & grown_x & (y < w / 2 + g.finger_width + c) & (y > w / 2)
    outer = (y > -(w / 2 + g.finger_width + c)) & (y < w / 2 + g.finger_width + c)
    x_bottom = d - g.finger_length
    bottom = height & outer & (x <= x_bottom) & (x > x_bottom - g.finger_width)
    shift = height & outer & (x <= x_bottom - g.finger_width) & (x > x_bottom - g.finger_width - approach)
    hits = (left | right | bottom | shift).sum(axis=1)
    planes = [(x, [d, d + c, x_bottom, x_bottom - g.finger_width, x_bottom - g.finger_width - approach]),
              (y, [w / 2, -w / 2, w / 2 + g.finger_width + c, -(w / 2 + g.finger_width + c)]),
              (z, [h / 2, -h / 2, h / 2 + c, -h / 2 - c])]
    margin = min(float(np.abs(v - p).min()) for v, ps in planes for p in ps)
    inner = (slab & finger_x & (y >= -w / 2) & (y <= w / 2)).sum(axis=1)
    h, w = grasps.heights, grasps.widths
    volume = (
        2 * h * g.finger_length * g.finger_width
        + h * (w + 2 * g.finger_width) * g.finger_width
        + h * (w + 2 * g.finger_width) * approach
    ) / voxel**3
    inner_volume = h * g.finger_length * w / voxel**3
    return hits / volume, inner / inner_volume, margin


def random_scene(seed: int, num_points: int, n: int = 300) -> tuple[np.ndarray, GraspSet]:
    """A uniform random cloud in a 20 cm cube and ``n`` random grasps around it (the same draws, in the same
    order, for a given seed)."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.1, 0.1, (num_points, 3))
    grasps = GraspSet(
        scores=rng.uniform(size=n),
        widths=rng.uniform(0.0, 0.1, n),
        heights=np.full(n, 0.02),
        depths=rng.choice([0.01, 0.02, 0.03, 0.04], n),
        rotations=random_rotations(n, rng),
        translations=rng.uniform(-0.12, 0.12, (n, 3)),
        object_ids=np.full(n, -1),
    )
    return points, grasps


@pytest.mark.parametrize("budget", [None, 500])
def test_matches_brute_force_on_random_scenes(monkeypatch, budget):
    if budget is not None:
        monkeypatch.setattr(collision_module, "COLLISION_PAIR_BUDGET", budget)  # many small chunks
    points, grasps = random_scene(seed=3, num_points=4000)
    n = len(grasps)
    detector = ModelFreeCollisionDetector(points, voxel_size=0.008)
    result = detector.detect(grasps, collision_thresh=0.02, empty_thresh=0.05)
    iou, inner_ratio, margin = brute_force(detector.points, grasps, 0.008, GRASPNET_GRIPPER.approach_dist)
    np.testing.assert_allclose(result.global_iou, iou, rtol=1e-12)
    assert margin > TIE_MARGIN_M
    assert np.abs(iou - 0.02).min() > TIE_MARGIN_M and np.abs(inner_ratio - 0.05).min() > TIE_MARGIN_M
    np.testing.assert_array_equal(result.collision, iou > 0.02)
    np.testing.assert_array_equal(result.empty, inner_ratio < 0.05)
    assert 0 < result.collision.sum() < n and 0 < result.empty.sum() < n  # both outcomes occur
    for workers in (2, -1):  # threaded KD-tree queries: the same numbers, bit for bit
        threaded = detector.detect(grasps, collision_thresh=0.02, empty_thresh=0.05, workers=workers)
        np.testing.assert_array_equal(threaded.global_iou, result.global_iou)
        np.testing.assert_array_equal(threaded.empty, result.empty)


@pytest.mark.parametrize("clearance", [0.0, 0.004])
def test_clearance_matches_brute_force_and_only_adds_collisions(clearance):
    points, grasps = random_scene(seed=5, num_points=3000)
    detector = ModelFreeCollisionDetector(points, voxel_size=0.008)
    result = detector.detect(grasps, collision_thresh=0.02, empty_thresh=0.05, clearance=clearance)
    iou, inner_ratio, margin = brute_force(detector.points, grasps, 0.008, GRASPNET_GRIPPER.approach_dist,
                                           clearance)
    assert margin > TIE_MARGIN_M and np.abs(iou - 0.02).min() > TIE_MARGIN_M
    np.testing.assert_allclose(result.global_iou, iou, rtol=1e-12)
    np.testing.assert_array_equal(result.empty, inner_ratio < 0.05)
    plain = detector.detect(grasps, collision_thresh=0.02, empty_thresh=0.05)
    np.testing.assert_array_equal(result.empty, plain.empty)  # the space between the fingers: unchanged
    assert (result.global_iou >= plain.global_iou).all()
    if clearance:
        assert result.collision.sum() > plain.collision.sum()
    else:
        np.testing.assert_array_equal(result.global_iou, plain.global_iou)


def test_clearance_by_hand():
    # the width-8 cm grasp at the origin: points 3 mm above the 2 cm slab, 3 mm past a fingertip (x = d +
    # 3 mm), 3 mm outside a finger; each counts with a 5 mm clearance and not without
    for point in ([0.0, 0.045, 0.013], [0.023, 0.045, 0.0], [0.0, 0.053, 0.0]):
        x, y, z = point
        cloud = np.array([point, [x, -y, z]])  # its mirror at the other finger: 2 voxels, over the 1 %
        detector = ModelFreeCollisionDetector(cloud)
        g = grasps_at([0, 0, 0], 0.08)
        assert not detector.detect(g).collision[0], point
        assert detector.detect(g, clearance=0.005).collision[0], point
    with pytest.raises(InputError, match="clearance"):
        ModelFreeCollisionDetector(BOX).detect(grasps_at([0, 0, 0], 0.08), clearance=-0.001)


def test_scene_is_voxel_downsampled():
    dense = lattice((-3, 1), (-3, 3), (-3, 3)) * 0.5  # 5 mm spacing
    detector = ModelFreeCollisionDetector(dense, voxel_size=0.01)
    assert len(detector.points) < len(dense)


def test_empty_inputs_and_errors():
    detector = ModelFreeCollisionDetector(np.zeros((0, 3)))
    result = detector.detect(grasps_at([0, 0, 0], 0.08))
    assert result.empty.tolist() == [True] and result.collision.tolist() == [False]
    empty = ModelFreeCollisionDetector(BOX).detect(GraspSet.empty())
    assert empty.collision.shape == (0,) and empty.global_iou.shape == (0,)
    with pytest.raises(InputError, match=r"\(M, 3\)"):
        ModelFreeCollisionDetector(np.zeros((5, 2)))
    with pytest.raises(InputError, match="NaN"):
        ModelFreeCollisionDetector(np.full((5, 3), np.nan))
    with pytest.raises(InputError, match="voxel_size"):
        ModelFreeCollisionDetector(BOX, voxel_size=0.0)
    with pytest.raises(InputError, match="approach_dist"):
        ModelFreeCollisionDetector(BOX).detect(grasps_at([0, 0, 0], 0.08), approach_dist=-0.01)
