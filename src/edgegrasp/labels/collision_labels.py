"""Per-scene collision labels: every object's label grasps against the exact posed scene (reference A.7).

A label entry is collision-free in the scene when it is a force-closure grasp free of object-level
collision (``GraspLabels.good``) and, posed in the table frame, the evaluator's gripper
(``GripperSpec``: two fingers ``-base_depth < x < depth``, ``w/2 < |y| < w/2 + finger_width``,
``|z| < height/2``, and the palm ``-base_depth - finger_width < x < -base_depth``) neither dips
below the table top (z = 0, tested exactly on the box corners) nor touches any object mesh (tested
with line probes through the finger and palm boxes; a probe that starts inside a mesh also counts).
Everything else is labelled True (= collides), as graspnetAPI's ``loadGrasp`` only keeps False entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from edgegrasp.data.grasp_labels import ObjectGraspLabels
from edgegrasp.errors import InputError
from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.labels.antipodal import GraspLabels
from edgegrasp.labels.raycast import MeshRayCaster

TABLE_TOP_Z = 0.0
"""Height of the table top in the table frame, m."""


@dataclass(frozen=True)
class SceneCollisionConfig:
    """Line probes of the gripper boxes.

    Attributes:
        finger_y_levels: probe lines along x through each finger at these fractions of the finger width
            (0 = inner face, 1 = outer face).
        height_levels: z of the probe lines as fractions of ``height/2``.
        palm_x_levels: probe lines along y through the palm at these fractions of the finger width
            behind the palm's front face.
        batch: grasps probed per ray batch.
    """

    finger_y_levels: tuple[float, ...] = (0.05, 0.5, 0.95)
    height_levels: tuple[float, ...] = (-0.95, 0.0, 0.95)
    palm_x_levels: tuple[float, ...] = (0.05, 0.5, 0.95)
    batch: int = 50_000


def gripper_min_z(
    rot: np.ndarray, centre: np.ndarray, widths: np.ndarray, depths: np.ndarray, gripper: GripperSpec
) -> np.ndarray:
    """(N,) lowest z of the gripper (fingers + palm) of N grasps in the table frame, m.

    The 8 corners of the fingers-and-palm bounding box all belong to the gripper, so its lowest point
    is the lowest of them (a linear function on a box takes its minimum at a corner).

    Args:
        rot: (N, 3, 3) gripper axes in the table frame. centre: (N, 3) m. widths, depths: (N,) m.
    """
    r20, r21, r22 = rot[:, 2, 0], rot[:, 2, 1], rot[:, 2, 2]
    x_lo = -gripper.base_depth - gripper.finger_width
    half_y = widths / 2 + gripper.finger_width
    return (
        centre[:, 2]
        + np.minimum(r20 * x_lo, r20 * depths)
        - np.abs(r21) * half_y
        - np.abs(r22) * gripper.height / 2
    )


def probe_segments(
    rot: np.ndarray,
    centre: np.ndarray,
    widths: np.ndarray,
    depths: np.ndarray,
    gripper: GripperSpec,
    config: SceneCollisionConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probe line segments through the finger and palm boxes of N grasps.

    Returns:
        origins (N, S, 3), unit directions (N, S, 3), lengths (N, S), frame of ``rot``/``centre``, m.
    """
    n = len(centre)
    ax, ay, az = rot[:, :, 0], rot[:, :, 1], rot[:, :, 2]
    zs = np.asarray(config.height_levels) * gripper.height / 2
    fy = np.asarray(config.finger_y_levels) * gripper.finger_width
    # fingers: along +x from the palm face to the fingertip, at y = ±(w/2 + fy), z
    side = np.array([1.0, -1.0])
    y_f = side[:, None] * (widths[:, None, None] / 2 + fy[None, None, :])  # (N, 2, Fy)
    y_f = np.broadcast_to(y_f[..., None], (n, 2, len(fy), len(zs))).reshape(n, -1)
    z_f = np.broadcast_to(zs, (n, 2, len(fy), len(zs))).reshape(n, -1)
    o_f = (
        centre[:, None]
        - gripper.base_depth * ax[:, None]
        + y_f[..., None] * ay[:, None]
        + z_f[..., None] * az[:, None]
    )
    d_f = np.broadcast_to(ax[:, None], o_f.shape)
    len_f = np.broadcast_to((depths + gripper.base_depth)[:, None], y_f.shape)
    # palm: along +y across its full width, at x = -base_depth - px, z
    px = np.asarray(config.palm_x_levels) * gripper.finger_width
    half = widths / 2 + gripper.finger_width
    x_p = np.broadcast_to((-gripper.base_depth - px)[None, :, None], (n, len(px), len(zs))).reshape(n, -1)
    z_p = np.broadcast_to(zs[None, None, :], (n, len(px), len(zs))).reshape(n, -1)
    o_p = (
        centre[:, None]
        + x_p[..., None] * ax[:, None]
        - half[:, None, None] * ay[:, None]
        + z_p[..., None] * az[:, None]
    )
    d_p = np.broadcast_to(ay[:, None], o_p.shape)
    len_p = np.broadcast_to(2 * half[:, None], x_p.shape)
    return (np.concatenate([o_f, o_p], 1), np.concatenate([d_f, d_p], 1), np.concatenate([len_f, len_p], 1))


def scene_collision_labels(
    labels: list[GraspLabels | ObjectGraspLabels],
    poses: np.ndarray,
    scene_mesh: trimesh.Trimesh,
    gripper: GripperSpec = GRASPNET_GRIPPER,
    config: SceneCollisionConfig = SceneCollisionConfig(),
) -> list[np.ndarray]:
    """Scene collision arrays of the objects of one scene.

    Args:
        labels: per-object labels (as labelled, or as read back from ``grasp_label/``), in
            ``object_id_list.txt`` order.
        poses: (K, 4, 4) model → table transforms, same order.
        scene_mesh: every object posed in the table frame (one mesh), m.
    Returns:
        K bool arrays (Np_i, V, A, D); True = collides or not a grasp.
    """
    if len(labels) != len(poses):
        raise InputError(f"scene_collision_labels: {len(labels)} label sets but {len(poses)} poses")
    caster = MeshRayCaster(scene_mesh)
    out = []
    for lab, pose in zip(labels, poses):
        n_v, n_a = lab.scores.shape[1:3]
        rot_model = views_to_rotation(-grasp_views(n_v)[:, None, :], np.arange(n_a)[None, :] * np.pi / n_a)
        coll = np.ones(lab.scores.shape, bool)
        idx = np.nonzero((lab.scores > 0) & ~lab.collision)
        for s in range(0, len(idx[0]), config.batch):
            p, v, a, d = (i[s : s + config.batch] for i in idx)
            rot = pose[:3, :3] @ rot_model[v, a]
            centre = lab.points[p].astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
            widths = lab.offsets[p, v, a, d, 2].astype(np.float64)
            depths = lab.offsets[p, v, a, d, 1].astype(np.float64)
            hit = gripper_min_z(rot, centre, widths, depths, gripper) < TABLE_TOP_Z
            free = np.nonzero(~hit)[0]
            if len(free):
                o, dirs, length = probe_segments(
                    rot[free], centre[free], widths[free], depths[free], gripper, config
                )
                hits = caster.first_hits(o.reshape(-1, 3), dirs.reshape(-1, 3))
                touch = (hits.t <= length.reshape(-1)) | hits.backface
                hit[free] = touch.reshape(len(free), -1).any(axis=1)
            coll[p, v, a, d] = hit
        out.append(coll)
    return out
