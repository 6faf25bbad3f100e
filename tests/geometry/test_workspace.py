"""Workspace masks and the masked point cloud, on hand-made point maps."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, depth_to_points
from edgegrasp.geometry.rotations import invert_transform, make_transform
from edgegrasp.geometry.workspace import (
    WORKSPACE_OUTLIER,
    masked_point_cloud,
    valid_depth_mask,
    workspace_mask_from_box,
    workspace_mask_from_segmentation,
)

# A camera 0.5 m above the table looking straight down: camera x = table x, camera y = −table y,
# camera z = −table z. A table point (x, y, z) is the camera point (x, −y, 0.5 − z).
CAMERA_TO_TABLE = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.5])


def scene() -> tuple[np.ndarray, np.ndarray]:
    """A 3 × 4 map, table frame first (metres), then moved into the camera frame.

    Columns are 1.5 cm apart in x, rows 1.5 cm apart in y. The table is z = 0; an object (label 1)
    covers pixels (row 1, cols 1–2) at z = 0.01. Pixel (0, 3) looks at the floor far away,
    (2, 0) has no depth reading.
    """
    rows, cols = np.indices((3, 4))
    table = np.stack([cols * 0.015, rows * 0.015, np.zeros((3, 4))], axis=-1)
    table[1, 1:3, 2] = 0.01
    table[0, 3] = [1.0, 1.0, -0.4]
    seg = np.zeros((3, 4), dtype=np.int32)
    seg[1, 1:3] = 1
    camera = (table.reshape(-1, 3) @ CAMERA_TO_TABLE[:3, :3]) - CAMERA_TO_TABLE[:3, :3].T @ CAMERA_TO_TABLE[
        :3, 3
    ]
    camera = camera.reshape(3, 4, 3)
    camera[2, 0] = 0.0  # no reading
    return camera, seg


def test_scene_is_what_the_docstring_says():
    camera, _ = scene()
    np.testing.assert_allclose(camera[1, 1], [0.015, -0.015, 0.49])
    np.testing.assert_allclose(valid_depth_mask(camera), np.arange(12).reshape(3, 4) != 8)


def test_segmentation_mask_by_hand():
    camera, seg = scene()
    # foreground box (table frame): x ∈ [0.015, 0.03], y = 0.015, z = 0.01; grown by 2 cm:
    # x ∈ (−0.005, 0.05) -> all four columns; y ∈ (−0.005, 0.035) -> all three rows; z ∈ (−0.01, 0.03).
    # Out: (0, 3) the far floor point, (2, 0) no depth.
    mask = workspace_mask_from_segmentation(camera, seg, CAMERA_TO_TABLE)
    expected = np.ones((3, 4), dtype=bool)
    expected[0, 3] = expected[2, 0] = False
    np.testing.assert_array_equal(mask, expected)
    assert WORKSPACE_OUTLIER == 0.02
    # no growth: only points strictly inside the foreground's own box -> none (the bounds are strict)
    assert not workspace_mask_from_segmentation(camera, seg, CAMERA_TO_TABLE, outlier=0.0).any()
    # 1 mm growth: x ∈ (0.014, 0.031), y ∈ (0.014, 0.016), z ∈ (0.009, 0.011) -> the object pixels
    tight = workspace_mask_from_segmentation(camera, seg, CAMERA_TO_TABLE, outlier=0.001)
    np.testing.assert_array_equal(tight, seg > 0)


def test_foreground_without_depth():
    camera, seg = scene()
    seg[2, 0] = 1  # a labelled pixel without depth
    # default: ignored, same mask as before
    default = workspace_mask_from_segmentation(camera, seg, CAMERA_TO_TABLE, outlier=0.001)
    np.testing.assert_array_equal(default, (seg > 0) & valid_depth_mask(camera))
    # GSNet's behaviour: its (0, 0, 0) camera point is the camera centre (0, 0, 0.5) in the table
    # frame, so the box grows to x ∈ (−0.001, 0.031), y ∈ (−0.001, 0.016), z ∈ (0.009, 0.501):
    # still only the object here (the table is at z = 0), but everything up to the camera would count.
    quirk = workspace_mask_from_segmentation(
        camera, seg, CAMERA_TO_TABLE, outlier=0.001, foreground_needs_depth=False
    )
    np.testing.assert_array_equal(quirk, np.array(default))
    raised = camera.copy()
    raised[0, 0] = camera[0, 0] - [0, 0, 0.2]  # lift the table point (0, 0) 20 cm, into the new box
    assert workspace_mask_from_segmentation(
        raised, seg, CAMERA_TO_TABLE, outlier=0.001, foreground_needs_depth=False
    )[0, 0]
    assert not workspace_mask_from_segmentation(raised, seg, CAMERA_TO_TABLE, outlier=0.001)[0, 0]


def test_no_foreground_gives_an_empty_mask():
    camera, seg = scene()
    assert not workspace_mask_from_segmentation(camera, np.zeros_like(seg), CAMERA_TO_TABLE).any()


def test_box_mask():
    camera, _ = scene()
    # camera frame box: everything with depth in [0.49, 0.5] m -> table (z = 0) and object (z = 0.01)
    mask = workspace_mask_from_box(camera, [-1, -1, 0.49], [1, 1, 0.5])
    expected = np.ones((3, 4), dtype=bool)
    expected[0, 3] = expected[2, 0] = False
    np.testing.assert_array_equal(mask, expected)
    # in the table frame, 5 mm to 2 cm above the table: only the object's top at z = 0.01
    on_table = workspace_mask_from_box(camera, [-1, -1, 0.005], [1, 1, 0.02], transform=CAMERA_TO_TABLE)
    np.testing.assert_array_equal(on_table[1], [False, True, True, False])
    assert on_table.sum() == 2
    # a box around the camera origin never takes the no-depth pixel
    assert not workspace_mask_from_box(camera, [-0.1, -0.1, -0.1], [0.1, 0.1, 0.1])[2, 0]
    with pytest.raises(InputError, match="exceeds"):
        workspace_mask_from_box(camera, [0, 0, 1], [1, 1, 0])
    with pytest.raises(InputError, match=r"\(3,\)"):
        workspace_mask_from_box(camera, [0, 0], [1, 1])


def test_box_mask_transform_equals_moving_the_map_first():
    camera, _ = scene()
    table_slab = workspace_mask_from_box(camera, [-1, -1, -0.001], [1, 1, 0.001], transform=CAMERA_TO_TABLE)
    # the table (z = 0): 12 pixels − 2 object − the far floor (0, 3) − no depth (2, 0) = 8
    np.testing.assert_array_equal(
        table_slab, np.array([[1, 1, 1, 0], [1, 0, 0, 1], [0, 1, 1, 1]], dtype=bool)
    )
    # moving the map into the table frame first (keeping camera depth for validity) gives the same mask
    moved = camera.reshape(-1, 3) @ CAMERA_TO_TABLE[:3, :3].T + CAMERA_TO_TABLE[:3, 3]
    back = invert_transform(CAMERA_TO_TABLE)
    np.testing.assert_allclose(moved @ back[:3, :3].T + back[:3, 3], camera.reshape(-1, 3), atol=1e-12)
    inside = np.all((moved >= [-1, -1, -0.001]) & (moved <= [1, 1, 0.001]), axis=1).reshape(3, 4)
    np.testing.assert_array_equal(table_slab, inside & valid_depth_mask(camera))


def test_masked_point_cloud():
    camera, seg = scene()
    mask = np.ones((3, 4), dtype=bool)
    points, pixels = masked_point_cloud(camera, mask)
    assert points.dtype == np.float32 and pixels.dtype == np.int64
    assert points.shape == (11, 3) and pixels.shape == (11, 2)  # the no-depth pixel is dropped
    assert [2, 0] not in pixels[:, ::-1].tolist()
    np.testing.assert_array_equal(pixels[:5], [[0, 0], [1, 0], [2, 0], [3, 0], [0, 1]])  # (u, v), row-major
    np.testing.assert_allclose(points, camera[pixels[:, 1], pixels[:, 0]], rtol=1e-6)
    obj_points, obj_pixels = masked_point_cloud(camera, seg > 0)
    np.testing.assert_array_equal(obj_pixels, [[1, 1], [2, 1]])
    np.testing.assert_allclose(obj_points[:, 2], 0.49, rtol=1e-6)


def test_masked_point_cloud_projects_back_to_its_pixels():
    k = CameraIntrinsics(fx=50.0, fy=50.0, cx=3.5, cy=2.5, width=8, height=6)
    depth = np.random.default_rng(0).uniform(0.5, 1.0, (6, 8))
    depth[0, :3] = 0.0
    points, pixels = masked_point_cloud(depth_to_points(depth, k), np.ones((6, 8), dtype=bool))
    assert len(points) == 45
    u = k.fx * points[:, 0] / points[:, 2] + k.cx
    v = k.fy * points[:, 1] / points[:, 2] + k.cy
    np.testing.assert_allclose(np.stack([u, v], axis=1), pixels, atol=1e-4)


def test_shape_errors():
    camera, seg = scene()
    with pytest.raises(InputError, match=r"\(H, W, 3\)"):
        masked_point_cloud(camera[..., :2], seg > 0)
    with pytest.raises(InputError, match="mask: expected shape"):
        masked_point_cloud(camera, np.ones((3, 3), dtype=bool))
    with pytest.raises(InputError, match="boolean"):
        masked_point_cloud(camera, seg)
    with pytest.raises(InputError, match="seg: expected shape"):
        workspace_mask_from_segmentation(camera, seg[:, :2], CAMERA_TO_TABLE)
    with pytest.raises(InputError, match="outlier"):
        workspace_mask_from_segmentation(camera, seg, CAMERA_TO_TABLE, outlier=-0.01)
    with pytest.raises(InputError, match=r"4, 4"):
        workspace_mask_from_segmentation(camera, seg, np.eye(3))
