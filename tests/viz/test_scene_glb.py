"""The hand-written GLB writer: a valid glTF 2.0 binary that trimesh (and a plain decoder) reads back as the
points, colours and gripper meshes given; the gripper mesh is the one trimesh's box gave before."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from edgegrasp import GraspSet
from edgegrasp.viz import scene3d
from edgegrasp.viz.gripper_geometry import _BOX_CORNERS, gripper_boxes
from edgegrasp.viz.overlay import score_colors
from edgegrasp.viz.scene3d import export_scene, gripper_mesh_arrays, gripper_meshes, scene_glb

F32_ATOL = 1e-7  # metres; float32 round-off of positions below 1 m is ~6e-8
DTYPES = {5126: np.float32, 5121: np.uint8, 5125: np.uint32}
WIDTHS = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}


def _grasps(n: int, seed: int = 0) -> GraspSet:
    rng = np.random.default_rng(seed)
    return GraspSet(
        scores=rng.random(n),
        widths=rng.uniform(0.01, 0.08, n),
        heights=np.full(n, 0.02),
        depths=rng.uniform(0.01, 0.04, n),
        rotations=Rotation.random(n, random_state=seed).as_matrix().reshape(n, 3, 3),
        translations=rng.uniform(-0.3, 0.3, (n, 3)) + [0, 0, 0.6],
        object_ids=np.full(n, -1),
    )


def _scene(n_points: int = 300, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.4, 0.4, (n_points, 3)) + [0, 0, 0.7], rng.integers(0, 256, (n_points, 3), np.uint8)


def read_glb(data: bytes) -> tuple[dict, bytes]:
    """Check the GLB container (header, chunk types, lengths, alignment, padding); return JSON and BIN."""
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON" and json_len % 4 == 0
    text = data[20 : 20 + json_len]
    assert text.rstrip(b" ").endswith(b"}") and len(text) - len(text.rstrip(b" ")) < 4  # padded with spaces
    gltf = json.loads(text)
    rest = data[20 + json_len :]
    if not rest:
        assert "buffers" not in gltf
        return gltf, b""
    bin_len, bin_type = struct.unpack_from("<I4s", rest, 0)
    assert bin_type == b"BIN\x00" and bin_len % 4 == 0 and len(rest) == 8 + bin_len
    assert len(gltf["buffers"]) == 1 and 0 <= bin_len - gltf["buffers"][0]["byteLength"] <= 3
    assert rest[8 + gltf["buffers"][0]["byteLength"] :].strip(b"\x00") == b""  # padded with zeros
    return gltf, rest[8:]


def accessor_array(gltf: dict, blob: bytes, index: int) -> np.ndarray:
    """A plain decoder of one accessor (tightly packed views, as the writer makes them)."""
    acc = gltf["accessors"][index]
    view = gltf["bufferViews"][acc["bufferView"]]
    assert view["buffer"] == 0 and view["byteOffset"] % 4 == 0 and "byteStride" not in view
    assert view["byteOffset"] + view["byteLength"] <= gltf["buffers"][0]["byteLength"]
    dtype, width = DTYPES[acc["componentType"]], WIDTHS[acc["type"]]
    assert view["byteLength"] == acc["count"] * width * np.dtype(dtype).itemsize
    start = view["byteOffset"] + acc.get("byteOffset", 0)
    return np.frombuffer(blob, dtype, acc["count"] * width, start).reshape(acc["count"], width)


def primitives(gltf: dict) -> dict[str, dict]:
    """Mesh name → its one primitive; every mesh has a node in the default scene."""
    scene_nodes = gltf["scenes"][gltf["scene"]].get("nodes", [])
    assert sorted(gltf["nodes"][i]["mesh"] for i in scene_nodes) == list(range(len(gltf.get("meshes", []))))
    return {m["name"]: m["primitives"][0] for m in gltf.get("meshes", [])}


def check_positions(gltf: dict, blob: bytes, index: int, expected: np.ndarray) -> None:
    acc = gltf["accessors"][index]
    xyz = accessor_array(gltf, blob, index)
    assert acc["componentType"] == 5126 and acc["type"] == "VEC3"
    np.testing.assert_array_equal(xyz, np.asarray(expected, np.float32))
    assert acc["min"] == xyz.min(0).tolist() and acc["max"] == xyz.max(0).tolist()  # required, exact


def test_cube_is_trimeshs_box_wound_outwards():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    np.testing.assert_array_equal(box.vertices, _BOX_CORNERS - 0.5)  # trimesh's corner order = ours
    np.testing.assert_array_equal(scene3d._CUBE_FACES, box.faces)
    tri = _BOX_CORNERS[scene3d._CUBE_FACES]  # (12, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = tri.mean(1) - 0.5
    assert (np.einsum("ij,ij->i", normals, outward) > 0).all()
    sides = np.round(normals / np.linalg.norm(normals, axis=1, keepdims=True)).astype(int)
    assert sorted(map(tuple, sides)) == sorted(2 * [tuple(v) for v in np.vstack([np.eye(3), -np.eye(3)])])


def test_gripper_mesh_arrays_are_the_trimesh_mesh():
    g = _grasps(7)
    vertices, faces, rgba = gripper_mesh_arrays(g)
    np.testing.assert_array_equal(vertices, gripper_boxes(g).reshape(-1, 3))
    np.testing.assert_array_equal(faces[:12], scene3d._CUBE_FACES)
    assert faces.shape == (7 * 4 * 12, 3) and faces.max() == len(vertices) - 1
    np.testing.assert_array_equal(rgba[:, :3], np.repeat(score_colors(g.scores), 32, axis=0))
    assert (rgba[:, 3] == 255).all() and rgba.dtype == np.uint8
    mesh = gripper_meshes(g)
    assert isinstance(mesh, trimesh.Trimesh)
    np.testing.assert_array_equal(mesh.vertices, vertices)
    np.testing.assert_array_equal(mesh.faces, faces)
    np.testing.assert_array_equal(mesh.visual.vertex_colors, rgba)
    boxes = trimesh.Trimesh(vertices=vertices[:8], faces=faces[:12], process=False)
    assert boxes.is_watertight and boxes.volume > 0  # posed by a rotation: still wound outwards
    assert len(gripper_meshes(GraspSet.empty()).faces) == 0


def test_glb_round_trips_through_trimesh(tmp_path):
    points, colors = _scene()
    g = _grasps(5)
    path = export_scene(tmp_path / "s.glb", points, g, point_colors=colors)
    gltf, blob = read_glb(path.read_bytes())
    prims = primitives(gltf)
    assert prims["scene_points"]["mode"] == 0 and prims["grippers"]["mode"] == 4
    check_positions(gltf, blob, prims["scene_points"]["attributes"]["POSITION"], points)
    vertices, faces, rgba = gripper_mesh_arrays(g)
    check_positions(gltf, blob, prims["grippers"]["attributes"]["POSITION"], vertices)
    indices = gltf["accessors"][prims["grippers"]["indices"]]
    assert indices["componentType"] == 5125 and indices["type"] == "SCALAR"
    triangles = accessor_array(gltf, blob, prims["grippers"]["indices"]).reshape(-1, 3)
    np.testing.assert_array_equal(triangles, faces)

    scene = trimesh.load(path, force="scene", process=False)
    assert set(scene.geometry) == {"scene_points", "grippers"}
    cloud, mesh = scene.geometry["scene_points"], scene.geometry["grippers"]
    assert isinstance(cloud, trimesh.PointCloud) and isinstance(mesh, trimesh.Trimesh)
    np.testing.assert_allclose(cloud.vertices, points, rtol=0, atol=F32_ATOL)
    np.testing.assert_array_equal(cloud.colors[:, :3], colors)
    assert (cloud.colors[:, 3] == 255).all()
    np.testing.assert_allclose(mesh.vertices, vertices, rtol=0, atol=F32_ATOL)
    np.testing.assert_array_equal(mesh.faces, faces)
    np.testing.assert_array_equal(mesh.visual.vertex_colors, rgba)
    for node in scene.graph.nodes_geometry:
        np.testing.assert_array_equal(scene.graph[node][0], np.eye(4))  # no transform on the way


def test_glb_without_grasps_or_colours(tmp_path):
    points, _ = _scene(40, seed=1)
    path = export_scene(tmp_path / "s.glb", points, GraspSet.empty())
    gltf, blob = read_glb(path.read_bytes())
    prims = primitives(gltf)
    assert list(prims) == ["scene_points"] and set(prims["scene_points"]["attributes"]) == {"POSITION"}
    check_positions(gltf, blob, prims["scene_points"]["attributes"]["POSITION"], points)
    scene = trimesh.load(path, force="scene", process=False)
    assert list(scene.geometry) == ["scene_points"]
    np.testing.assert_allclose(scene.geometry["scene_points"].vertices, points, rtol=0, atol=F32_ATOL)


def test_glb_grasps_without_point_colours(tmp_path):
    points, _ = _scene(33, seed=2)  # 33 × 12 bytes: views still 4-byte aligned
    g = _grasps(1, seed=3)
    scene = trimesh.load(export_scene(tmp_path / "s.glb", points, g), force="scene", process=False)
    np.testing.assert_allclose(scene.geometry["scene_points"].vertices, points, rtol=0, atol=F32_ATOL)
    vertices, faces, rgba = gripper_mesh_arrays(g)
    np.testing.assert_array_equal(scene.geometry["grippers"].faces, faces)
    np.testing.assert_array_equal(scene.geometry["grippers"].visual.vertex_colors, rgba)


@pytest.mark.parametrize("n_points", [0, 1, 3])
def test_glb_small_and_empty_scenes_are_valid(n_points):
    points = np.arange(3 * n_points, dtype=float).reshape(-1, 3) / 10
    colors = np.full((n_points, 3), 9, np.uint8)
    data = scene_glb(points, colors, *gripper_mesh_arrays(GraspSet.empty()))
    gltf, blob = read_glb(data)
    assert gltf["asset"]["version"] == "2.0"
    if n_points:
        attributes = primitives(gltf)["scene_points"]["attributes"]
        np.testing.assert_array_equal(accessor_array(gltf, blob, attributes["COLOR_0"])[:, :3], colors)
        assert gltf["accessors"][attributes["COLOR_0"]]["normalized"] is True
    else:
        assert "meshes" not in gltf and blob == b""
