"""Grasp selection by what a calibrated robot knows — gravity and the table (a camera pose), the one cloud
it observed — shared by the simulator's episode (``sim.episode``) and ``predict --rules recommended``.

The pieces, each a rule chosen on the simulator's tuning scenes (docs/simgrasp.md):

- the approach cone: grasps within ``max_approach_deg`` of straight down first
  (:func:`approach_from_down_deg`);
- the cloud check with a safety margin and the hidden space behind the observed points
  (:func:`cloud_collisions`; ``grasp.collision``, ``geometry.occlusion``);
- the stability model: of the collision-free grasps, the one most likely to hold first
  (:func:`stability_order`, ``grasp.stability``).

Frames and units: grasps and points in the camera frame (graspnetAPI's convention: ``R[:, 0]`` approach,
``R[:, 1]`` closing), metres, degrees. The camera pose is camera → world with world z up and the table
at world z = 0: the simulator knows it; on a real frame :func:`camera_pose_from_plane` makes one from the
fitted table plane (only its z row, the table's normal and height, is ever read).
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from edgegrasp.errors import InputError
from edgegrasp.geometry.occlusion import occluded_shell
from edgegrasp.grasp.collision import CollisionResult, ModelFreeCollisionDetector
from edgegrasp.grasp.contacts import ObservedContacts, above_table
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.grasp.stability import StabilityModel, shipped_stability_model_path, stability_features

RECOMMENDED_RULES = {"max_approach_deg": 20.0, "collision_clearance": 0.005, "occlusion_depth": 0.01,
                     "table_margin": 0.006, "lift_turn_within_deg": 20.0, "centre_max_shift": 0.02,
                     "centre_across_view_deg": 20.0, "stability_model": str(shipped_stability_model_path())}
"""The grasp-selection rules chosen on the tuning scenes, each by a rule written before its numbers
(docs/simgrasp.md: the approach cone, the cloud check's clearance and hidden space, the table lift and
its turn, the centring between the fingers, the shipped stability model — fitted for the shipped v6
checkpoint, ``grasp.stability.SHIPPED_STABILITY_MODEL_PARTS``): ``simgrasp --rules recommended`` and
``predict --rules recommended``. Every other rule stays off."""

OPEN_WIDE_STEP = 0.005
"""Step of the wider openings that :func:`opened_wider` tries, m."""
DOWN_WORLD = np.array([0.0, 0.0, -1.0])
"""Gravity's direction in the world frame (z up)."""


def camera_down(camera_pose: np.ndarray) -> np.ndarray:
    """(3,) unit: straight down (world −z) in the camera frame of the (4, 4) camera → world pose."""
    return np.asarray(camera_pose, np.float64)[:3, :3].T @ DOWN_WORLD


def approach_from_down_deg(grasps: GraspSet, camera_pose: np.ndarray) -> np.ndarray:
    """(N,) angle, degrees, between each grasp's approach (camera frame, ``R[:, 0]``) and straight down.

    Args:
        camera_pose: (4, 4) camera → world; world z up.
    """
    cos = np.clip(grasps.approaches @ camera_down(camera_pose), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def turned_to_vertical(grasps: GraspSet, camera_pose: np.ndarray, within_deg: float) -> GraspSet:
    """The grasps, those whose approach lies within ``within_deg`` of straight down turned to approach
    straight down about their centre (translation kept); the closing axis is the old one with its
    vertical part removed, the height axis their cross product (camera frame, ``R = [approach, closing,
    height]`` columns). The others are returned as they are.

    Args:
        camera_pose: (4, 4) camera → world; world z up.
    """
    turn = approach_from_down_deg(grasps, camera_pose) <= within_deg
    if not turn.any():
        return grasps
    down = camera_down(camera_pose)
    closing = grasps.rotations[turn][:, :, 1]
    closing = closing - (closing @ down)[:, None] * down
    closing /= np.linalg.norm(closing, axis=1, keepdims=True)  # |closing · down| < 1: within 90° of down
    approach = np.broadcast_to(down, closing.shape)
    rotations = grasps.rotations.copy()
    rotations[turn] = np.stack([approach, closing, np.cross(approach, closing)], axis=2)
    return replace(grasps, rotations=rotations)


def hidden_behind(points: np.ndarray, camera_pose: np.ndarray, depth: float) -> np.ndarray:
    """(K, 3) camera-frame points standing for what lies up to ``depth`` (m) behind the observed points
    above the table (``geometry.occlusion``; the table plane, world z = 0, from the camera pose)."""
    return occluded_shell(points[above_table(points, camera_pose)], depth)


def cloud_collisions(grasps: GraspSet, points: np.ndarray, camera_pose: np.ndarray | None, *,
                     voxel_size: float, thresh: float, clearance: float = 0.0, occlusion_depth: float = 0.0,
                     gripper: GripperSpec = GRASPNET_GRIPPER) -> CollisionResult | None:
    """The cloud check of ``grasps`` (as they will be executed) against the observed (M, 3) ``points``:
    GSNet's voxel test (``voxel_size``, ``thresh``) with the fingers, bottom and approach box ``clearance``
    (m) larger, the space up to ``occlusion_depth`` (m) behind every observed point above the table
    counted as occupied (which needs the ``camera_pose``; None will do without it); None when the cloud
    is empty."""
    if len(points) == 0:
        return None
    if occlusion_depth > 0:
        if camera_pose is None:
            raise InputError("cloud_collisions: an occlusion depth needs the camera pose (the table plane)")
        points = np.concatenate([points, hidden_behind(points, camera_pose, occlusion_depth)])
    detector = ModelFreeCollisionDetector(points, voxel_size=voxel_size, gripper=gripper)
    return detector.detect(grasps, collision_thresh=thresh, clearance=clearance)


@lru_cache(maxsize=4)
def load_stability_model(path: str) -> StabilityModel:
    """The :class:`StabilityModel` of a rule's ``stability_model`` file (read once per process)."""
    return StabilityModel.load(path)


def stability_order(grasps: GraspSet, free: np.ndarray, contacts: ObservedContacts, camera_pose: np.ndarray,
                    global_iou: np.ndarray, model_path: str) -> tuple[np.ndarray, np.ndarray]:
    """The collision-free grasps, most likely to hold first: (indices into ``grasps``, their P(lifted)).

    Args:
        grasps: (N) candidates in score order (their position is a feature).
        free: (K,) int indices of the collision-free ones.
        contacts: the observation's contacts (``grasp.contacts``).
        camera_pose: (4, 4) camera → world, the table at z = 0.
        global_iou: (N,) the cloud check's occupied share of each candidate's gripper voxels.
        model_path: a ``StabilityModel`` file.
    """
    features = stability_features(grasps, contacts.measure(grasps), camera_pose, global_iou)
    p = load_stability_model(model_path).probability(features[free])
    order = np.argsort(-p, kind="stable")
    return free[order], p[order]


def camera_pose_from_plane(normal: np.ndarray, offset: float) -> np.ndarray:
    """(4, 4) camera → world pose whose world z is the height above the plane ``normal · p + offset = 0``
    (``normal``: (3,) unit, pointing to the camera's side, as ``geometry.support_plane.Plane``): the pose
    a calibrated robot would give, up to a turn about the vertical and a shift along the table, which no
    rule reads.

    Raises:
        InputError: a normal that is not a finite non-zero 3-vector.
    """
    n = np.asarray(normal, np.float64).reshape(-1)
    if n.shape != (3,) or not np.isfinite(n).all() or np.linalg.norm(n) < 1e-9 or not np.isfinite(offset):
        raise InputError(f"camera_pose_from_plane: expected a finite (3,) normal and offset, got {normal!r}, "
                         f"{offset!r}")
    z = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z])  # rows: world axes in the camera frame
    pose[2, 3] = float(offset) / np.linalg.norm(n)
    return pose


def opened_wider(grasps: GraspSet, extra: float, widest: float, collides) -> GraspSet:
    """Each grasp at the widest width ``w + k · OPEN_WIDE_STEP`` ≤ ``min(w + extra, widest)`` that
    ``collides`` passes, or as it is where none does (a parallel gripper closes until its fingers touch: a
    wider opening only has to clear the object, and an off-centre grasp's finger then misses it).

    Args:
        grasps: N grasps, m.
        extra: the most to open wider, m.
        widest: the largest width worth trying, m (where the gripper's opening stops growing).
        collides: ``GraspSet -> (M,) bool``, the cloud check of M grasps (True: collides).
    """
    n = len(grasps)
    steps = int(np.floor(extra / OPEN_WIDE_STEP + 1e-9))
    if n == 0 or steps < 1:
        return grasps
    k = np.arange(steps, 0, -1)  # widest first
    widths = grasps.widths[:, None] + OPEN_WIDE_STEP * k[None]  # (N, S)
    tried = (widths <= widest + 1e-9) & (widths > grasps.widths[:, None])
    rows, cols = np.nonzero(tried)
    if len(rows) == 0:
        return grasps
    copies = grasps[rows]
    copies = replace(copies, widths=widths[rows, cols])
    free = ~np.asarray(collides(copies), bool)
    out = grasps.widths.copy()
    for row in np.unique(rows[free]):  # the first free copy of a row is its widest
        out[row] = copies.widths[np.flatnonzero(free & (rows == row))[0]]
    return replace(grasps, widths=out)
