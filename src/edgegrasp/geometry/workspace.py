"""Workspace masks on organised point maps, and the masked point cloud with its pixel coordinates.

A points map is the (H, W, 3) output of :func:`edgegrasp.geometry.camera.depth_to_points`: metres,
camera frame (x right, y down, z forward); a pixel without a depth reading has z = 0.
"""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.rotations import apply_transform

WORKSPACE_OUTLIER = 0.02
"""Growth of the foreground's bounding box on every side, metres (GraspNet's ``outlier = 0.02``)."""


def _check_points_map(points_map: np.ndarray, name: str = "points_map") -> np.ndarray:
    p = np.asarray(points_map)
    if p.ndim != 3 or p.shape[2] != 3:
        raise InputError(f"{name}: expected an (H, W, 3) organised point map, got shape {p.shape}")
    return p


def _check_image(image: np.ndarray, shape: tuple[int, int], name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.shape != shape:
        raise InputError(f"{name}: expected shape {shape} to match the point map, got {a.shape}")
    return a


def valid_depth_mask(points_map: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels with a depth reading (camera-frame z > 0)."""
    return _check_points_map(points_map)[..., 2] > 0


def workspace_mask_from_segmentation(
    points_map: np.ndarray,
    seg: np.ndarray,
    camera_to_table: np.ndarray,
    outlier: float = WORKSPACE_OUTLIER,
    foreground_needs_depth: bool = True,
) -> np.ndarray:
    """GraspNet's workspace mask (reference A.5; GSNet ``get_workspace_mask`` + its ``depth > 0``).

    The points go to the table frame; the axis-aligned box of the foreground points (``seg > 0``) is
    grown by ``outlier`` on every side; a pixel is in the workspace when its point lies strictly
    inside that box and it has a depth reading.

    Args:
        points_map: (H, W, 3) metres, camera frame.
        seg: (H, W) int segmentation, 0 = background (GraspNet's label PNG).
        camera_to_table: (4, 4) transform from the camera to the table frame
            (GraspNet: ``cam0_wrt_table @ camera_poses[ann_id]``).
        outlier: box growth, metres.
        foreground_needs_depth: when True (default), foreground pixels without depth are left out
            of the box. False reproduces GSNet / graspnet-baseline exactly: there such a pixel enters
            as the camera centre (its (0, 0, 0) point) and widens the box towards the camera.
    Returns:
        (H, W) bool; all False when there is no foreground.
    """
    p = _check_points_map(points_map)
    height_width = p.shape[:2]
    labels = _check_image(seg, height_width, "seg")
    if not (np.isfinite(outlier) and outlier >= 0):
        raise InputError(f"workspace_mask_from_segmentation: outlier must be ≥ 0 m, got {outlier}")
    valid = p[..., 2] > 0
    foreground = labels > 0
    if foreground_needs_depth:
        foreground = foreground & valid
    if not foreground.any():
        return np.zeros(height_width, dtype=bool)
    table = apply_transform(camera_to_table, p.reshape(-1, 3)).reshape(p.shape)  # (H, W, 3) table frame
    object_points = table[foreground]
    box_min = object_points.min(axis=0) - outlier
    box_max = object_points.max(axis=0) + outlier
    inside = valid.copy()
    for k in range(3):  # axis by axis: 2x faster than np.all over a length-3 last axis, same booleans
        inside &= (table[..., k] > box_min[k]) & (table[..., k] < box_max[k])
    return inside


def workspace_mask_from_box(
    points_map: np.ndarray,
    box_min: np.ndarray,
    box_max: np.ndarray,
    transform: np.ndarray | None = None,
) -> np.ndarray:
    """Pixels whose point lies in an axis-aligned box (bounds included) and that have depth.

    Args:
        points_map: (H, W, 3) metres, camera frame.
        box_min, box_max: (3,) box corners, metres, in the frame that ``transform`` maps to.
        transform: (4, 4) camera -> box frame (e.g. camera -> table or robot base); None = camera frame.
    Returns:
        (H, W) bool.
    """
    p = _check_points_map(points_map)
    lo = np.asarray(box_min, dtype=np.float64)
    hi = np.asarray(box_max, dtype=np.float64)
    if lo.shape != (3,) or hi.shape != (3,):
        raise InputError(f"workspace_mask_from_box: box corners must be (3,), got {lo.shape} and {hi.shape}")
    if np.any(lo > hi):
        raise InputError(f"workspace_mask_from_box: box_min {lo.tolist()} exceeds box_max {hi.tolist()}")
    points = p.reshape(-1, 3).astype(np.float64)
    if transform is not None:
        points = apply_transform(transform, points)
    inside = np.all((points >= lo) & (points <= hi), axis=-1).reshape(p.shape[:2])
    return inside & (p[..., 2] > 0)


def masked_point_cloud(points_map: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points of the masked pixels that have depth, with their pixel coordinates.

    Args:
        points_map: (H, W, 3) metres, camera frame.
        mask: (H, W) bool; pixels without depth are dropped even when the mask holds them.
    Returns:
        points: (N, 3) float32, metres, camera frame, in row-major pixel order;
        pixels: (N, 2) int64 ``(u, v)`` = (column, row) of each point.
    """
    p = _check_points_map(points_map)
    m = _check_image(mask, p.shape[:2], "mask")
    if m.dtype != bool:
        raise InputError(f"mask: expected a boolean (H, W) mask, got dtype {m.dtype}")
    rows, cols = np.nonzero(m & (p[..., 2] > 0))
    return p[rows, cols].astype(np.float32), np.stack([cols, rows], axis=1).astype(np.int64)
