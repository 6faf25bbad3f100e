"""Pieces of the on-object benchmark (``edgegrasp.eval.real_frame``): table plane, object mask, share."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.eval.real_frame import (
    OBJECT_MIN_HEIGHT_M,
    ON_OBJECT_RADIUS_M,
    REALSENSE_EXAMPLE_BASE_PLATE,
    Plane,
    RealFrameFiles,
    draw_score,
    fit_plane_ransac,
    in_polygon,
    on_object,
    on_object_share,
    points_above_plane,
    polygon_mask,
    score_grasps,
    segment_objects,
)
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_points
from edgegrasp.grasp.grasp_set import GraspSet

REPO = Path(__file__).resolve().parents[2]
TABLE_Z_M = 0.5
"""Horizontal test table: the plane z = 0.5 m, i.e. normal (0, 0, −1) towards the camera, offset 0.5."""
TILTED_NORMAL = np.array([0.0, 0.3, -1.0]) / np.linalg.norm([0.0, 0.3, -1.0])
TILTED_OFFSET_M = 0.45
NOISE_M = 0.001
NORMAL_TOL_DEG = 1.0
OFFSET_TOL_M = 0.002
K = CameraIntrinsics(fx=100.0, fy=100.0, cx=49.5, cy=39.5, width=100, height=80)
"""Small camera of the synthetic frames."""
BOX = (slice(10, 30), slice(10, 40))
"""Box pixels (rows, cols), top 3 cm above the table."""
LOW_PATCH = (slice(50, 70), slice(10, 30))
"""A patch ``LOW_PATCH_M`` above the table: not object (and clear of the 5 mm RANSAC inlier band)."""
LOW_PATCH_M = 0.007
PLATE = (slice(0, 30), slice(70, 100))
"""A raised plate 2 cm above the table at the upper right, excluded by ``PLATE_POLYGON``."""
PLATE_POLYGON = ((70, 0), (99, 0), (99, 29), (70, 29))


def realsense_dir() -> Path:
    default = REPO.parent / "shared" / "data" / "realsense_example"
    return Path(os.environ.get("EDGEGRASP_REALSENSE_EXAMPLE", default))


def plane_z(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z of the tilted plane n·x + d = 0 above (u, v)."""
    return -(TILTED_NORMAL[0] * u + TILTED_NORMAL[1] * v + TILTED_OFFSET_M) / TILTED_NORMAL[2]


def tilted_scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points of the tilted plane (noisy, 4000) and of a box 3–8 cm above it (1500): (N, 3), (N,) is_box."""
    u, v = rng.uniform(-0.3, 0.3, 4000), rng.uniform(-0.2, 0.2, 4000)
    table = np.stack([u, v, plane_z(u, v)], axis=1) + rng.normal(0, NOISE_M, (4000, 3))
    bu, bv = rng.uniform(0, 0.1, 1500), rng.uniform(0, 0.1, 1500)
    lift = rng.uniform(0.03, 0.08, 1500)
    box = np.stack([bu, bv, plane_z(bu, bv)], axis=1) + lift[:, None] * TILTED_NORMAL  # towards the camera
    return np.vstack([table, box]), np.r_[np.zeros(4000, bool), np.ones(1500, bool)]


def test_ransac_recovers_a_tilted_table_under_a_box():
    points, is_box = tilted_scene(np.random.default_rng(3))
    fit = fit_plane_ransac(points)
    angle = np.degrees(np.arccos(np.clip(fit.plane.normal @ TILTED_NORMAL, -1, 1)))
    assert angle < NORMAL_TOL_DEG
    assert abs(fit.plane.offset - TILTED_OFFSET_M) < OFFSET_TOL_M
    assert fit.plane.offset > 0, "normal must point towards the camera (origin on the positive side)"
    assert fit.inliers[~is_box].mean() > 0.95 and not fit.inliers[is_box].any()
    heights = fit.plane.height(points[is_box])
    assert heights.min() > 0.03 - 3 * NOISE_M  # box above the table, as seen from the camera


def test_ransac_is_seeded_and_orients_the_normal_whatever_the_point_order():
    points, _ = tilted_scene(np.random.default_rng(4))
    a, b = fit_plane_ransac(points), fit_plane_ransac(points)
    np.testing.assert_array_equal(a.plane.normal, b.plane.normal)
    flipped = fit_plane_ransac(points[::-1])
    assert flipped.plane.normal @ TILTED_NORMAL > 0.999


def test_points_two_cm_above_are_object_half_a_cm_are_not():
    table = Plane(np.array([0.0, 0.0, -1.0]), TABLE_Z_M)
    points = np.array([
        [0.0, 0.0, TABLE_Z_M - 0.02],   # 2 cm towards the camera: object
        [0.1, 0.0, TABLE_Z_M - 0.005],  # 0.5 cm: not
        [0.0, 0.1, TABLE_Z_M],          # on the table: not
        [0.0, 0.0, TABLE_Z_M + 0.02],   # 2 cm below the table (a hole): not
    ])
    np.testing.assert_allclose(table.height(points), [0.02, 0.005, 0.0, -0.02], atol=1e-12)
    assert points_above_plane(points, table).tolist() == [True, False, False, False]
    assert OBJECT_MIN_HEIGHT_M == 0.01


def test_grasp_centres_at_known_distances():
    object_points = np.array([[0.0, 0.0, 0.4], [0.2, 0.0, 0.4]])
    centres = np.array([
        [0.0, 0.0, 0.39],       # 1.0 cm: on
        [0.2, 0.014, 0.4],      # 1.4 cm: on
        [0.016, 0.0, 0.4],      # 1.6 cm: off
        [0.1, 0.0, 0.4],        # 10 cm: off
    ])
    assert ON_OBJECT_RADIUS_M == 0.015
    assert on_object(centres, object_points).tolist() == [True, True, False, False]
    assert on_object_share(centres, object_points) == 0.5
    assert not on_object(centres, np.zeros((0, 3))).any()
    assert np.isnan(on_object_share(np.zeros((0, 3)), object_points))


def test_polygon_membership_of_projected_points():
    region = polygon_mask(PLATE_POLYGON, (K.height, K.width))
    assert region[PLATE].all() and region.sum() == 30 * 30
    z = 0.5
    pixel = lambda u, v: [(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z]  # noqa: E731
    points = np.array([pixel(85, 10), pixel(20, 60), pixel(69, 10), [0.0, 0.0, -0.5], pixel(500, 10)])
    assert in_polygon(points, K, region).tolist() == [True, False, False, False, False]
    assert not polygon_mask(None, (K.height, K.width)).any()


def synthetic_frame() -> RGBDFrame:
    depth = np.full((K.height, K.width), TABLE_Z_M, np.float32)
    depth[BOX] = TABLE_Z_M - 0.03
    depth[LOW_PATCH] = TABLE_Z_M - LOW_PATCH_M
    depth[PLATE] = TABLE_Z_M - 0.02
    depth[75:, :] = 0.0  # no reading
    rgb = np.full((K.height, K.width, 3), 100, np.uint8)
    return RGBDFrame(rgb, depth, K, mask=np.ones((K.height, K.width), bool))


def grasps_at(centres: np.ndarray, scores: np.ndarray) -> GraspSet:
    n = len(centres)
    return GraspSet(np.asarray(scores, float), np.full(n, 0.05), np.full(n, 0.02), np.full(n, 0.02),
                    np.tile(np.eye(3), (n, 1, 1)), np.asarray(centres, float), np.full(n, -1))


def test_segment_a_synthetic_frame_and_score_its_grasps():
    frame = synthetic_frame()
    seg = segment_objects(frame, PLATE_POLYGON)
    np.testing.assert_allclose(seg.plane.normal, [0, 0, -1], atol=1e-6)
    assert abs(seg.plane.offset - TABLE_Z_M) < 1e-6
    expected = np.zeros(frame.shape, bool)
    expected[BOX] = True
    np.testing.assert_array_equal(seg.objects, expected)  # not the 0.7 cm patch, not the excluded plate
    assert seg.object_share == pytest.approx(20 * 30 / (75 * 100 - 30 * 30))
    assert segment_objects(frame).objects[PLATE].all(), "without the polygon the plate counts as object"

    points = depth_to_points(frame.depth, K)
    on_box, on_plate, on_table = points[20, 20], points[10, 85], points[60, 60]
    grasps = grasps_at([on_table, on_box, on_plate, on_box + [0, 0, -0.01]], [0.9, 0.8, 0.7, 0.1])
    score = score_grasps(grasps, seg, K, top_k=3)  # the 0.1 grasp is not among the best 3
    assert len(score.grasps) == 3
    assert score.on_object.tolist() == [False, True, False]
    assert score.on_plate.tolist() == [False, False, True]
    assert score.on_object_share == pytest.approx(1 / 3)
    assert score.median_score == pytest.approx(0.8)
    image = draw_score(frame, seg, score, PLATE_POLYGON, caption="test")
    assert image.size == (K.width, K.height)


def test_real_frame_object_mask_is_plausible():
    root = realsense_dir()
    if not (root / "depth.png").is_file():
        pytest.skip(f"real RealSense example not found ({root}); set EDGEGRASP_REALSENSE_EXAMPLE")
    frame = RealFrameFiles.from_folder(root).read()
    seg = segment_objects(frame, REALSENSE_EXAMPLE_BASE_PLATE)
    assert 0.02 < seg.object_share < 0.60
    assert seg.plane.normal[2] < 0 and seg.plane.offset > 0, "table normal must face the camera"
    table = seg.valid & ~seg.excluded & ~seg.objects
    assert np.median(np.abs(seg.height[table])) < 0.005  # the rest lies on the plane
    plate = seg.excluded & seg.valid
    assert np.median(seg.height[plate]) > OBJECT_MIN_HEIGHT_M, "the base plate is raised: why it is excluded"
