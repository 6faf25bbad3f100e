"""GraspNetDataset: splits, laziness and caching, label dtypes, and named errors for bad inputs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from tiny_graspnet import INTRINSICS, OBJECTS, SCENE, make_images, poses_in_frame

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.data.images import write_depth
from edgegrasp.errors import DatasetError, InputError, SplitError

# ---------------------------------------------------------------------------------------------- splits


def test_default_splits(tiny_dataset):
    ds = GraspNetDataset(tiny_dataset.root)
    assert ds.scene_ids("train") == list(range(100))
    assert ds.scene_ids("test_seen") == list(range(100, 130))
    assert ds.scene_ids("test_similar") == list(range(130, 160))
    assert ds.scene_ids("test_novel") == list(range(160, 190))
    assert ds.scene_ids("test") == list(range(100, 190))
    assert ds.scene_ids("all") == list(range(190))


def test_unknown_split_lists_known_ones(tiny_dataset):
    with pytest.raises(SplitError) as info:
        GraspNetDataset(tiny_dataset.root).scene_ids("validation")
    text = str(info.value)
    assert "'validation'" in text and "test_novel" in text and "train" in text


def test_splits_json_with_derived_test_and_all(fresh_dataset):
    GraspNetWriter(fresh_dataset.root).write_splits(
        {"train": [0, 1], "test_seen": [2], "test_novel": [5, 4], "extra": [9]}
    )
    ds = GraspNetDataset(fresh_dataset.root)
    splits = ds.splits()
    assert splits["test"] == [2, 5, 4]
    assert splits["all"] == [0, 1, 2, 4, 5, 9]
    assert ds.scene_ids("extra") == [9]
    with pytest.raises(SplitError, match="extra"):
        ds.scene_ids("test_similar")


def test_splits_json_explicit_test_and_all_are_kept(fresh_dataset):
    path = fresh_dataset.root / "splits.json"
    path.write_text(json.dumps({"train": [0], "test_seen": [1], "test": [1, 7], "all": [3]}))
    splits = GraspNetDataset(fresh_dataset.root).splits()
    assert splits["test"] == [1, 7] and splits["all"] == [3]


@pytest.mark.parametrize("content", ["{not json", '{"train": [0, -1]}', '{"train": "0-99"}', "[]"])
def test_malformed_splits_json(fresh_dataset, content):
    (fresh_dataset.root / "splits.json").write_text(content)
    with pytest.raises(DatasetError, match="splits.json"):
        GraspNetDataset(fresh_dataset.root).splits()


def test_write_splits_rejects_bad_ids(tmp_path):
    with pytest.raises(InputError, match="train"):
        GraspNetWriter(tmp_path).write_splits({"train": [0, 0]})


# --------------------------------------------------------------------------------- laziness and caching


def test_open_touches_no_label_file(fresh_dataset, monkeypatch):
    """Opening and reading frames loads no .npz; labels are loaded on demand only."""
    loads = []
    real_load = np.load
    monkeypatch.setattr(np, "load", lambda path, *a, **k: loads.append(str(path)) or real_load(path, *a, **k))
    ds = GraspNetDataset(fresh_dataset.root)
    ds.splits(), ds.ann_ids(SCENE), ds.object_ids(SCENE), ds.frame(SCENE, 0), ds.object_poses(SCENE, 1)
    assert not [p for p in loads if p.endswith(".npz")]
    ds.grasp_labels(OBJECTS[0])
    assert [p for p in loads if p.endswith(".npz")] == [str(ds.layout.grasp_label(OBJECTS[0]))]


def test_open_works_without_label_folders(fresh_dataset):
    shutil.rmtree(fresh_dataset.root / "grasp_label")
    shutil.rmtree(fresh_dataset.root / "collision_label")
    ds = GraspNetDataset(fresh_dataset.root)
    assert ds.frame(SCENE, 1).rgb.shape == (INTRINSICS.height, INTRINSICS.width, 3)
    with pytest.raises(DatasetError, match="003_labels.npz"):
        ds.grasp_labels(3)
    with pytest.raises(DatasetError, match="collision_labels.npz"):
        ds.load_grasps(SCENE, 0)


def test_label_cache_is_bounded(tiny_dataset, monkeypatch):
    loads = []
    real_load = np.load
    monkeypatch.setattr(np, "load", lambda path, *a, **k: loads.append(str(path)) or real_load(path, *a, **k))
    ds = GraspNetDataset(tiny_dataset.root, label_cache_size=1)
    first = ds.grasp_labels(3)
    assert ds.grasp_labels(3) is first and len(loads) == 1  # cached
    ds.grasp_labels(7)
    ds.grasp_labels(3)  # evicted by 7, read again
    assert len(loads) == 3


# -------------------------------------------------------------------------------------- label dtypes


def _rewrite_labels(ds: GraspNetDataset, obj_id: int, **changes) -> dict:
    path = ds.layout.grasp_label(obj_id)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update(changes)
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return arrays


def test_float16_labels_load_as_float32(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    with np.load(ds.layout.grasp_label(7)) as npz:
        original = {k: npz[k] for k in npz.files}
    half = {k: original[k].astype(np.float16) for k in ("points", "offsets", "scores")}
    _rewrite_labels(ds, 7, collision=original["collision"].astype(np.uint8), **half)
    labels = ds.grasp_labels(7)
    for key in ("points", "offsets", "scores"):
        assert getattr(labels, key).dtype == np.float32, key
        np.testing.assert_array_equal(getattr(labels, key), half[key].astype(np.float32))
    assert labels.collision.dtype == bool
    np.testing.assert_array_equal(labels.collision, original["collision"])
    grasps = ds.load_grasps(SCENE, 0)
    expected_score = 1.1 - float(np.float16(0.1))
    np.testing.assert_allclose(grasps.scores[grasps.object_ids == 7], [expected_score], atol=1e-6)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("points", np.zeros((3, 2), np.float32), "'points'"),
        ("points", np.zeros((3, 3), np.int64), "'points'"),
        ("offsets", np.zeros((3, 300, 12, 4), np.float32), "'offsets'"),
        ("scores", np.zeros((2, 300, 12, 4), np.float32), "'scores'"),
        ("collision", np.full((3, 300, 12, 4), 2, np.int64), "'collision'"),
    ],
)
def test_bad_label_arrays_name_the_key(fresh_dataset, key, value, message):
    ds = GraspNetDataset(fresh_dataset.root)
    _rewrite_labels(ds, 3, **{key: value})
    with pytest.raises(DatasetError, match=message) as info:
        ds.grasp_labels(3)
    assert "003_labels.npz" in str(info.value)


def test_label_file_missing_key(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    path = ds.layout.grasp_label(3)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files if k != "scores"}
    np.savez(path, **arrays)
    with pytest.raises(DatasetError, match="scores"):
        ds.grasp_labels(3)


def test_collision_label_shape_mismatch(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    arrays = [np.zeros((3, 300, 12, 4), bool), np.zeros((4, 300, 12, 4), bool)]
    np.savez(ds.layout.collision_label(SCENE), *arrays)
    with pytest.raises(DatasetError, match="object 7"):
        ds.load_grasps(SCENE, 0)
    np.savez(ds.layout.collision_label(SCENE), np.zeros((3, 300, 12, 5), bool), arrays[1])
    with pytest.raises(DatasetError, match="arr_0"):
        GraspNetDataset(fresh_dataset.root).collision_labels(SCENE)


# ----------------------------------------------------------------------------------------- bad inputs


def test_missing_root():
    with pytest.raises(DatasetError, match="no_such_dataset"):
        GraspNetDataset("/no_such_dataset")


def test_missing_frame_files_name_the_path(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    ds.layout.rgb(SCENE, 1).unlink()
    with pytest.raises(DatasetError, match=r"rgb/0001\.png"):
        ds.frame(SCENE, 1)
    with pytest.raises(DatasetError, match=r"meta/0005\.mat"):
        ds.object_poses(SCENE, 5)
    with pytest.raises(DatasetError, match=r"annotations/0005\.xml"):
        ds.object_poses(SCENE, 5, source="xml")
    with pytest.raises(DatasetError, match="scene_0009"):
        ds.ann_ids(9)
    with pytest.raises(DatasetError, match="object_id_list.txt"):
        ds.object_ids(9)
    with pytest.raises(DatasetError, match="nontextured.ply"):
        ds.model_mesh(42)
    with pytest.raises(InputError, match="'meta' or 'xml'"):
        ds.object_poses(SCENE, 0, source="json")


def test_meta_missing_key(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    path = ds.layout.meta(SCENE, 0)
    raw = scipy.io.loadmat(str(path))
    kept = {k: v for k, v in raw.items() if not k.startswith("_") and k != "factor_depth"}
    scipy.io.savemat(str(path), kept)
    with pytest.raises(DatasetError, match="factor_depth"):
        ds.frame(SCENE, 0)


def test_meta_bad_pose_shape(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    path = ds.layout.meta(SCENE, 0)
    raw = scipy.io.loadmat(str(path))
    raw["poses"] = raw["poses"][:, :, :1]
    scipy.io.savemat(str(path), {k: v for k, v in raw.items() if not k.startswith("_")})
    with pytest.raises(DatasetError, match="'poses'"):
        ds.object_poses(SCENE, 0)


def test_xml_missing_element(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    path = ds.layout.annotation(SCENE, 0)
    path.write_text(path.read_text().replace("ori_in_world", "orientation"))
    with pytest.raises(DatasetError, match="ori_in_world"):
        ds.object_poses(SCENE, 0, source="xml")


def test_depth_in_metres_where_mm_expected(fresh_dataset):
    """A depth PNG holding metres (0–2) where millimetres are expected is refused with a named error."""
    ds = GraspNetDataset(fresh_dataset.root)
    write_depth(ds.layout.depth(SCENE, 0), np.full((INTRINSICS.height, INTRINSICS.width), 1, np.uint16))
    with pytest.raises(InputError, match="metres"):
        ds.frame(SCENE, 0)


def test_frame_image_size_mismatch(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    write_depth(ds.layout.depth(SCENE, 0), np.full((INTRINSICS.height, INTRINSICS.width + 1), 500, np.uint16))
    with pytest.raises(InputError, match="sizes differ"):
        ds.frame(SCENE, 0)


# ------------------------------------------------------------------------------------- writer checks


def test_writer_rejects_bad_frames(fresh_dataset):
    writer = GraspNetWriter(fresh_dataset.root)
    rgb, depth, label = make_images(0)
    poses = poses_in_frame(0)
    with pytest.raises(InputError, match="uint16"):
        writer.write_frame(SCENE, 5, rgb, depth / 1000.0, label, poses, INTRINSICS)
    with pytest.raises(InputError, match="metres"):
        writer.write_frame(SCENE, 5, rgb, np.ones_like(depth), label, poses, INTRINSICS)
    with pytest.raises(InputError, match="intrinsics"):
        writer.write_frame(SCENE, 5, rgb[:, :-1], depth, label, poses, INTRINSICS)
    with pytest.raises(InputError, match="object_id_list"):
        writer.write_frame(SCENE, 5, rgb, depth, label, {3: poses[3]}, INTRINSICS)
    bad = {**poses, 3: np.diag([2.0, 1.0, 1.0, 1.0])}
    with pytest.raises(InputError, match="rigid"):
        writer.write_frame(SCENE, 5, rgb, depth, label, bad, INTRINSICS)
    with pytest.raises(InputError, match="without a pose"):
        writer.write_frame(SCENE + 1, 5, rgb, depth, label, {3: poses[3]}, INTRINSICS)
    assert not GraspNetDataset(fresh_dataset.root).layout.rgb(SCENE, 5).exists()
    with pytest.raises(InputError, match="3 objects|2 objects"):
        writer.write_collision_label(SCENE, [np.zeros((3, 300, 12, 4), bool)])
    with pytest.raises(InputError, match="'offsets'"):
        writer.write_grasp_label(3, np.zeros((3, 3)), np.zeros((3, 300, 12, 4)), np.zeros((3, 300, 12, 4)),
                                 np.zeros((3, 300, 12, 4), bool))


def test_writer_orders_objects_by_object_id_list(tmp_path):
    """Poses given in another order are written in object_id_list order (graspnetAPI pairs by position)."""
    writer = GraspNetWriter(tmp_path)
    writer.write_scene(0, [7, 3], INTRINSICS.matrix, np.eye(4)[None], np.eye(4))
    rgb, depth, label = make_images(0)
    poses = poses_in_frame(0)
    writer.write_frame(0, 0, rgb, depth, label, {3: poses[3], 7: poses[7]}, INTRINSICS)
    ds = GraspNetDataset(tmp_path)
    assert list(ds.object_poses(0, 0)) == [7, 3]
    assert list(ds.object_poses(0, 0, source="xml")) == [7, 3]


def test_one_and_zero_object_meta(tmp_path):
    """(3, 4, 1) poses survive (and MATLAB's squeezed (3, 4) reads too); a frame may hold no object."""
    from edgegrasp.data.meta import read_meta, write_meta

    write_meta(tmp_path / "one.mat", {5: np.eye(4)}, INTRINSICS.matrix)
    assert scipy.io.loadmat(str(tmp_path / "one.mat"))["poses"].shape == (3, 4, 1)
    assert read_meta(tmp_path / "one.mat").object_ids.tolist() == [5]
    squeezed = {"poses": np.eye(4)[:3], "cls_indexes": [[6]], "intrinsic_matrix": np.eye(3)}
    squeezed["factor_depth"] = 1000.0
    scipy.io.savemat(str(tmp_path / "squeezed.mat"), squeezed)
    assert read_meta(tmp_path / "squeezed.mat").object_ids.tolist() == [5]
    write_meta(tmp_path / "none.mat", {}, INTRINSICS.matrix)
    assert read_meta(tmp_path / "none.mat").poses.shape == (0, 4, 4)


def test_point_cloud_ply_model(fresh_dataset):
    """A ply holding only vertices (allowed by graspnetAPI's evaluator) gives model_points, not a mesh."""
    import trimesh

    ds = GraspNetDataset(fresh_dataset.root)
    points = np.random.default_rng(0).random((10, 3))
    ds.layout.model_ply(7).write_bytes(trimesh.PointCloud(points).export(file_type="ply"))
    np.testing.assert_allclose(ds.model_points(7), points)
    with pytest.raises(DatasetError, match="point cloud"):
        ds.model_mesh(7)


def test_meta_intrinsics_error_names_the_file(fresh_dataset):
    ds = GraspNetDataset(fresh_dataset.root)
    path = ds.layout.meta(SCENE, 0)
    raw = {k: v for k, v in scipy.io.loadmat(str(path)).items() if not k.startswith("_")}
    raw["intrinsic_matrix"] = np.array(raw["intrinsic_matrix"], dtype=np.float64)
    raw["intrinsic_matrix"][0, 1] = np.nan  # a NaN skew was accepted
    scipy.io.savemat(str(path), raw)
    with pytest.raises(DatasetError, match=f"{path.name}: key 'intrinsic_matrix'.*NaN"):
        ds.frame(SCENE, 0)
    with pytest.raises(DatasetError, match=path.name):
        ds.intrinsics(SCENE, 0)


def test_factor_depth_is_read_and_checked(fresh_dataset, tmp_path):
    from edgegrasp.data.meta import read_factor_depth, resolve_depth_scale

    ds = GraspNetDataset(fresh_dataset.root)
    path = ds.layout.meta(SCENE, 0)
    assert read_factor_depth(path) == 1000.0
    assert resolve_depth_scale(None, path) == 1000.0 and resolve_depth_scale(1000, path) == 1000.0
    assert resolve_depth_scale(None, tmp_path / "K.json") == 1000.0  # not a .mat: the default
    with pytest.raises(InputError, match="differs from factor_depth"):
        resolve_depth_scale(1.0, path)
    bad = tmp_path / "bad.mat"
    scipy.io.savemat(str(bad), {"factor_depth": np.array([[-4.0]])})
    with pytest.raises(DatasetError, match="bad.mat: key 'factor_depth'"):
        read_factor_depth(bad)
    garbage = tmp_path / "garbage.mat"
    garbage.write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 200)
    with pytest.raises(DatasetError, match="garbage.mat"):
        read_factor_depth(garbage)
    assert ds.expected_ann_ids(SCENE) == list(range(len(ds.camera_poses(SCENE))))


@pytest.mark.parametrize("content", [json.dumps({"train": [0]}).encode("utf-16"), b"[" * 100_000],
                         ids=["utf-16", "nested too deep"])
def test_splits_json_not_utf8_or_nested_too_deep_is_a_dataset_error(fresh_dataset, content):
    # these raised UnicodeDecodeError / RecursionError: read_splits caught only JSONDecodeError
    (fresh_dataset.root / "splits.json").write_bytes(content)
    with pytest.raises(DatasetError, match="splits.json: cannot be read"):
        GraspNetDataset(fresh_dataset.root).splits()


def test_layout_paths_are_graspnets_by_hand():
    """Every accessor of the layout spelled out by hand (GraspNet-1Billion's folder names, four-digit ids)."""
    from edgegrasp.data.layout import GraspNetLayout

    lay = GraspNetLayout(Path("/r"))
    cam = Path("/r/scenes/scene_0012/realsense")
    assert lay.camk(12) == cam / "camK.npy"
    assert lay.camera_poses(12) == cam / "camera_poses.npy"
    assert lay.cam0_wrt_table(12) == cam / "cam0_wrt_table.npy"
    assert lay.rgb(12, 3) == cam / "rgb/0003.png"
    assert lay.depth(12, 3) == cam / "depth/0003.png"
    assert lay.label(12, 3) == cam / "label/0003.png"
    assert lay.meta(12, 3) == cam / "meta/0003.mat"
    assert lay.annotation(scene_id=12, ann_id=3) == cam / "annotations/0003.xml"
    assert lay.model_ply(7) == Path("/r/models/007/nontextured.ply")
    assert lay.model_obj(7) == Path("/r/models/007/textured.obj")
    assert lay.model_sdf(7) == Path("/r/models/007/textured.sdf")
