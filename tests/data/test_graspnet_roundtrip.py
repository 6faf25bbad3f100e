"""GraspNetWriter → GraspNetDataset round trip on the hand-made dataset (tiny_graspnet.py)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from tiny_graspnet import (
    CAM0_WRT_TABLE,
    CAMERA_POSES,
    INTRINSICS,
    OBJECTS,
    SCENE,
    poses_in_frame,
)

from edgegrasp.data.graspnet import GraspNetDataset, dump_path
from edgegrasp.data.images import read_depth
from edgegrasp.geometry.camera import depth_to_points

FLOAT32_POSE_TOL = 1e-6
"""meta.mat stores poses as float32 (metres / unitless)."""
XML_POSE_TOL = 1e-7
"""The XML stores 8 decimals."""


@pytest.fixture(scope="module")
def ds(tiny_dataset):
    return GraspNetDataset(tiny_dataset.root, "realsense")


def test_ids(ds):
    assert ds.scenes_on_disk() == [SCENE]
    assert ds.ann_ids(SCENE) == [0, 1]
    assert ds.object_ids(SCENE) == list(OBJECTS)


@pytest.mark.parametrize("ann", [0, 1])
def test_frame_pixels_exact(ds, tiny_dataset, ann):
    rgb, depth_mm, label = tiny_dataset.images[ann]
    frame = ds.frame(SCENE, ann)
    np.testing.assert_array_equal(frame.rgb, rgb)
    np.testing.assert_array_equal(frame.label, label)
    assert frame.depth.dtype == np.float32 and frame.label.dtype == np.int32
    np.testing.assert_array_equal(frame.depth, (depth_mm.astype(np.float64) / 1000.0).astype(np.float32))
    raw = read_depth(ds.layout.depth(SCENE, ann))
    assert raw.dtype == np.uint16
    np.testing.assert_array_equal(raw, depth_mm)  # values up to 65535 survive
    assert frame.intrinsics == INTRINSICS
    assert frame.mask is None


@pytest.mark.parametrize("source, tol", [("meta", FLOAT32_POSE_TOL), ("xml", XML_POSE_TOL)])
@pytest.mark.parametrize("ann", [0, 1])
def test_poses_round_trip(ds, source, tol, ann):
    poses = ds.object_poses(SCENE, ann, source=source)
    expected = poses_in_frame(ann)
    assert list(poses) == list(OBJECTS)
    for i in OBJECTS:
        np.testing.assert_allclose(poses[i], expected[i], atol=tol)


def test_scene_files(ds):
    np.testing.assert_array_equal(ds.camera_poses(SCENE), CAMERA_POSES)
    np.testing.assert_array_equal(ds.camera_pose(SCENE, 1), CAMERA_POSES[1])
    np.testing.assert_array_equal(ds.cam0_wrt_table(SCENE), CAM0_WRT_TABLE)
    np.testing.assert_array_equal(ds.camk(SCENE), INTRINSICS.matrix)
    assert ds.intrinsics(SCENE, 1) == INTRINSICS
    meta = ds.meta(SCENE, 0)
    assert meta.factor_depth == 1000.0
    np.testing.assert_array_equal(meta.object_ids, OBJECTS)


def test_meta_mat_layout(ds):
    """The raw .mat keys, shapes and dtypes graspnet-baseline / GSNet loaders read."""
    import scipy.io

    raw = scipy.io.loadmat(str(ds.layout.meta(SCENE, 0)))
    assert raw["poses"].shape == (3, 4, 2) and raw["poses"].dtype == np.float32
    np.testing.assert_array_equal(raw["cls_indexes"], [[OBJECTS[0] + 1, OBJECTS[1] + 1]])
    np.testing.assert_array_equal(raw["intrinsic_matrix"], INTRINSICS.matrix)
    np.testing.assert_array_equal(raw["factor_depth"], [[1000.0]])


def test_annotation_xml_layout(ds):
    """graspnetAPI's xmlReader reads children by position: obj_id, obj_name, obj_path, pos, ori (w x y z)."""
    top = ET.parse(ds.layout.annotation(SCENE, 0)).getroot()
    assert top.tag == "scene" and len(top) == len(OBJECTS)
    first = top[0]
    assert [c.tag for c in first] == ["obj_id", "obj_name", "obj_path", "pos_in_world", "ori_in_world"]
    assert int(first[0].text) == OBJECTS[0]
    np.testing.assert_allclose([float(v) for v in first[3].text.split()], [0.1, -0.05, 0.6], atol=1e-8)
    # object 3 in camera 0 is Rz(90°): quaternion (w, x, y, z) = (cos 45°, 0, 0, sin 45°)
    half = np.sqrt(0.5)
    np.testing.assert_allclose([float(v) for v in first[4].text.split()], [half, 0, 0, half], atol=1e-8)


def test_models(ds, tiny_dataset):
    for i in OBJECTS:
        mesh = ds.model_mesh(i)
        np.testing.assert_allclose(mesh.vertices, tiny_dataset.meshes[i].vertices, atol=1e-12)
        np.testing.assert_array_equal(mesh.faces, tiny_dataset.meshes[i].faces)
        np.testing.assert_array_equal(ds.model_points(i), mesh.vertices)
    assert ds.layout.model_obj(3).is_file() and not ds.layout.model_obj(7).exists()


def test_grasp_labels_round_trip(ds, tiny_dataset):
    for i in OBJECTS:
        labels = ds.grasp_labels(i)
        expected = tiny_dataset.labels[i]
        for key in ("points", "offsets", "scores", "collision"):
            got = getattr(labels, key)
            assert got.dtype == (bool if key == "collision" else np.float32), key
            np.testing.assert_array_equal(got, expected[key], err_msg=key)
    collisions = ds.collision_labels(SCENE)
    assert len(collisions) == len(OBJECTS)
    for i, coll in zip(OBJECTS, collisions):
        assert coll.dtype == bool
        np.testing.assert_array_equal(coll, tiny_dataset.labels[i]["scene_collision"])


def test_sdf_round_trip(fresh_dataset):
    from edgegrasp.data.graspnet_writer import GraspNetWriter

    grid = np.random.default_rng(0).normal(size=(4, 3, 5)).astype(np.float32)
    GraspNetWriter(fresh_dataset.root).write_sdf(3, grid, origin=[-0.1, -0.2, 0.05], voxel_size=0.0015)
    sdf = GraspNetDataset(fresh_dataset.root).model_sdf(3)
    np.testing.assert_array_equal(sdf.values.astype(np.float32), grid)  # 9 significant digits keep float32
    np.testing.assert_array_equal(sdf.origin, [-0.1, -0.2, 0.05])
    assert sdf.voxel_size == 0.0015
    lines = fresh_dataset.root.joinpath("models/003/textured.sdf").read_text().splitlines()
    assert lines[0] == "4 3 5" and len(lines) == 3 + grid.size
    # x fastest: the 4th and 5th value lines are grid[0, 0, 0] and grid[1, 0, 0]
    value = [np.float32(line) for line in lines[3:]]
    assert value[0] == grid[0, 0, 0] and value[1] == grid[1, 0, 0]
    assert value[4] == grid[0, 1, 0] and value[12] == grid[0, 0, 1]


def test_workspace_mask_hand_checked(ds):
    """Inside the grown foreground box (table frame) and with depth; matches a direct recomputation."""
    frame = ds.frame(SCENE, 0)
    mask = ds.workspace_mask(SCENE, 0)
    pts = depth_to_points(frame.depth, frame.intrinsics).reshape(-1, 3).astype(np.float64)
    t = CAM0_WRT_TABLE @ CAMERA_POSES[0]
    table = pts @ t[:3, :3].T + t[:3, 3]
    fg = table[(frame.label.reshape(-1) > 0) & (pts[:, 2] > 0)]
    inside = np.all((table > fg.min(0) - 0.02) & (table < fg.max(0) + 0.02), axis=1) & (pts[:, 2] > 0)
    np.testing.assert_array_equal(mask.reshape(-1), inside)
    assert mask.any() and not mask[frame.depth == 0].any()


def test_dump_path():
    assert dump_path("/d", 101, "kinect", 7).as_posix() == "/d/scene_0101/kinect/0007.npy"
    assert dump_path("out", 0, "realsense", 255).as_posix() == "out/scene_0000/realsense/0255.npy"


def test_writer_files_are_atomic(tiny_dataset):
    """No temp files are left behind after writing."""
    leftovers = [p for p in tiny_dataset.root.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []
