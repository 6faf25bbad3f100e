"""Collision and empty-grasp tests of the evaluator's box gripper against ground-truth scene points.

Gripper frame (reference B.2): x approach, y closing, z height; origin = grasp centre. With width
``w``, depth ``d`` and the evaluator's gripper (``height`` h, ``base_depth`` b, ``finger_width`` f):

* fingers: ``-b < x < d``, ``w/2 < |y| < w/2 + f``, ``|z| < h/2``;
* palm:    ``-b - f < x < -b``, ``|y| < w/2 + f``, ``|z| < h/2``;
* inside:  ``-b < x < d``, ``|y| ≤ w/2``, ``|z| < h/2`` (the points the fingers would close on).

A grasp collides when any scene point (posed model points + table) lies in a finger or the palm; it
is empty when fewer than ``empty_points_thresh`` scene points lie inside (graspnetAPI
``collision_detection``, whose strict / non-strict inequalities are kept). The evaluator uses these
fixed boxes whatever a grasp's ``height`` column says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edgegrasp.eval.protocol import EMPTY_POINTS_THRESH, SCENE_CROP_MARGIN
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec

POINT_CHUNK = 4_000_000
"""Largest (grasps × points) block transformed at once, to bound memory (~100 MB of float64)."""


@dataclass(frozen=True)
class GripperCheck:
    """Per-grasp outcome of the box tests.

    Attributes:
        collision: (K,) bool, a scene point is inside a finger or the palm.
        empty: (K,) bool, fewer than the threshold of scene points between the fingers.
        inner_points: (K,) int64, scene points between the fingers.
    """

    collision: np.ndarray
    empty: np.ndarray
    inner_points: np.ndarray

    @property
    def failed(self) -> np.ndarray:
        """(K,) bool: collided or empty — graspnetAPI's ``collision_mask``."""
        return self.collision | self.empty


def crop_box(reference: np.ndarray, margin: float = SCENE_CROP_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the axis-aligned box of ``reference`` (R, 3) grown by ``margin`` metres."""
    return reference.min(axis=0) - margin, reference.max(axis=0) + margin


def points_in_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The (M', 3) points strictly inside ``lo < p < hi`` (graspnetAPI's workspace crop)."""
    return points[np.all((points > lo) & (points < hi), axis=1)]


def crop_to_box(points: np.ndarray, reference: np.ndarray, margin: float = SCENE_CROP_MARGIN) -> np.ndarray:
    """Scene points strictly inside the axis-aligned box of ``reference`` grown by ``margin``.

    Args:
        points: (M, 3) scene points, metres, camera frame.
        reference: (R, 3) the assigned object's posed model points, same frame.
        margin: box growth on every side, metres.
    Returns:
        (M', 3) the cropped points.
    """
    return points_in_box(points, *crop_box(reference, margin))


def gripper_box_checks(
    rotations: np.ndarray,
    translations: np.ndarray,
    widths: np.ndarray,
    depths: np.ndarray,
    scene_points: np.ndarray,
    gripper: GripperSpec = GRASPNET_GRIPPER,
    empty_points_thresh: int = EMPTY_POINTS_THRESH,
) -> GripperCheck:
    """Collision and emptiness of K grasps against one point set (vectorised over grasps and points).

    Args:
        rotations: (K, 3, 3) gripper axes as columns (approach, closing, height), camera frame.
        translations: (K, 3) grasp centres, metres, camera frame.
        widths: (K,) opening widths, metres.
        depths: (K,) approach depths, metres (fingertips at ``t + depth · approach``).
        scene_points: (M, 3) points that must not enter the gripper, metres, camera frame.
        gripper: box dimensions (``height``, ``base_depth``, ``finger_width``).
        empty_points_thresh: fewer inside points than this = empty.
    Returns:
        :class:`GripperCheck` with (K,) arrays.
    """
    k = len(translations)
    collision = np.zeros(k, dtype=bool)
    inner = np.zeros(k, dtype=np.int64)
    if k and len(scene_points):
        step = max(1, POINT_CHUNK // max(1, len(scene_points)))
        for start in range(0, k, step):  # chunks of grasps only bound memory; each chunk is vectorised
            sl = slice(start, start + step)
            c, n = _box_counts(rotations[sl], translations[sl], widths[sl], depths[sl], scene_points, gripper)
            collision[sl], inner[sl] = c, n
    return GripperCheck(collision=collision, empty=inner < empty_points_thresh, inner_points=inner)


def _box_counts(
    rotations: np.ndarray,
    translations: np.ndarray,
    widths: np.ndarray,
    depths: np.ndarray,
    points: np.ndarray,
    gripper: GripperSpec,
) -> tuple[np.ndarray, np.ndarray]:
    """(K,) collision flags and (K,) inside-point counts for one chunk of grasps."""
    # p_local = (p - t) R  for every grasp and point (batched BLAS matmul): (K, M, 3) gripper frame
    local = np.matmul(points[None] - translations[:, None], rotations)
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    half_w = 0.5 * widths[:, None]
    outer_w = half_w + gripper.finger_width
    in_height = np.abs(z) < 0.5 * gripper.height  # graspnetAPI: -h/2 < z < h/2
    along_fingers = (x > -gripper.base_depth) & (x < depths[:, None])
    in_palm_x = (x > -(gripper.base_depth + gripper.finger_width)) & (x < -gripper.base_depth)
    left = (y > -outer_w) & (y < -half_w)
    right = (y < outer_w) & (y > half_w)
    in_span = (y > -outer_w) & (y < outer_w)
    fingers = in_height & along_fingers & (left | right)
    palm = in_height & in_palm_x & in_span
    inside = in_height & along_fingers & (y >= -half_w) & (y <= half_w)
    return np.any(fingers | palm, axis=1), inside.sum(axis=1)
