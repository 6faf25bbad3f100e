"""Model-free collision detection of grasps against a scene point cloud (reference D.7).

The scene cloud (e.g. the observed depth points, camera frame) is voxel-down-sampled; each grasp's
gripper is a set of boxes in the gripper frame (x approach, y closing, z height), with grasp depth
``d``, width ``w``, height ``h`` and the ``GripperSpec``'s ``finger_length`` L, ``finger_width`` F:

    fingers   x ∈ (d − L, d),                |y| ∈ (w/2, w/2 + F),  |z| < h/2
    bottom    x ∈ (d − L − F, d − L],        |y| < w/2 + F,         |z| < h/2
    approach  x ∈ (d − L − F − a, d − L − F], |y| < w/2 + F,        |z| < h/2   (a = approach_dist)
    inside    x ∈ (d − L, d),                |y| ≤ w/2,             |z| < h/2   (between the fingers)

``global_iou`` = scene points in fingers ∪ bottom ∪ approach box, divided by the boxes' volume in
voxels; a grasp collides when it exceeds ``collision_thresh``. A safety ``clearance`` c (``detect``)
grows the boxes it counts points in — fingers, bottom and approach box c further out along y, the slab c
taller on both sides of z, the fingertips c further along x — while the ratio's volume stays the
gripper's own, so that c only ever adds collisions. A grasp is empty when the points
between the fingers, divided by that volume in voxels, are fewer than ``empty_thresh``. Because the
scene is voxelised, a ratio is "the fraction of the box's voxels that are occupied".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from edgegrasp.errors import InputError
from edgegrasp.geometry.downsample import voxel_downsample
from edgegrasp.geometry.neighbours import radius_pairs_unordered
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec

COLLISION_VOXEL_SIZE = 0.01
"""Scene down-sampling voxel, metres (GSNet / graspnet-baseline test time: 0.01)."""
COLLISION_THRESH = 0.01
"""Largest occupied fraction of the gripper's voxels that still counts as collision-free (GSNet: 0.01)."""
EMPTY_THRESH = 0.01
"""Smallest occupied fraction of the voxels between the fingers for a non-empty grasp (GSNet: 0.01)."""
COLLISION_PAIR_BUDGET = 2_000_000
"""Largest number of (grasp, scene point) pairs examined at once (about 200 MB of temporaries)."""
_CROP_MARGIN = 1e-6
"""Extra crop radius, metres, so that rounding never drops a point lying on a box face."""


@dataclass(frozen=True)
class CollisionResult:
    """Per-grasp outcome of :meth:`ModelFreeCollisionDetector.detect`.

    Attributes:
        collision: (N,) bool, ``global_iou > collision_thresh``.
        empty: (N,) bool, too few scene points between the fingers.
        global_iou: (N,) float64, occupied fraction of the gripper's (fingers, bottom, approach) voxels.
    """

    collision: np.ndarray
    empty: np.ndarray
    global_iou: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: neither colliding nor empty."""
        return ~self.collision & ~self.empty


class ModelFreeCollisionDetector:
    """Collision and emptiness checks of grasps against one scene cloud.

    Args:
        scene_points: (M, 3) float, metres, the frame of the grasps to check (normally the camera's).
        voxel_size: down-sampling voxel edge, metres; also the unit of the volume ratios.
        gripper: box dimensions of the gripper.
    """

    def __init__(
        self,
        scene_points: np.ndarray,
        voxel_size: float = COLLISION_VOXEL_SIZE,
        gripper: GripperSpec = GRASPNET_GRIPPER,
    ) -> None:
        if not (np.isfinite(voxel_size) and voxel_size > 0):
            raise InputError(f"ModelFreeCollisionDetector: voxel_size must be > 0 m, got {voxel_size}")
        p = np.asarray(scene_points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"ModelFreeCollisionDetector: expected (M, 3) scene points, got {p.shape}")
        if not np.isfinite(p).all():
            raise InputError("ModelFreeCollisionDetector: scene points contain NaN or inf")
        self.voxel_size = float(voxel_size)
        self.gripper = gripper
        self.points = voxel_downsample(p, self.voxel_size)  # (M', 3) float64
        self._tree = cKDTree(self.points)

    def detect(
        self,
        grasps: GraspSet,
        approach_dist: float | None = None,
        collision_thresh: float = COLLISION_THRESH,
        empty_thresh: float = EMPTY_THRESH,
        workers: int = 1,
        clearance: float = 0.0,
    ) -> CollisionResult:
        """Check every grasp.

        Args:
            grasps: N grasps in the scene cloud's frame.
            approach_dist: length of the approach box behind the bottom, metres (None: the gripper's).
            collision_thresh: see :data:`COLLISION_THRESH`.
            empty_thresh: see :data:`EMPTY_THRESH`.
            workers: threads of the KD-tree queries (-1 = all cores); the result does not depend on it.
            clearance: safety margin around the gripper's boxes, metres (module docstring; 0: GSNet's).
        Returns:
            CollisionResult with (N,) arrays.
        """
        a = self.gripper.approach_dist if approach_dist is None else float(approach_dist)
        for name, value in (
            ("clearance", clearance),
            ("approach_dist", a),
            ("collision_thresh", collision_thresh),
            ("empty_thresh", empty_thresh),
        ):
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"ModelFreeCollisionDetector.detect: {name} must be ≥ 0, got {value}")
        n = len(grasps)
        hits = np.zeros(n)  # points in fingers ∪ bottom ∪ approach box
        inner = np.zeros(n)  # points between the fingers
        centres, radii = self._crop_spheres(grasps, a, clearance)
        counts = (self._tree.query_ball_point(centres, radii, return_length=True, workers=workers) if n
                  else np.zeros(0, int))
        for chunk in _chunks(np.asarray(counts), COLLISION_PAIR_BUDGET):
            g_local, idx = radius_pairs_unordered(self._tree, centres[chunk], radii[chunk])
            g, in_parts, in_between, _y = self._classify(
                grasps, chunk[g_local], self.points[idx], a, clearance
            )
            hits += np.bincount(g, weights=in_parts, minlength=n)
            inner += np.bincount(g, weights=in_between, minlength=n)
        part_volume, inner_volume = self._volumes_in_voxels(grasps, a)
        global_iou = np.divide(hits, part_volume, out=np.zeros(n), where=part_volume > 0)
        inner_ratio = np.divide(inner, inner_volume, out=np.zeros(n), where=inner_volume > 0)
        return CollisionResult(
            collision=global_iou > collision_thresh, empty=inner_ratio < empty_thresh, global_iou=global_iou
        )

    def between_fingers_extent(self, grasps: GraspSet, workers: int = 1) -> np.ndarray:
        """Per grasp, the farthest scene point between its fingers from the grasp's centre plane, along
        the closing axis: max |y| over the points inside the finger length and the height slab with
        |y| ≤ width / 2 (0 where none): what a narrower opening must still clear.

        Args:
            grasps: N grasps in the scene cloud's frame.
        Returns:
            (N,) half-extents, metres (voxel-downsampled points: good to about a voxel).
        """
        n = len(grasps)
        extent = np.zeros(n)
        if n == 0:
            return extent
        centres, radii = self._crop_spheres(grasps, 0.0)
        counts = self._tree.query_ball_point(centres, radii, return_length=True, workers=workers)
        for chunk in _chunks(np.asarray(counts), COLLISION_PAIR_BUDGET):
            g_local, idx = radius_pairs_unordered(self._tree, centres[chunk], radii[chunk])
            g, _parts, between, y = self._classify(grasps, chunk[g_local], self.points[idx], 0.0)
            np.maximum.at(extent, g[between], y[between])
        return extent

    # ------------------------------------------------------------------ geometry
    def _crop_spheres(
        self, grasps: GraspSet, approach_dist: float, clearance: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per grasp, the sphere around all its boxes (grown by ``clearance``): (N, 3) centres (metres,
        scene frame), (N,) radii."""
        g = self.gripper
        x_hi = grasps.depths + clearance
        x_lo = grasps.depths - g.finger_length - g.finger_width - approach_dist
        half_y = grasps.widths / 2 + g.finger_width + clearance
        half_z = grasps.heights / 2 + clearance
        centres = grasps.translations + grasps.approaches * ((x_lo + x_hi) / 2)[:, None]
        radii = np.sqrt(((x_hi - x_lo) / 2) ** 2 + half_y**2 + half_z**2) + _CROP_MARGIN
        return centres, radii

    def _classify(
        self,
        grasps: GraspSet,
        g: np.ndarray,
        points: np.ndarray,
        approach_dist: float,
        clearance: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Which (grasp ``g``, scene point) pairs lie in a gripper part (grown by ``clearance``, m), or
        between the fingers.

        Args:
            g: (P,) grasp indices; points: (P, 3) scene points, metres, scene frame.
        Returns:
            (P',) grasp indices of the pairs inside the gripper's height slab, two (P',) bool masks:
            in fingers ∪ bottom ∪ approach box, and between the fingers; and (P',) |y|, m, each point's
            distance from the grasp's centre plane along the closing axis.
        """
        spec = self.gripper
        diff = points - grasps.translations[g]  # (P, 3)
        # the 2 cm height slab is the tightest test: apply it first, then compute x, y for the rest
        z = np.abs(np.einsum("pk,pk->p", diff, grasps.rotations[g, :, 2]))
        in_height = z < grasps.heights[g] / 2 + clearance
        g, diff, z = g[in_height], diff[in_height], z[in_height]
        x = np.einsum("pk,pk->p", diff, grasps.rotations[g, :, 0])  # along the approach axis
        y = np.abs(np.einsum("pk,pk->p", diff, grasps.rotations[g, :, 1]))  # along the closing axis
        d, half_w = grasps.depths[g], grasps.widths[g] / 2
        bottom_front = d - spec.finger_length  # the bottom plate's face towards the fingertips
        approach_front = bottom_front - spec.finger_width
        within_outer = y < half_w + spec.finger_width + clearance
        fingers = (x > bottom_front) & (x < d + clearance) & within_outer & (y > half_w)
        bottom = (x <= bottom_front) & (x > approach_front) & within_outer
        approach = (x <= approach_front) & (x > approach_front - approach_dist) & within_outer
        # between the fingers: the gripper's own slab and length, whatever the clearance
        between = (x > bottom_front) & (x < d) & (y <= half_w) & (z < grasps.heights[g] / 2)
        return g, fingers | bottom | approach, between, y

    def _volumes_in_voxels(self, grasps: GraspSet, approach_dist: float) -> tuple[np.ndarray, np.ndarray]:
        """(N,) volumes in voxels: fingers + bottom + approach box, and the space between the fingers."""
        g = self.gripper
        h, w = grasps.heights, grasps.widths
        outer_w = w + 2 * g.finger_width
        fingers = 2 * h * g.finger_length * g.finger_width
        bottom = h * outer_w * g.finger_width
        approach = h * outer_w * approach_dist
        voxel = self.voxel_size**3
        return (fingers + bottom + approach) / voxel, h * g.finger_length * w / voxel


def _chunks(counts: np.ndarray, budget: int) -> list[np.ndarray]:
    """Split ``range(len(counts))`` into consecutive index arrays whose ``counts`` sum to ≤ ``budget``.

    A single item above the budget gets a chunk of its own.
    """
    if counts.size == 0:
        return []
    ends = np.cumsum(counts)
    chunks, start = [], 0
    while start < counts.size:
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + budget, side="right")), start + 1)
        chunks.append(np.arange(start, stop))
        start = stop
    return chunks
