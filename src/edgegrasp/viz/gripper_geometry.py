"""Gripper shapes for drawing, in the gripper frame (x approach, y closing, z height), metres.

Drawn like graspnetAPI's gripper picture: two fingers from the palm to the fingertips (``x`` from
``-base_depth`` to ``depth``), a palm plate behind them and a stem towards the arm.
"""

from __future__ import annotations

import numpy as np

from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec

STEM_LENGTH = 0.04
"""Length of the drawn stem behind the palm, m (drawing only)."""

_BOX_CORNERS = np.array(
    [[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)], dtype=np.float64
)  # (8, 3) unit-cube corners, lexicographic in (x, y, z)


def gripper_boxes(grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER) -> np.ndarray:
    """Axis-aligned boxes of the drawn gripper, posed in the grasps' frame.

    Returns:
        (N, 4, 8, 3) float64 box corners (left finger, right finger, palm, stem), same frame and units
        as the grasps; corner order is the unit cube's lexicographic (x, y, z) order.
    """
    n = len(grasps)
    half_w = grasps.widths / 2.0
    fw, h, base = gripper.finger_width, gripper.height, gripper.base_depth
    x_palm = -base - fw
    lo = np.zeros((n, 4, 3))
    hi = np.zeros((n, 4, 3))
    # left finger (negative y), right finger (positive y)
    lo[:, 0] = np.stack([np.full(n, -base), -half_w - fw, np.full(n, -h / 2)], 1)
    hi[:, 0] = np.stack([grasps.depths, -half_w, np.full(n, h / 2)], 1)
    lo[:, 1] = np.stack([np.full(n, -base), half_w, np.full(n, -h / 2)], 1)
    hi[:, 1] = np.stack([grasps.depths, half_w + fw, np.full(n, h / 2)], 1)
    # palm
    lo[:, 2] = np.stack([np.full(n, x_palm), -half_w - fw, np.full(n, -h / 2)], 1)
    hi[:, 2] = np.stack([np.full(n, -base), half_w + fw, np.full(n, h / 2)], 1)
    # stem
    lo[:, 3] = np.stack([np.full(n, x_palm - STEM_LENGTH), np.full(n, -fw / 2), np.full(n, -h / 2)], 1)
    hi[:, 3] = np.stack([np.full(n, x_palm), np.full(n, fw / 2), np.full(n, h / 2)], 1)
    local = lo[:, :, None, :] + (hi - lo)[:, :, None, :] * _BOX_CORNERS  # (N, 4, 8, 3)
    return np.einsum("nij,nbkj->nbki", grasps.rotations, local) + grasps.translations[:, None, None, :]


def gripper_skeleton(grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER) -> np.ndarray:
    """A 6-point polyline per grasp for 2D drawing: stem end, palm centre, and the U of the fingers.

    Returns:
        (N, 6, 3) float64 points: [stem end, palm centre, left tip, left base, right base, right tip];
        draw segments 0-1, 2-3, 3-4, 4-5.
    """
    n = len(grasps)
    half_w = grasps.widths / 2.0
    zeros = np.zeros(n)
    x_palm = np.full(n, -gripper.base_depth)
    local = np.stack(
        [
            np.stack([x_palm - STEM_LENGTH, zeros, zeros], 1),
            np.stack([x_palm, zeros, zeros], 1),
            np.stack([grasps.depths, -half_w, zeros], 1),
            np.stack([x_palm, -half_w, zeros], 1),
            np.stack([x_palm, half_w, zeros], 1),
            np.stack([grasps.depths, half_w, zeros], 1),
        ],
        axis=1,
    )  # (N, 6, 3)
    return np.einsum("nij,nkj->nki", grasps.rotations, local) + grasps.translations[:, None, :]
