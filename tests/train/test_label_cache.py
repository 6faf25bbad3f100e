"""The cached label path (:mod:`edgegrasp.train.label_cache`) against the per-frame derivation it
replaced: the same labels, entry for entry, and the same loss trajectory of a seeded training run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from box_graspnet import LABEL_POINTS
from torch.utils.data import DataLoader

from edgegrasp.geometry.workspace import workspace_mask_from_segmentation
from edgegrasp.labels.graspness import view_graspness
from edgegrasp.models.build import build_model
from edgegrasp.models.inputs import prepare_frame
from edgegrasp.train.config import load_train_config
from edgegrasp.train.dataset import GraspNetTrainDataset, label_point_count
from edgegrasp.train.samples import GraspLabelSet, collate_samples
from edgegrasp.train.task import GraspTask

SUBSET = load_train_config("tiny", ["augment.enabled=false"])
"""The box object's 48 label points → a random subset of 16 per frame (GSNet's max(Np/4, min))."""
EVERY_POINT = load_train_config("tiny", ["augment.enabled=false", "labels.min_grasp_points=100000"])
"""Every label point per frame (the cached tensors are handed on without a copy)."""
WIDTH = 2


def reference_labels(dataset, scene_id, ann_id, segment, cfg, rng) -> GraspLabelSet:
    """The per-frame derivation of the first training loop (friction with collisions baked in)."""
    object_ids = dataset.object_ids(scene_id)
    collisions = dataset.collision_labels(scene_id)
    poses = dataset.object_poses(scene_id, ann_id)
    counts = np.bincount(segment, minlength=max(object_ids, default=0) + 2)
    parts = {k: [] for k in ("points", "index", "rot", "mu", "w", "vg", "ids")}
    for obj_id, collision in zip(object_ids, collisions):
        if counts[obj_id + 1] < cfg.labels.min_object_points or obj_id not in poses:
            continue
        labels = dataset.grasp_labels(obj_id)
        rows = np.sort(
            rng.choice(labels.num_points, label_point_count(labels.num_points, cfg.labels), replace=False)
        )
        scores, coll = labels.scores[rows], collision[rows]
        pose = poses[obj_id]
        parts["points"].append((labels.points[rows] @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32))
        parts["index"].append(np.full(len(rows), len(parts["ids"]), dtype=np.int64))
        parts["rot"].append(pose[:3, :3].astype(np.float32))
        parts["mu"].append(np.where((scores > 0) & ~coll, scores, 0.0).astype(np.float16))
        widths = np.nan_to_num(labels.offsets[rows, ..., WIDTH], nan=0.0, posinf=0.0, neginf=0.0)
        parts["w"].append(widths.astype(np.float16))
        parts["vg"].append(view_graspness(scores, coll, cfg.labels.view_mu_threshold))
        parts["ids"].append(np.int64(obj_id))
    return GraspLabelSet.from_arrays(
        np.concatenate(parts["points"]),
        np.concatenate(parts["index"]),
        np.stack(parts["rot"]),
        np.concatenate(parts["mu"]),
        np.concatenate(parts["w"]),
        np.concatenate(parts["vg"]),
        np.array(parts["ids"], dtype=np.int64),
    )


class ReferenceLabelDataset(GraspNetTrainDataset):
    """The training dataset with the grasp labels of :func:`reference_labels` (same random draws)."""

    def __getitem__(self, index):
        sample = super().__getitem__(index)
        scene_id, ann_id = self.frames[index]
        rng = np.random.default_rng([self.cfg.loop.seed, self.epoch, index])
        # replay the draws load_sample makes before the labels: the point sampling of prepare_frame
        frame = self.dataset.frame(scene_id, ann_id)
        cam_to_table = self.dataset.cam0_wrt_table(scene_id) @ self.dataset.camera_pose(scene_id, ann_id)
        workspace = workspace_mask_from_segmentation(frame.point_map(), frame.label, cam_to_table)
        frame = frame.with_mask(workspace if workspace.any() else None)
        prepared = prepare_frame(frame, self.cfg.model.input, rng)
        assert np.array_equal(prepared.points, sample.inputs.points)
        segment = frame.label[prepared.source_pixels[:, 0], prepared.source_pixels[:, 1]].astype(np.int64)
        labels = reference_labels(self.dataset, scene_id, ann_id, segment, self.cfg, rng)
        return type(sample)(**{**sample.__dict__, "grasp_labels": labels})


def assert_same_labels(got: GraspLabelSet, want: GraspLabelSet) -> None:
    for name in ("points", "object_index", "rotations", "view_graspness", "object_ids"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    np.testing.assert_array_equal(got.scene_friction(), want.scene_friction())
    np.testing.assert_array_equal(got.widths(), want.widths())


@pytest.mark.parametrize("cfg", [SUBSET, EVERY_POINT], ids=["subset", "every-point"])
def test_cached_labels_equal_the_per_frame_derivation(box_dataset, cfg):
    cached = GraspNetTrainDataset(box_dataset, cfg, "train", augment=False)
    reference = ReferenceLabelDataset(box_dataset, cfg, "train", augment=False)
    for epoch in (0, 1):
        cached.set_epoch(epoch)
        reference.set_epoch(epoch)
        for i in range(len(cached)):
            got, want = cached[i].grasp_labels, reference[i].grasp_labels
            assert len(got) == (
                label_point_count(LABEL_POINTS, cfg.labels) if cfg is SUBSET else LABEL_POINTS
            )
            assert_same_labels(got, want)
    # the scene collisions are really applied: some labelled grasps are removed by them
    labels = cached[0].grasp_labels
    assert (labels.objects[0].friction.numpy() > 0).sum() > (labels.scene_friction() > 0).sum()


def test_worker_labels_come_through_shared_memory_unchanged(box_dataset):
    ds = GraspNetTrainDataset(box_dataset, EVERY_POINT, "train", augment=False)
    in_process = [collate_samples([ds[i]]) for i in range(len(ds))]
    loader = DataLoader(ds, batch_size=1, num_workers=1, collate_fn=collate_samples)
    for got, want in zip(loader, in_process, strict=True):
        assert got.grasp_labels[0].objects[0].friction.is_shared()
        assert_same_labels(got.grasp_labels[0], want.grasp_labels[0])


def _loss_trajectory(dataset, steps: int) -> list[dict[str, float]]:
    torch.manual_seed(0)
    cfg = dataset.cfg
    task = GraspTask(build_model(cfg.model), cfg)
    optimizer = torch.optim.Adam(task.parameters(), lr=cfg.optim.lr)
    out = []
    for step in range(steps):
        batch = collate_samples([dataset[step % len(dataset)]])
        losses = task(batch, generator=torch.Generator().manual_seed(step))
        optimizer.zero_grad()
        losses["loss"].backward()
        optimizer.step()
        out.append({k: float(v.detach()) for k, v in losses.items()})
    return out


def test_seeded_loss_trajectory_equals_the_reference_loop(box_dataset):
    cached = _loss_trajectory(GraspNetTrainDataset(box_dataset, SUBSET, "train", augment=False), 6)
    reference = _loss_trajectory(ReferenceLabelDataset(box_dataset, SUBSET, "train", augment=False), 6)
    assert max(step["score"] for step in cached) > 0  # the grasp labels take part in the losses
    for got, want in zip(cached, reference, strict=True):
        assert got.keys() == want.keys()
        for key in got:
            assert got[key] == pytest.approx(want[key], rel=1e-6, abs=1e-9), key
