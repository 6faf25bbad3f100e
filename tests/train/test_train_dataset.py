"""The training dataset on the hand-made box scene: labels per point, grasp labels, augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from box_graspnet import BOX_SIZE_M, LABEL_POINTS, box_pose_in_camera, write_box_dataset

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.labels.graspness import point_graspness_map
from edgegrasp.train.augment import MIRROR_X, apply_transform, rotation_x
from edgegrasp.train.config import load_train_config
from edgegrasp.train.dataset import GraspNetTrainDataset, label_point_count, nearest_resize
from edgegrasp.train.samples import collate_samples
from edgegrasp.train.task import GraspTask

CFG = load_train_config("tiny", ["augment.enabled=false"])


def test_sample_labels_match_the_frame(box_dataset):
    ds = GraspNetTrainDataset(box_dataset, CFG, "train", augment=False)
    assert len(ds) == 2
    s = ds[0]
    n = CFG.model.input.num_points
    gn = GraspNetDataset(box_dataset)
    frame = gn.frame(0, 0)
    rows, cols = s.inputs.source_pixels.T
    assert s.inputs.points.shape == (n, 3) and s.objectness.shape == s.graspness.shape == (n,)
    assert np.array_equal(s.objectness, (frame.label[rows, cols] > 0).astype(np.int64))
    assert np.allclose(s.graspness, point_graspness_map(gn, 0, 0)[rows, cols])
    assert 0 < s.objectness.mean() < 1  # the workspace holds the box and some table
    # points lie where the depth image says
    assert np.allclose(s.inputs.points, frame.point_map()[rows, cols], atol=1e-6)
    h, w = CFG.model.input.image_height, CFG.model.input.image_width
    assert s.graspable_mask.shape == (h, w) and s.graspable_mask.max() == 1
    g = s.grasp_labels
    assert len(g) == label_point_count(LABEL_POINTS, CFG.labels) == 16 and g.object_ids.tolist() == [0]
    friction = g.scene_friction()
    assert friction.dtype == np.float16 and friction.shape == (16, 300, 12, 4)
    assert ((friction == 0) | (friction >= 0.2)).all()  # μ kept, collisions and non-grasps 0
    assert np.allclose(g.rotations[0], box_pose_in_camera()[:3, :3], atol=1e-6)
    # label points are on the posed box
    local = (g.points - box_pose_in_camera()[:3, 3]) @ box_pose_in_camera()[:3, :3]
    assert (np.abs(local) <= np.array(BOX_SIZE_M) / 2 + 1e-5).all()


def test_sampling_is_reproducible_per_epoch(box_dataset):
    ds = GraspNetTrainDataset(box_dataset, CFG, "train", augment=False)
    a, b = ds[1], ds[1]
    assert np.array_equal(a.inputs.points, b.inputs.points)
    ds.set_epoch(1)
    assert not np.array_equal(ds[1].inputs.points, a.inputs.points)


def test_mirror_and_rotation_move_everything_together(box_dataset):
    s = GraspNetTrainDataset(box_dataset, CFG, "train", augment=False)[0]
    linear = rotation_x(np.deg2rad(20.0)) @ MIRROR_X
    t = apply_transform(s, linear, mirrored=True)
    assert np.allclose(t.inputs.points, s.inputs.points @ linear.T, atol=1e-6)
    assert np.allclose(t.grasp_labels.points, s.grasp_labels.points @ linear.T, atol=1e-6)
    assert np.allclose(t.grasp_labels.rotations[0], linear @ s.grasp_labels.rotations[0], atol=1e-6)
    w = s.inputs.image.shape[2]
    assert np.allclose(t.inputs.pixels[:, 0], w - 1 - s.inputs.pixels[:, 0])
    assert np.array_equal(t.inputs.image, s.inputs.image[:, :, ::-1])
    assert np.array_equal(t.graspable_mask, s.graspable_mask[:, ::-1])
    # each point still looks at its own pixel: the mirrored image sampled at the mirrored pixel
    u, v = np.round(s.inputs.pixels).astype(int).T
    u2, v2 = np.round(t.inputs.pixels).astype(int).T
    assert np.array_equal(t.inputs.image[:, v2, u2], s.inputs.image[:, v, u])
    assert np.array_equal(t.objectness, s.objectness) and np.array_equal(t.inputs.colors, s.inputs.colors)
    with pytest.raises(ValueError, match="determinant"):
        apply_transform(s, linear, mirrored=False)


def test_frame_without_objects_trains(tmp_path):
    root = write_box_dataset(tmp_path / "empty", frames=1, with_object=False)
    ds = GraspNetTrainDataset(root, CFG, "train", augment=False)
    s = ds[0]
    assert s.objectness.sum() == 0 and len(s.grasp_labels) == 0 and s.graspable_mask.sum() == 0
    from edgegrasp.models import build_model

    task = GraspTask(build_model(CFG.model), CFG)
    out = task(collate_samples([s]))
    assert torch.isfinite(out["loss"]) and out["view"] == 0 and out["score"] == 0
    out["loss"].backward()


def test_nearest_resize_by_hand():
    m = np.arange(16).reshape(4, 4)
    assert nearest_resize(m, (2, 2)).tolist() == [[5, 7], [13, 15]]
    assert nearest_resize(m, (8, 8))[::2, ::2].tolist() == m.tolist()


def test_extra_datasets_join_the_training_frames(box_dataset, tmp_path):
    from dataclasses import replace

    from edgegrasp.train.dataset import MixedTrainDataset
    from edgegrasp.train.run import DistInfo, build_data

    extra = write_box_dataset(tmp_path / "extra", frames=3)
    cfg = replace(CFG, data=replace(CFG.data, extra_train_datasets=(str(extra),)))
    train_set, sampler, _ = build_data(cfg, box_dataset, DistInfo(rank=0, local_rank=0, world_size=1))
    main = GraspNetTrainDataset(box_dataset, CFG, "train", augment=False)
    assert isinstance(train_set, MixedTrainDataset) and len(train_set) == len(main) + 3 == len(sampler)
    # the main dataset's frames are drawn exactly as without extras; the extra's from its own seed stream
    assert np.array_equal(train_set[0].inputs.points, main[0].inputs.points)
    alone = GraspNetTrainDataset(extra, CFG, "train", augment=False)
    assert not np.array_equal(train_set[len(main)].inputs.points, alone[0].inputs.points)
    train_set.set_epoch(1)
    assert all(d.epoch == 1 for d in train_set.datasets)
    with pytest.raises(IndexError):
        train_set[len(train_set)]
    # a cache_dir gives every extra dataset a folder of its own
    cached = replace(cfg, data=replace(cfg.data, cache_dir=str(tmp_path / "cache")))
    mixed, _, _ = build_data(cached, box_dataset, DistInfo(rank=0, local_rank=0, world_size=1))
    assert mixed.datasets[1].graspness_cache.cache_dir == tmp_path / "cache" / "extra_1"
