"""Edge-only AP (paper Table III): the metric restricted to grasps at ground-truth object boundaries.

The paper evaluates "the AP of object edge points solely based on the real values of the mask" but
gives no distance. The choice made here, documented and switchable:

* boundary pixels are those of the ground-truth label image (GraspNet ``label/NNNN.png``) whose
  4-neighbour has a different label, where at least one of the two is an object (object/background
  and object/object contours; the background's own image border is not an edge);
* a grasp is an *edge grasp* when its centre projects (pinhole, the frame's intrinsics) within
  ``edge_px`` pixels (Euclidean distance transform) of a boundary pixel;
* only edge grasps enter the usual per-frame pipeline (NMS, top-k, checks, precision@k), so edge AP
  answers "how good are the grasps a method proposes at object edges".

The default distance, :data:`EDGE_PX` = 10 px at GraspNet's 1280×720, is about 7 mm at 0.65 m for the
RealSense (fx ≈ 927 px) — roughly the gripper's finger width.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from edgegrasp.errors import InputError
from edgegrasp.geometry.camera import CameraIntrinsics, points_to_pixels
from edgegrasp.utils.config import check_bounds

EDGE_PX = 10.0
"""Default edge band half-width, pixels (see the module docstring)."""
BACKGROUND_LABEL = 0
"""Label value of background pixels in GraspNet label images (object id k is stored as k + 1)."""


def check_edge_px(edge_px: float, name: str = "edge_px") -> None:
    """The edge band's check, wherever a config or a call takes one: a number of pixels ≥ 0.

    Raises:
        ConfigError: ``edge_px`` is negative, NaN or not a number (the message names ``name``).
    """
    check_bounds(name, edge_px, ge=0)


def boundary_pixels(label: np.ndarray) -> np.ndarray:
    """Object contour pixels of a label image.

    Args:
        label: (H, W) int segmentation, 0 = background, k = object id k − 1.
    Returns:
        (H, W) bool: a 4-neighbour differs and at least one of the two pixels is an object.
    """
    lab = np.asarray(label)
    if lab.ndim != 2:
        raise InputError(f"boundary_pixels: expected an (H, W) label image, got shape {lab.shape}")
    edge = np.zeros(lab.shape, dtype=bool)
    for axis in (0, 1):  # vertical and horizontal neighbour pairs
        a = np.take(lab, np.arange(lab.shape[axis] - 1), axis=axis)
        b = np.take(lab, np.arange(1, lab.shape[axis]), axis=axis)
        pair = (a != b) & ((a != BACKGROUND_LABEL) | (b != BACKGROUND_LABEL))
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        edge[tuple(lo)] |= pair
        edge[tuple(hi)] |= pair
    return edge


def boundary_distance(label: np.ndarray) -> np.ndarray:
    """(H, W) float32 distance, in pixels, from every pixel to the nearest boundary pixel (inf if none)."""
    edge = boundary_pixels(label)
    if not edge.any():
        return np.full(edge.shape, np.inf, dtype=np.float32)
    return distance_transform_edt(~edge).astype(np.float32)


def edge_grasp_mask(
    translations: np.ndarray, intrinsics: CameraIntrinsics, label: np.ndarray, edge_px: float = EDGE_PX
) -> np.ndarray:
    """Which grasp centres project within ``edge_px`` pixels of a ground-truth object boundary.

    Args:
        translations: (N, 3) grasp centres, metres, camera frame.
        intrinsics: the frame's camera (its size must match ``label``).
        label: (H, W) ground-truth label image.
        edge_px: band half-width, pixels (≥ 0).
    Returns:
        (N,) bool; centres behind the camera or outside the image are not edge grasps.
    """
    check_edge_px(edge_px, "edge_grasp_mask: edge_px")
    intrinsics.check_image(np.shape(label), "label image")
    t = np.asarray(translations, dtype=np.float64).reshape(-1, 3)
    if len(t) == 0:
        return np.zeros(0, dtype=bool)
    dist = boundary_distance(label)
    uv = points_to_pixels(t, intrinsics)
    finite = np.isfinite(uv).all(axis=1)
    col = np.where(finite, np.round(uv[:, 0]), -1).astype(np.int64)
    row = np.where(finite, np.round(uv[:, 1]), -1).astype(np.int64)
    inside = (col >= 0) & (col < dist.shape[1]) & (row >= 0) & (row < dist.shape[0])
    out = np.zeros(len(t), dtype=bool)
    out[inside] = dist[row[inside], col[inside]] <= edge_px
    return out
