"""A torch ``Dataset`` over a GraspNet-layout dataset (GraspNet-1Billion or ``edgegrasp synth`` output).

Per frame (reference C, D.1, D.6):

* inputs: :func:`edgegrasp.models.inputs.prepare_frame` on the frame restricted to GraspNet's workspace
  mask (the objects' box in the table frame + 2 cm; the whole depth image for a frame without objects);
* objectness: label image > 0 at each point's pixel;
* point graspness: :func:`edgegrasp.labels.graspness.compute_point_graspness_map` at each point's
  pixel, cached per frame on disk in the dataset or in ``data.cache_dir``
  (:class:`edgegrasp.train.graspness_cache.GraspnessCache`);
* graspable mask: label image > 0, nearest-resized to the network image (supervises Ĝ);
* grasp labels: for each object with at least ``labels.min_object_points`` sampled points, a random
  subset of its label points (GSNet: max(Np/4, 300)), its friction, its scene collisions (packed bits,
  applied where training gathers the labels), its widths and its view graspness, posed into the camera
  frame; what is per object or per scene is derived once per worker
  (:class:`edgegrasp.train.label_cache.LabelCache`, bounded by ``data.label_cache_objects`` /
  ``data.label_cache_scenes``);
* augmentation (training only): :mod:`edgegrasp.train.augment`.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import ConcatDataset, Dataset

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.geometry.rotations import apply_transform as transform_points
from edgegrasp.models.config import HeadsConfig, InputConfig
from edgegrasp.models.inputs import prepare_frame
from edgegrasp.train.augment import augment_sample
from edgegrasp.train.config import LabelConfig, TrainConfig
from edgegrasp.train.graspness_cache import GraspnessCache
from edgegrasp.train.label_cache import LabelCache
from edgegrasp.train.samples import GraspLabelSet, ObjectGraspArrays, TrainSample


class DEFAULT:
    """Marker: use the config's value."""


def nearest_resize(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H0, W0) array → (H, W) by nearest pixel centres (pixel-centre convention)."""
    h0, w0 = mask.shape
    h, w = size
    rows = np.minimum(((np.arange(h) + 0.5) * h0 / h).astype(np.int64), h0 - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * w0 / w).astype(np.int64), w0 - 1)
    return mask[rows[:, None], cols[None, :]]


def label_point_count(num_points: int, cfg: LabelConfig) -> int:
    """How many of an object's label points a frame keeps: min(max(Np · fraction, minimum), Np)."""
    return min(max(int(num_points * cfg.grasp_point_fraction), cfg.min_grasp_points), num_points)


def frame_grasp_labels(
    labels: LabelCache,
    scene_id: int,
    ann_id: int,
    point_segment: np.ndarray,
    cfg: LabelConfig,
    heads: HeadsConfig,
    rng: np.random.Generator,
) -> GraspLabelSet:
    """Grasp labels of the objects seen in a frame (camera frame, before augmentation).

    Args:
        labels: the per-object and per-scene label arrays (:mod:`edgegrasp.train.label_cache`).
        point_segment: (N,) int label-image value at each sampled point (0 = background, k = object k−1).
    """
    dataset = labels.dataset
    object_ids = dataset.object_ids(scene_id)
    scene = labels.scene_labels(int(scene_id))
    poses = dataset.object_poses(scene_id, ann_id)
    counts = np.bincount(point_segment, minlength=max(object_ids, default=0) + 2)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("points", "index", "rot", "vg", "ids")}
    arrays: list[ObjectGraspArrays] = []
    for obj_id in object_ids:
        if counts[obj_id + 1] < cfg.min_object_points or obj_id not in poses:
            continue
        obj, in_scene = labels.object_labels(int(obj_id)), scene[int(obj_id)]
        num_points = len(obj.points)
        rows = np.sort(rng.choice(num_points, label_point_count(num_points, cfg), replace=False))
        if len(rows) == num_points:  # rows = 0..Np-1: hand on the cached tensors themselves
            arrays.append(ObjectGraspArrays(obj.friction, obj.widths, in_scene.collision_bits))
        else:
            picked = torch.from_numpy(rows)
            arrays.append(
                ObjectGraspArrays(obj.friction[picked], obj.widths[picked], in_scene.collision_bits[picked])
            )
        pose = poses[obj_id]
        parts["points"].append(transform_points(pose, obj.points[rows]).astype(np.float32))
        parts["index"].append(np.full(len(rows), len(parts["ids"]), dtype=np.int64))
        parts["rot"].append(pose[:3, :3].astype(np.float32))
        parts["vg"].append(in_scene.view_graspness[rows])
        parts["ids"].append(np.int64(obj_id))
    if not parts["ids"]:
        return GraspLabelSet.empty(heads.grid.shape)
    return GraspLabelSet(
        points=np.concatenate(parts["points"]),
        object_index=np.concatenate(parts["index"]),
        rotations=np.stack(parts["rot"]),
        view_graspness=np.concatenate(parts["vg"]),
        object_ids=np.array(parts["ids"], dtype=np.int64),
        objects=tuple(arrays),
    )


def load_sample(
    dataset: GraspNetDataset,
    scene_id: int,
    ann_id: int,
    cfg: TrainConfig,
    rng: np.random.Generator,
    augment: bool,
    graspness_cache: GraspnessCache | None = None,
    label_cache: LabelCache | None = None,
) -> TrainSample:
    """Read, sample, label and (optionally) augment one frame.

    ``graspness_cache``: where the frame's point-graspness map is cached (None: in the dataset).
    ``label_cache``: the derived label arrays kept between frames (None: derived for this frame only).
    """
    frame = dataset.frame(scene_id, ann_id)
    workspace = dataset.workspace_mask(scene_id, ann_id, frame)
    frame = frame.with_mask(workspace if workspace.any() else None)  # no object: the whole depth image
    input_cfg: InputConfig = cfg.model.input
    prepared = prepare_frame(frame, input_cfg, rng)
    rows, cols = prepared.source_pixels[:, 0], prepared.source_pixels[:, 1]
    segment = frame.label[rows, cols].astype(np.int64)
    cache = graspness_cache if graspness_cache is not None else GraspnessCache(dataset)
    if label_cache is None:
        label_cache = LabelCache(dataset, cfg.labels.view_mu_threshold, max_objects=None, max_scenes=None)
    graspness = cache.load(scene_id, ann_id, frame.depth.shape)[rows, cols].astype(np.float32)
    graspable = nearest_resize(frame.label > 0, (input_cfg.image_height, input_cfg.image_width))
    sample = TrainSample(
        inputs=prepared,
        objectness=(segment > 0).astype(np.int64),
        graspness=graspness,
        graspable_mask=graspable.astype(np.float32),
        grasp_labels=frame_grasp_labels(
            label_cache, scene_id, ann_id, segment, cfg.labels, cfg.model.heads, rng
        ),
        scene_id=int(scene_id),
        ann_id=int(ann_id),
    )
    return augment_sample(sample, cfg.augment, rng) if augment else sample


class GraspNetTrainDataset(Dataset):
    """Frames of one split as :class:`TrainSample` s.

    Args:
        root: dataset root (GraspNet layout).
        cfg: training config (model inputs, labels, augmentation, camera).
        split: split whose scenes are used (only scenes present on disk).
        augment: apply the augmentation (training) or not (validation).
        max_frames: keep only the first this many frames (0 = all).
        cache_dir: graspness cache folder (default: ``cfg.data.cache_dir``).
        seed_key: appended to the sampling seed (distinct streams for the datasets of a
            :class:`MixedTrainDataset`; empty for the main dataset).

    Raises:
        DatasetError: no frame of ``split`` on disk.
        OutputError: the graspness cache (the dataset's, or ``data.cache_dir``) cannot be written and
            not every frame is cached in it (see :mod:`edgegrasp.train.graspness_cache`).

    Sampling is reproducible: frame ``i`` of epoch ``e`` uses the generator seeded with
    ``(loop.seed, e, i, *seed_key)``; call :meth:`set_epoch` at the start of every epoch.
    """

    def __init__(
        self,
        root,
        cfg: TrainConfig,
        split: str,
        augment: bool,
        max_frames: int = 0,
        cache_dir: str | None | type[DEFAULT] = DEFAULT,
        seed_key: tuple[int, ...] = (),
    ) -> None:
        self.cfg = cfg
        self.seed_key = tuple(int(k) for k in seed_key)
        self.dataset = GraspNetDataset(root, cfg.data.camera)
        on_disk = set(self.dataset.scenes_on_disk())
        scenes = [s for s in self.dataset.scene_ids(split) if s in on_disk]
        self.frames = [(s, a) for s in scenes for a in self.dataset.ann_ids(s)]
        if max_frames:
            self.frames = self.frames[:max_frames]
        if not self.frames:
            raise DatasetError(
                f"{self.dataset.root}: no frames of split {split!r} on disk "
                f"(scenes on disk: {sorted(on_disk)[:10]})"
            )
        cache_dir = cfg.data.cache_dir if cache_dir is DEFAULT else cache_dir
        self.graspness_cache = GraspnessCache(self.dataset, cache_dir)
        self.graspness_cache.require_writable(self.frames)
        if augment:  # the training set (validation frames do not use the maps)
            self.graspness_cache.report_missing(self.frames, split)
        self.label_cache = LabelCache(
            self.dataset,
            cfg.labels.view_mu_threshold,
            max_objects=cfg.data.label_cache_objects,
            max_scenes=cfg.data.label_cache_scenes,
        )
        self.augment = augment
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> TrainSample:
        scene_id, ann_id = self.frames[index]
        rng = np.random.default_rng([self.cfg.loop.seed, self.epoch, index, *self.seed_key])
        return load_sample(
            self.dataset,
            scene_id,
            ann_id,
            self.cfg,
            rng,
            self.augment,
            self.graspness_cache,
            self.label_cache,
        )


class MixedTrainDataset(ConcatDataset):
    """The frames of several :class:`GraspNetTrainDataset` s, one dataset after the other
    (``data.extra_train_datasets``): torch's ``ConcatDataset`` (index ``i`` < len(first) is frame ``i``
    of the first dataset, the next indices the second's, …) whose :meth:`set_epoch` reaches all of them.
    ``datasets[0]`` is the main dataset (the run's ``--dataset``).
    """

    datasets: list[GraspNetTrainDataset]

    def set_epoch(self, epoch: int) -> None:
        for d in self.datasets:
            d.set_epoch(epoch)
