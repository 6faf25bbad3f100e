"""3D scene files (point cloud + gripper meshes) for any viewer (GLB or PLY)."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.gripper import GRASPNET_GRIPPER, GripperSpec
from edgegrasp.utils.atomic import write_bytes_atomic
from edgegrasp.viz.gripper_geometry import gripper_boxes
from edgegrasp.viz.overlay import score_colors

if TYPE_CHECKING:
    import trimesh

# (12, 3) triangles of a box whose 8 corners are in lexicographic (x, y, z) order (``gripper_boxes``' order),
# wound outwards: trimesh's unit box (``trimesh.creation.box``), hard-coded so as not to import trimesh.
_CUBE_FACES = np.array(
    [[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4],
     [5, 7, 1], [3, 7, 2], [6, 4, 2], [2, 7, 6], [6, 5, 4], [7, 5, 6]],
    dtype=np.int64,
)

GLB_MAGIC = b"glTF"
GLB_VERSION = 2
_CHUNK_JSON = b"JSON"
_CHUNK_BIN = b"BIN\x00"
_FLOAT32, _UINT8, _UINT32 = 5126, 5121, 5125  # glTF accessor componentType
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963  # glTF bufferView target
_MODE_POINTS, _MODE_TRIANGLES = 0, 4
_COMPONENT_TYPES = {np.dtype(np.float32): _FLOAT32, np.dtype(np.uint8): _UINT8, np.dtype(np.uint32): _UINT32}
_ACCESSOR_TYPES = {1: "SCALAR", 3: "VEC3", 4: "VEC4"}
_POINTS_MATERIAL = {
    "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0, "roughnessFactor": 0}
}  # unlit-looking material of the points (as trimesh wrote it); the grippers use the glTF default


def gripper_mesh_arrays(
    grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER, colors: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All grippers (4 boxes each) as one triangle mesh, vertex-coloured by score unless ``colors`` is given.

    Returns:
        vertices (V, 3) float64 (8 per box), faces (F, 3) int64 (12 per box, wound outwards) and vertex
        colours (V, 4) uint8 RGBA (opaque), V = 32 N and F = 48 N for N grasps.
    """
    if len(grasps) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 4), np.uint8)
    corners = gripper_boxes(grasps, gripper)  # (N, 4, 8, 3)
    n_boxes = corners.shape[0] * corners.shape[1]
    vertices = corners.reshape(-1, 3)
    faces = (_CUBE_FACES[None] + 8 * np.arange(n_boxes)[:, None, None]).reshape(-1, 3)
    colors = score_colors(grasps.scores) if colors is None else np.asarray(colors, np.uint8)
    vertex_colors = np.repeat(colors, 4 * 8, axis=0)
    rgba = np.concatenate([vertex_colors, np.full((len(vertex_colors), 1), 255, np.uint8)], axis=1)
    return vertices, faces, rgba


def gripper_meshes(
    grasps: GraspSet, gripper: GripperSpec = GRASPNET_GRIPPER, colors: np.ndarray | None = None
) -> trimesh.Trimesh:
    """One ``trimesh.Trimesh`` of all grippers (:func:`gripper_mesh_arrays`); empty without grasps."""
    import trimesh

    if len(grasps) == 0:
        return trimesh.Trimesh()
    vertices, faces, rgba = gripper_mesh_arrays(grasps, gripper, colors)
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
    suffix = path.suffix.lower()
    if suffix == ".glb":
        data = scene_glb(points, colors, *gripper_mesh_arrays(grasps, gripper))
    elif suffix == ".ply":
        import trimesh

        grippers = gripper_meshes(grasps, gripper)
        cloud = trimesh.PointCloud(points, colors=colors)
        data = trimesh.util.concatenate([grippers, trimesh.Trimesh(vertices=cloud.vertices, process=False)])
        data = data.export(file_type="ply") if len(grasps) else cloud.export(file_type="ply")
    else:
        raise ValueError(f"export_scene: unknown 3D format {suffix!r} (use .glb or .ply)")
    write_bytes_atomic(path, data)
    return path


# Written by hand (numpy + json + struct) rather than with trimesh: importing trimesh costs ~0.4 s of the
# ``predict`` CLI's ~3 s.
def scene_glb(
    points: np.ndarray,
    point_colors: np.ndarray | None,
    vertices: np.ndarray,
    faces: np.ndarray,
    vertex_colors: np.ndarray,
) -> bytes:
    """A binary glTF 2.0 file: the points as a POINTS primitive ("scene_points", colours as COLOR_0 when
    given) and the mesh as a TRIANGLES primitive ("grippers", RGBA vertex colours, uint32 indices). An empty
    points or mesh part is left out.

    Args:
        points: (N, 3) positions; point_colors: None or (N, 3|4) uint8.
        vertices: (V, 3); faces: (F, 3) vertex indices; vertex_colors: (V, 3|4) uint8.
    """
    glb = _GLBWriter()
    if len(points):
        attributes = {"POSITION": glb.positions(points)}
        if point_colors is not None:
            attributes["COLOR_0"] = glb.colors(point_colors)
        glb.mesh("scene_points", {"attributes": attributes, "mode": _MODE_POINTS, "material": 0})
    if len(faces):
        attributes = {"POSITION": glb.positions(vertices), "COLOR_0": glb.colors(vertex_colors)}
        indices = glb.accessor(np.asarray(faces, np.uint32).reshape(-1, 1), _ELEMENT_ARRAY_BUFFER)
        glb.mesh("grippers", {"attributes": attributes, "indices": indices, "mode": _MODE_TRIANGLES})
    return glb.to_bytes(materials=[_POINTS_MATERIAL] if len(points) else [])


class _GLBWriter:
    """One buffer of tightly packed, 4-byte aligned views; one accessor per view; one node per mesh."""

    def __init__(self) -> None:
        self.blobs: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []
        self.meshes: list[dict] = []

    def accessor(self, array: np.ndarray, target: int, normalized: bool = False, bounds: bool = False) -> int:
        array = np.ascontiguousarray(array)
        blob = array.tobytes()
        self.views.append({"buffer": 0, "byteOffset": self.size, "byteLength": len(blob), "target": target})
        pad = -len(blob) % 4
        self.blobs.append(blob + b"\x00" * pad)
        self.size += len(blob) + pad
        accessor = {
            "bufferView": len(self.views) - 1,
            "componentType": _COMPONENT_TYPES[array.dtype],
            "count": len(array),
            "type": _ACCESSOR_TYPES[array.shape[1]],
        }
        if normalized:
            accessor["normalized"] = True
        if bounds:  # required for POSITION; float32 values are exact as JSON doubles
            accessor["min"] = [float(v) for v in array.min(axis=0)]
            accessor["max"] = [float(v) for v in array.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def positions(self, xyz: np.ndarray) -> int:
        return self.accessor(np.asarray(xyz, np.float32).reshape(-1, 3), _ARRAY_BUFFER, bounds=True)

    def colors(self, rgb: np.ndarray) -> int:
        """uint8 RGB(A) as normalised RGBA (opaque where no alpha is given; 4 bytes keeps the 4-byte
        alignment that glTF asks of vertex attributes)."""
        rgb = np.asarray(rgb, np.uint8)
        if rgb.shape[1] == 3:
            rgb = np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], axis=1)
        return self.accessor(rgb, _ARRAY_BUFFER, normalized=True)

    def mesh(self, name: str, primitive: dict) -> None:
        self.meshes.append({"name": name, "primitives": [primitive]})

    def to_bytes(self, materials: list[dict]) -> bytes:
        nodes = [{"name": mesh["name"], "mesh": i} for i, mesh in enumerate(self.meshes)]
        gltf: dict = {"asset": {"version": "2.0", "generator": "edgegrasp"}, "scene": 0, "scenes": [{}]}
        if nodes:
            gltf["scenes"] = [{"nodes": list(range(len(nodes)))}]
            gltf.update(nodes=nodes, meshes=self.meshes, accessors=self.accessors, bufferViews=self.views)
            gltf["buffers"] = [{"byteLength": self.size}]
        if materials:
            gltf["materials"] = materials
        text = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
        chunks = [_chunk(_CHUNK_JSON, text + b" " * (-len(text) % 4))]
        if self.size:
            chunks.append(_chunk(_CHUNK_BIN, b"".join(self.blobs)))
        body = b"".join(chunks)
        return struct.pack("<4sII", GLB_MAGIC, GLB_VERSION, 12 + len(body)) + body


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack("<I4s", len(data), kind) + data
