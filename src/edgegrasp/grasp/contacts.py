"""Where the fingers would touch the observed surface, and how squarely (what a robot knows: one cloud).

A parallel-jaw grasp holds by friction at two contacts; where the surface normal at a contact leans away
from the closing axis, squeezing wedges the object out of the grasp instead of pinching it (the
friction-cone test of the labels, ``labels/antipodal.py``, on the object's mesh). On a single view only
the visible surface is known, so this measures it there: for each grasp, the observed points between the
fingers (the gripper's height slab, the finger length, ``|y| ≤ w/2``) are split by side of the closing
axis; on each side the points within :data:`CONTACT_BAND` of the outermost one are where that finger
lands first, and the side's angle is the smallest angle between their outward normals and the direction
towards that finger (0° = a face square to the closing axis; NaN = nothing observed on that side).

Normals: principal axes of each point's :data:`NORMAL_NEIGHBOURS` nearest neighbours in the
voxel-down-sampled cloud, turned towards the camera (the cloud's origin), as PCL and Open3D estimate them.

With the camera pose (the table plane, z = 0 of the world, is what a calibrated robot knows), the cloud is
also segmented as on a table top: points above :data:`TABLE_CLEARANCE` are linked into Euclidean
clusters (:data:`CLUSTER_RADIUS`); table points are never contacts, and :meth:`ObservedContacts.measure`
counts the clusters between each grasp's fingers (two or more: the grasp closes on more than one
object, or on one object and a neighbour's face).

:func:`squared_to_contacts` turns grasps about their approach axis to where the observed contact is most
square (a refinement of the network's 15° in-plane angle bins by what the cloud shows).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from edgegrasp.errors import InputError
from edgegrasp.geometry.clusters import euclidean_clusters
from edgegrasp.geometry.downsample import voxel_downsample
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec

CONTACT_VOXEL_SIZE = 0.004
"""Down-sampling voxel of the cloud whose contacts are measured, m (a few points per finger pad)."""
NORMAL_NEIGHBOURS = 12
"""Neighbours of the PCA normal (about a 1 cm patch at the contact voxel)."""
CONTACT_BAND = 0.004
"""Points within this of a side's outermost point between the fingers are its contact candidates, m."""
TABLE_CLEARANCE = 0.005
"""Points less than this above the table plane are the table, m."""
CLUSTER_RADIUS = 0.008
"""Linking radius of the table-top clusters, m (two down-sampling voxels)."""
MIN_CLUSTER_POINTS = 3
"""A cluster counts as between the fingers with at least this many of its points there."""


@dataclass(frozen=True)
class ContactMeasure:
    """Per-grasp observations of :meth:`ObservedContacts.measure`.

    Attributes:
        angles: (N, 2) degrees, the contact angle on the +y and the −y side; NaN where nothing observed.
        clusters: (N,) int, table-top clusters with ≥ ``MIN_CLUSTER_POINTS`` points between the fingers
            (0 without a camera pose, or when nothing is observed there).
        points: (N,) int, observed (down-sampled) points between the fingers, the table's excluded.
        span: (N,) m, how far those points spread along the closing axis (0 where fewer than two).
    """

    angles: np.ndarray
    clusters: np.ndarray
    points: np.ndarray | None = None
    span: np.ndarray | None = None


def world_height(points: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """(M,) m: the height above the table plane (world z = 0 of the (4, 4) camera → world
    ``camera_pose``, z up) of (M, 3) camera-frame points (m)."""
    pose = np.asarray(camera_pose, np.float64)
    return np.asarray(points, np.float64) @ pose[2, :3] + pose[2, 3]


def above_table(points: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """(M,) bool: which (M, 3) camera-frame points (m) lie at least :data:`TABLE_CLEARANCE` above the table
    plane, world z = 0 of the (4, 4) camera → world ``camera_pose`` (z up)."""
    return world_height(points, camera_pose) >= TABLE_CLEARANCE


def estimate_normals(points: np.ndarray, neighbours: int = NORMAL_NEIGHBOURS,
                     at: np.ndarray | None = None, tree: cKDTree | None = None) -> np.ndarray:
    """(M, 3) unit normals of (M, 3) camera-frame points (m): the smallest principal axis of each point's
    ``neighbours`` nearest points, turned towards the camera at the origin; (0, 0, 0) where M ≤ 2.
    ``at``: (M,) bool, estimate only these points' normals (neighbours still from all points); the
    others are (0, 0, 0). ``tree``: a KD-tree over ``points`` already built (built here otherwise)."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"estimate_normals: expected (M, 3) points, got {p.shape}")
    normals = np.zeros_like(p)
    if len(p) < 3:
        return normals
    query = p if at is None else p[at]
    k = min(neighbours, len(p))
    _, idx = (cKDTree(p) if tree is None else tree).query(query, k=k)
    patch = p[idx] - p[idx].mean(axis=1, keepdims=True)  # (Q, k, 3)
    _, vectors = np.linalg.eigh(np.einsum("mki,mkj->mij", patch, patch))
    estimated = vectors[:, :, 0]  # eigenvalues ascending: the smallest axis
    flip = np.einsum("mi,mi->m", estimated, query) > 0  # pointing away from the camera
    estimated[flip] *= -1
    normals[slice(None) if at is None else at] = estimated
    return normals


class ObservedContacts:
    """The observed cloud, down-sampled, with its normals, ready to measure grasps against.

    Args:
        scene_points: (M, 3) camera-frame points, m (the grasps' frame).
        voxel_size: down-sampling voxel, m.
        gripper: finger length of the gripper (the span of the fingers along the approach).
        camera_pose: (4, 4) camera → world with the table at world z = 0 (z up), or None (no table-top
            segmentation).
    """

    def __init__(self, scene_points: np.ndarray, voxel_size: float = CONTACT_VOXEL_SIZE,
                 gripper: GripperSpec = GRASPNET_GRIPPER, camera_pose: np.ndarray | None = None) -> None:
        p = np.asarray(scene_points, np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"ObservedContacts: expected (M, 3) scene points, got {p.shape}")
        if not np.isfinite(p).all():
            raise InputError("ObservedContacts: scene points contain NaN or inf")
        self.points = voxel_downsample(p, voxel_size) if len(p) else p
        self.gripper = gripper
        self._tree = cKDTree(self.points) if len(self.points) else None
        self.labels = None  # (M',) table-top cluster per point, −1 = the table
        above = None
        if camera_pose is not None:
            self.labels = np.full(len(self.points), -1, np.int64)
            above = above_table(self.points, camera_pose)
            self.labels[above] = euclidean_clusters(self.points[above], CLUSTER_RADIUS)
        # the table is never a contact: its normals (most of the cloud) are not estimated
        self.normals = estimate_normals(self.points, at=above, tree=self._tree)

    def between_fingers(self, grasps: GraspSet):
        """Per grasp, ``(near, local, inside)``: the indices (K,) of the down-sampled points near it, those
        points in its gripper frame ((K, 3) m: x along the approach, y along the closing axis, z the
        height), and (K,) bool which lie between its fingers (the height slab, the finger length before
        the depth, ``|y| ≤ w/2``; never the table's, with a camera pose). ``(None, None, None)`` where no
        point is near. A generator, one grasp at a time."""
        if self._tree is None or len(grasps) == 0:
            return
        length = self.gripper.finger_length
        centres = grasps.translations + grasps.approaches * (grasps.depths - length / 2)[:, None]
        radii = np.sqrt((length / 2) ** 2 + (grasps.widths / 2) ** 2 + (grasps.heights / 2) ** 2) + 1e-6
        for i, near in enumerate(self._tree.query_ball_point(centres, radii)):
            if not near:
                yield None, None, None
                continue
            near = np.asarray(near)
            local = (self.points[near] - grasps.translations[i]) @ grasps.rotations[i]  # (K, 3) x, y, z
            x, y, z = local.T
            inside = ((x > grasps.depths[i] - length) & (x < grasps.depths[i])
                      & (np.abs(y) <= grasps.widths[i] / 2) & (np.abs(z) < grasps.heights[i] / 2))
            if self.labels is not None:
                inside &= self.labels[near] >= 0  # the table is never a contact
            yield near, local, inside

    def angles(self, grasps: GraspSet, band: float = CONTACT_BAND) -> np.ndarray:
        """(N, 2) degrees: :meth:`measure`'s angles."""
        return self.measure(grasps, band).angles

    def measure(self, grasps: GraspSet, band: float = CONTACT_BAND) -> ContactMeasure:
        """Per grasp, the contact angle on its +y and on its −y side (module docstring; NaN where no
        observed point lies between the fingers on that side) and the clusters between its fingers."""
        out = np.full((len(grasps), 2), np.nan)
        clusters = np.zeros(len(grasps), np.int64)
        counts = np.zeros(len(grasps), np.int64)
        span = np.zeros(len(grasps))
        if self._tree is None or len(grasps) == 0:
            return ContactMeasure(out, clusters, counts, span)
        for i, (near, local, inside) in enumerate(self.between_fingers(grasps)):
            if near is None:
                continue
            y = local[:, 1]
            if self.labels is not None:
                _, sizes = np.unique(self.labels[near][inside], return_counts=True)
                clusters[i] = int(np.sum(sizes >= MIN_CLUSTER_POINTS))
            counts[i] = int(inside.sum())
            if counts[i] >= 2:
                span[i] = float(y[inside].max() - y[inside].min())
            normal_y = self.normals[near] @ grasps.rotations[i][:, 1]  # (K,) along the closing axis
            for column, side in enumerate((1.0, -1.0)):
                on_side = inside & (side * y > 0)
                if not on_side.any():
                    continue
                reach = side * y[on_side]
                contact = reach >= reach.max() - band
                cos = np.clip(side * normal_y[on_side][contact], -1.0, 1.0)
                out[i, column] = float(np.degrees(np.arccos(cos.max())))
        return ContactMeasure(out, clusters, counts, span)


SQUARE_STEP_DEG = 5.0
"""Step of the in-plane turns that ``square_within_deg`` tries, degrees (a third of the 15° angle bins)."""


def squared_to_contacts(grasps: GraspSet, contacts: ObservedContacts, within_deg: float,
                        step_deg: float = SQUARE_STEP_DEG) -> GraspSet:
    """The grasps, each turned about its approach axis by the multiple of ``step_deg`` within
    ± ``within_deg`` whose squarer observed contact (the smaller side angle of
    :meth:`ObservedContacts.measure`) is smallest; ties and grasps with no observed contact at any turn
    keep the smaller turn (0 first). Centres, widths and depths are kept."""
    k = int(np.floor(within_deg / step_deg + 1e-9))
    turns = sorted((np.radians(step_deg * j) for j in range(-k, k + 1)), key=abs)  # 0 first
    best_angle = np.full(len(grasps), np.inf)
    best = grasps.rotations.copy()
    for t in turns:
        c, s = np.cos(t), np.sin(t)
        turned = grasps.rotations @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # about local x
        angles = contacts.measure(replace(grasps, rotations=turned)).angles
        squarer = np.fmin(angles[:, 0], angles[:, 1])  # NaN: nothing observed
        better = np.nan_to_num(squarer, nan=np.inf) < best_angle
        best[better], best_angle[better] = turned[better], squarer[better]
    return replace(grasps, rotations=best)
