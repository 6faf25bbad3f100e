"""3D scene files (point cloud + gripper meshes) for any viewer (GLB or PLY)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.utils.atomic import write_bytes_atomic
from edgegrasp.viz.gripper_geometry import gripper_boxes
from edgegrasp.viz.overlay import score_colors

_CUBE = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
# trimesh's unit box has corners at ±0.5; map each of its vertices to our lexicographic corner index.
_CUBE_CORNER_INDEX = (
    (_CUBE.vertices[:, 0] > 0).astype(int) * 4
    + (_CUBE.vertices[:, 1] > 0).astype(int) * 2
    + (_CUBE.vertices[:, 2] > 0).astype(int)
)


def gripper_meshes(
    grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER, colors: np.ndarray | None = None
) -> trimesh.Trimesh:
    """One mesh of all grippers (4 boxes each), vertex-coloured by score unless ``colors`` is given."""
    if len(grasps) == 0:
        return trimesh.Trimesh()
    corners = gripper_boxes(grasps, gripper)  # (N, 4, 8, 3)
    n_boxes = corners.shape[0] * corners.shape[1]
    vertices = corners.reshape(n_boxes, 8, 3)[:, _CUBE_CORNER_INDEX].reshape(-1, 3)
    faces = (_CUBE.faces[None] + 8 * np.arange(n_boxes)[:, None, None]).reshape(-1, 3)
    colors = score_colors(grasps.scores) if colors is None else np.asarray(colors, np.uint8)
    vertex_colors = np.repeat(colors, 4 * 8, axis=0)
    rgba = np.concatenate([vertex_colors, np.full((len(vertex_colors), 1), 255, np.uint8)], axis=1)
    return trimesh.Trimesh(vertices=vertices, faces=faces, vertex_colors=rgba, process=False)


def export_scene(
    path: str | Path,
    points: np.ndarray,
    grasps: GraspSet,
    point_colors: np.ndarray | None = None,
    gripper: GripperSpec = GRASPNET_GRIPPER,
) -> Path:
    """Write points (N, 3, metres) and grippers to ``.glb`` (points + meshes) or ``.ply`` (meshes + points as
    vertices), atomically.

    Args:
        points: (N, 3) scene points in the grasps' frame.
        point_colors: optional (N, 3) uint8 colours.
    """
    path = Path(path)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    colors = None if point_colors is None else np.asarray(point_colors, np.uint8).reshape(-1, 3)
    grippers = gripper_meshes(grasps, gripper)
    suffix = path.suffix.lower()
    if suffix == ".glb":
        scene = trimesh.Scene()
        scene.add_geometry(trimesh.PointCloud(points, colors=colors), geom_name="scene_points")
        if len(grasps):
            scene.add_geometry(grippers, geom_name="grippers")
        data = scene.export(file_type="glb")
    elif suffix == ".ply":
        cloud = trimesh.PointCloud(points, colors=colors)
        data = trimesh.util.concatenate([grippers, trimesh.Trimesh(vertices=cloud.vertices, process=False)])
        data = data.export(file_type="ply") if len(grasps) else cloud.export(file_type="ply")
    else:
        raise ValueError(f"export_scene: unknown 3D format {suffix!r} (use .glb or .ply)")
    write_bytes_atomic(path, data)
    return path
