"""The ``tiny`` preset end to end through the CLI, read back with ``GraspNetDataset`` and checked for
consistency: label masks vs depth vs poses vs meshes, grasp labels vs collision labels, resume, shards."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import InputError
from edgegrasp.synth.objects import LibraryRequest, build_library
from edgegrasp.synth.pipeline import plan_scenes, run_synth, scene_marker
from edgegrasp.synth.presets import TINY, SceneCounts, get_preset
from edgegrasp.synth.sdf import surface_distance

NOISY_SURFACE_TOL_M = 0.004
"""Median distance of noisy back-projected object pixels to their posed mesh (noise σ ≈ 0.3–1 mm, edges)."""


@pytest.fixture(scope="module")
def tiny(tiny_synth):
    return tiny_synth


def test_layout_and_splits(tiny):
    ds = GraspNetDataset(tiny)
    assert ds.splits()["train"] == [0] and ds.splits()["test_seen"] == [1]
    assert ds.scenes_on_disk() == [0, 1]
    for scene in (0, 1):
        assert ds.ann_ids(scene) == [0, 1]
        assert 2 <= len(ds.object_ids(scene)) <= 3
        np.testing.assert_allclose(ds.camera_poses(scene)[0], np.eye(4), atol=1e-12)
    assert (tiny / "preview.png").is_file()
    library = json.loads((tiny / "object_library.json").read_text())
    assert [o["split"] for o in library["objects"]] == ["seen"] * 3


def test_frames_agree_with_poses_and_meshes(tiny):
    ds = GraspNetDataset(tiny)
    for scene in (0, 1):
        table_from_cam0 = ds.cam0_wrt_table(scene)
        for ann in ds.ann_ids(scene):
            frame = ds.frame(scene, ann)
            assert frame.rgb.shape == (360, 640, 3) and frame.depth.shape == (360, 640)
            poses = ds.object_poses(scene, ann)
            xml_poses = ds.object_poses(scene, ann, source="xml")
            points = frame.point_map()
            for obj_id, pose in poses.items():
                np.testing.assert_allclose(xml_poses[obj_id], pose, atol=1e-4)
                mask = (frame.label == obj_id + 1) & (frame.depth > 0)
                assert mask.sum() > 50, f"object {obj_id} barely visible"
                mesh = ds.model_mesh(obj_id).copy().apply_transform(pose)  # camera frame
                sample = points[mask][:: max(1, mask.sum() // 500)]
                dist = surface_distance(mesh, sample)
                assert np.median(dist) < NOISY_SURFACE_TOL_M
                # the object rests on the table: its lowest point in the table frame is near z = 0
                table_pose = table_from_cam0 @ ds.camera_poses(scene)[ann] @ pose
                lowest = (ds.model_points(obj_id) @ table_pose[:3, :3].T + table_pose[:3, 3])[:, 2].min()
                assert -0.002 < lowest < 0.003


def test_label_grasps_sit_on_their_objects_and_avoid_the_table(tiny):
    ds = GraspNetDataset(tiny)
    for scene in (0, 1):
        collisions = ds.collision_labels(scene)
        for obj_id, coll in zip(ds.object_ids(scene), collisions):
            labels = ds.grasp_labels(obj_id)
            good = (labels.scores > 0) & ~labels.collision
            assert not (~coll & ~good).any()  # scene-free implies object-level good
            assert (~coll).sum() > 0
        grasps = ds.load_grasps(scene, 0)
        assert len(grasps) > 100
        poses = ds.object_poses(scene, 0)
        cam_to_table = ds.cam0_wrt_table(scene)
        for obj_id in np.unique(grasps.object_ids):
            sel = grasps.object_ids == obj_id
            mesh = ds.model_mesh(int(obj_id)).copy().apply_transform(poses[int(obj_id)])
            dist = surface_distance(mesh, grasps.translations[sel][:200])
            assert np.max(dist) < 2e-3  # grasp centres are surface label points
        tips = grasps.translations + grasps.depths[:, None] * grasps.rotations[:, :, 0]
        assert ((tips @ cam_to_table[:3, :3].T + cam_to_table[:3, 3])[:, 2] > -1e-6).all()
        assert (grasps.widths <= 0.1 + 1e-6).all()


def test_rerun_skips_and_shard_reproduces_a_scene(tiny, tmp_path):
    summary = run_synth(tiny, TINY, progress=False)
    assert summary.objects_made == 0 and summary.scenes_made == 0 and summary.scenes_skipped == 2
    # delete scene 1 and rebuild only it, as a shard would: the same files come back
    copy = tmp_path / "copy"
    shutil.copytree(tiny, copy)
    coll_before = (tiny / "collision_label" / "scene_0001" / "collision_labels.npz").read_bytes()
    shutil.rmtree(copy / "scenes" / "scene_0001")
    shutil.rmtree(copy / "collision_label" / "scene_0001")
    scene_marker(copy, 1).unlink()
    summary = run_synth(copy, TINY, scene_range=(1, 2), progress=False)
    assert summary.scenes_made == 1 and summary.objects_made == 0
    after = GraspNetDataset(copy)
    before = GraspNetDataset(tiny)
    np.testing.assert_array_equal(after.collision_labels(1)[0], before.collision_labels(1)[0])
    for k, v in before.object_poses(1, 1).items():
        np.testing.assert_allclose(after.object_poses(1, 1)[k], v, atol=1e-12)
    np.testing.assert_array_equal(after.frame(1, 1).depth, before.frame(1, 1).depth)
    assert len(coll_before) > 0


def test_a_different_config_in_the_same_folder_is_refused(tiny):
    with pytest.raises(InputError, match="different configuration"):
        run_synth(tiny, TINY.with_overrides(views=3), progress=False)


def test_a_random_look_dataset_made_before_the_robot_cell_parts_is_not_resumed_with_them(tmp_path):
    """A stored recipe without the fields of parts added later was made without those parts: resuming it
    with today's defaults (which draw them) would mix scenes, so it is refused; a plain one is not."""
    import json

    from edgegrasp.synth.appearance import FIXTURE_FIELDS_ADDED_OFF
    from edgegrasp.synth.pipeline import _check_config, state_dir

    for mode, refused in (("random", True), ("plain", False)):
        root = tmp_path / mode
        config = TINY.with_overrides(appearance=mode)
        state_dir(root).mkdir(parents=True)
        stored = json.loads(json.dumps(config.to_dict(), default=list))
        for name in FIXTURE_FIELDS_ADDED_OFF:
            del stored["appearance"]["fixtures"][name]
        (state_dir(root) / "config.json").write_text(json.dumps(stored))
        if refused:
            with pytest.raises(InputError, match="different configuration"):
                _check_config(root, config)
        else:
            _check_config(root, config)


def test_scene_plans_are_seeded_and_respect_splits():
    library, _ = build_library(LibraryRequest(num_seen=4, num_similar=2, num_novel=2), seed=0)
    cfg = replace(TINY, scenes=SceneCounts(4, 2, 1, 1), objects_per_scene=(2, 3))
    plans = plan_scenes(cfg, library)
    assert plans == plan_scenes(cfg, library)
    split_of = {e.obj_id: e.split for e in library}
    want = {"train": "seen", "test_seen": "seen", "test_similar": "similar", "test_novel": "novel"}
    for p in plans:
        assert {split_of[i] for i in p.object_ids} == {want[p.split]}
    assert [p.split for p in plans] == ["train"] * 4 + ["test_seen"] * 2 + ["test_similar", "test_novel"]


def test_presets_and_overrides():
    small = get_preset("small")
    assert small.scenes.total == 100 and small.views == 16 and small.labels.max_points == 300
    cfg = small.with_overrides(scenes=20, resolution=(320, 180), points_per_object=10, objects=6, seed=4)
    assert cfg.scenes.total == 20 and cfg.scenes.train >= 1
    assert (cfg.width, cfg.height, cfg.labels.max_points, cfg.library.num_seen, cfg.seed) == (
        320,
        180,
        10,
        6,
        4,
    )
    with pytest.raises(InputError):
        get_preset("huge")
