"""Grasps lifted clear of the supporting plane: what a robot that knows its table (or sees it) does with a
grasp whose fingertips would reach below it.

A grasp's fingertips sit at ``t + d · a`` (``GraspSet.depths`` d, approach a). On a flat object — a
domino, a ring lying on the table — the model's depth bins (1–4 cm) put the tips into the table, and a
collision check drops the grasp (docs/simgrasp.md, "Grasps lifted clear of the table"). Lifting such a
grasp is a change of depth alone: the gripper keeps its orientation, centre and width and moves back
along its approach until its lowest point lies ``margin`` above the plane. Lowering the depth by δ raises
every point of the gripper by δ · (−n·a) (n the plane's upward unit normal), so the new depth is

    d' = d − (margin − lowest) / (−n·a)      where lowest < margin and −n·a > 0,

−inf where the approach does not point down (no depth lifts it). :func:`clearing_depths` is that step
for any gripper model; :func:`lift_clear_of_plane` applies it with the collision detector's boxes
(``grasp.collision``: fingers ``x ∈ (d − L, d)``, ``|y| ∈ (w/2, w/2 + F)``, palm ``x ∈ (d − L − F, d − L]``,
``|y| < w/2 + F``, all ``|z| < h/2``), whose lowest point above the plane is, in closed form,

    height(t) + min(d · n·a, (d − L − F) · n·a) − (w/2 + F) · |n·c| − h/2 · |n·h|.

The simulator's episode applies the same step to its physical gripper's corners (``sim.gripper``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GripperSpec

LIFT_MIN_DEPTH = 0.002
"""Shallowest depth a lift gives a grasp, m: its fingers still reach 2 mm beyond the grasp centre (a seed
on the top of a 1 cm domino: 4 mm of its side between the fingers, the tips 6 mm above the table); a
grasp that would need less is left as it was (its collision check still sees it)."""


def clearing_depths(depths: np.ndarray, lowest: np.ndarray, rise_per_depth: np.ndarray,
                    margin: float) -> np.ndarray:
    """(N,) m: the depths that put each gripper's ``lowest`` point (its height above the plane now, m)
    ``margin`` m above the plane, where it is lower; the others unchanged. ``rise_per_depth`` (N,): how
    far the gripper rises per metre less depth (−n·a); where it is ≤ 0, −inf (no depth lifts it)."""
    deficit = margin - np.asarray(lowest, np.float64)
    rise = np.asarray(rise_per_depth, np.float64)
    shallower = np.divide(np.maximum(deficit, 0.0), rise, out=np.full(len(deficit), np.inf), where=rise > 0)
    return np.asarray(depths, np.float64) - np.where(deficit > 0, shallower, 0.0)


def with_cleared_depths(grasps: GraspSet, depths: np.ndarray, min_depth: float = LIFT_MIN_DEPTH) -> GraspSet:
    """``grasps`` with each depth replaced by its :func:`clearing_depths` value ``depths`` where that is
    shallower and at least ``min_depth`` (a grasp needing less keeps its depth: its collision check still
    sees it); ``grasps`` itself where none changes."""
    lift = (depths < grasps.depths) & (depths >= min_depth)
    return replace(grasps, depths=np.where(lift, depths, grasps.depths)) if lift.any() else grasps


def lowest_box_height(grasps: GraspSet, normal: np.ndarray, offset: float,
                      gripper: GripperSpec) -> np.ndarray:
    """(N,) m: the height above the plane ``p · normal + offset`` (same frame as the grasps, ``normal``
    unit and pointing up) of the lowest point of each grasp's fingers and palm (the collision detector's
    boxes, module docstring)."""
    n = np.asarray(normal, np.float64)
    r = grasps.rotations  # (N, 3, 3): columns approach, closing, height
    n_a, n_c, n_h = (r[:, :, k] @ n for k in range(3))
    back = grasps.depths - gripper.finger_length - gripper.finger_width
    along = np.minimum(grasps.depths * n_a, back * n_a)
    side = (grasps.widths / 2 + gripper.finger_width) * np.abs(n_c) + grasps.heights / 2 * np.abs(n_h)
    return grasps.translations @ n + offset + along - side


def lift_clear_of_plane(grasps: GraspSet, normal: np.ndarray, offset: float, gripper: GripperSpec,
                        margin: float, min_depth: float = LIFT_MIN_DEPTH) -> GraspSet:
    """The grasps, each whose fingers or palm (``gripper``'s collision boxes at the grasp's width) would come
    closer than ``margin`` (m) to the plane given the shallower depth that keeps them ``margin`` above it,
    where that depth is at least ``min_depth``; the others as they are.

    Args:
        grasps: N grasps, m, in the plane's frame (the camera frame for a plane fitted to the cloud).
        normal, offset: the plane ``p · normal + offset = 0``; ``normal`` (3,) unit, pointing to the side
            the gripper comes from (``geometry.support_plane.Plane`` faces the camera).
    """
    if not (np.isfinite(margin) and margin >= 0):
        raise InputError(f"lift_clear_of_plane: margin must be a finite number ≥ 0 m, got {margin!r}")
    if len(grasps) == 0:
        return grasps
    n = np.asarray(normal, np.float64)
    lowest = lowest_box_height(grasps, n, offset, gripper)
    depths = clearing_depths(grasps.depths, lowest, -(grasps.rotations[:, :, 0] @ n), margin)
    return with_cleared_depths(grasps, depths, min_depth)
