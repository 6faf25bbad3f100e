"""GraspNet's workspace mask (reference A.5, GSNet / graspnet-baseline ``get_workspace_mask``).

The organised cloud is moved into the table frame, the axis-aligned box of the foreground (label > 0)
points is grown by ``WORKSPACE_MARGIN_M`` on every side, and a pixel is kept when its point lies strictly
inside that box and it has a depth reading.

One deliberate difference: the box is built from foreground pixels *with* a depth reading. The original
also takes foreground pixels with depth 0, whose (0, 0, 0) point is the camera centre, and so can stretch
the box up to the camera.
"""

from __future__ import annotations

import numpy as np

from edgegrasp.errors import InputError

WORKSPACE_MARGIN_M = 0.02
"""Growth of the foreground box on every side, metres (GSNet's ``outlier = 0.02``)."""


def workspace_mask(
    points_cam: np.ndarray, label: np.ndarray, camera_to_table: np.ndarray, margin: float = WORKSPACE_MARGIN_M
) -> np.ndarray:
    """Workspace mask of one frame.

    Args:
        points_cam: (H, W, 3) organised points, metres, camera frame; depth 0 gives z = 0.
        label: (H, W) int segmentation, 0 = background.
        camera_to_table: (4, 4) camera → table transform (``cam0_wrt_table @ camera_poses[ann]``).
        margin: box growth, metres.
    Returns:
        (H, W) bool; all False when no foreground pixel has depth.
    """
    pts = np.asarray(points_cam, dtype=np.float64)
    seg = np.asarray(label)
    if pts.ndim != 3 or pts.shape[2] != 3 or seg.shape != pts.shape[:2]:
        raise InputError(
            f"workspace_mask: points (H, W, 3) and label (H, W) expected, got {pts.shape}, {seg.shape}"
        )
    t = np.asarray(camera_to_table, dtype=np.float64)
    has_depth = pts[..., 2] > 0
    table = pts @ t[:3, :3].T + t[:3, 3]  # (H, W, 3), table frame
    foreground = table[(seg > 0) & has_depth]
    if foreground.shape[0] == 0:
        return np.zeros(seg.shape, dtype=bool)
    low = foreground.min(axis=0) - margin
    high = foreground.max(axis=0) + margin
    inside = np.all((table > low) & (table < high), axis=-1)
    return inside & has_depth
