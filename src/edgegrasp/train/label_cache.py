"""Per-object and per-scene grasp-label arrays, derived once and kept in memory by each loader worker.

A training frame needs, per visible object, its label points, μ, widths, view graspness and the scene's
collision flags. Only the pose and the random subset of label points change from frame to frame; the
rest is a function of the object (μ, widths) or of the (scene, object) pair (collisions, view
graspness). Deriving it per frame re-read and re-decompressed the label files and rewrote ~18 MB per
object every step (1.5–2 s per frame on the 2-core box, the training loop's bottleneck); here it is
derived on first use and kept in two bounded LRU caches:

* :class:`ObjectLabels` per object: label points, μ with non-grasps at 0 (float16), finite widths
  (float16), the configurations view graspness counts (bool) — ~22 MB per object at Np = 300 on the
  300 × 12 × 4 grid;
* :class:`SceneObjectLabels` per scene: for each of its objects the scene-collision flags packed 8 to a
  byte along the depth axis (``np.packbits``, big-endian bit order) and the view graspness — ~1.5 MB per
  object at Np = 300.

The values are exactly those the per-frame derivation gave (same dtype conversions, same functions,
row-wise operations commute with taking a row subset); ``tests/train/test_label_cache.py`` checks it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import get_worker_info

from edgegrasp.data.graspnet import GraspNetDataset
from edgegrasp.errors import DatasetError
from edgegrasp.labels.graspness import view_graspness_of, view_grasps
from edgegrasp.utils.caches import InstanceCaches

WIDTH_OFFSET = 2
"""Index of the width in the last axis of GraspNet's label ``offsets`` ([angle, depth, width])."""


@dataclass(frozen=True)
class ObjectLabels:
    """One object's training labels in its model frame.

    Attributes:
        points: (Np, 3) float32 grasp centres, metres, model frame.
        friction: (Np, V, A, D) float16 tensor, minimum friction μ; 0 where the configuration is no grasp.
        widths: (Np, V, A, D) float16 tensor, widths, metres; 0 where the file holds a non-finite width.
        view_grasps: (Np, V, A, D) bool configurations the view graspness counts before scene
            collisions (:func:`edgegrasp.labels.graspness.view_grasps`).
    """

    points: np.ndarray
    friction: torch.Tensor
    widths: torch.Tensor
    view_grasps: np.ndarray


@dataclass(frozen=True)
class SceneObjectLabels:
    """The scene-dependent labels of one object in one scene.

    Attributes:
        collision_bits: (Np, V, A, ceil(D / 8)) uint8 tensor, scene-collision flags packed along the
            depth axis (``np.packbits(collision, axis=-1)``: depth d is bit 7 − d mod 8 of byte d // 8).
        view_graspness: (Np, V) float32 view graspness (reference C.2) with scene collisions removed.
    """

    collision_bits: torch.Tensor
    view_graspness: np.ndarray


def shareable(array: np.ndarray) -> torch.Tensor:
    """The array as a tensor, in shared memory inside a DataLoader worker (the training process then
    maps it instead of unpickling a copy each step; needs room in ``/dev/shm``)."""
    tensor = torch.from_numpy(np.ascontiguousarray(array))
    return tensor.share_memory_() if get_worker_info() is not None else tensor


def derive_object_labels(dataset: GraspNetDataset, obj_id: int, mu_threshold: float) -> ObjectLabels:
    """Read ``grasp_label/NNN_labels.npz`` and derive the object's training arrays.

    ``mu_threshold``: largest μ the view graspness counts (``labels.view_mu_threshold``).
    """
    labels = dataset.grasp_labels(obj_id)
    scores = labels.scores
    # datasets written before the label fix hold -inf widths where no object lies between the
    # fingers (never a grasp): make them 0 so no masked-out entry can turn a loss into NaN
    widths = np.nan_to_num(labels.offsets[..., WIDTH_OFFSET], nan=0.0, posinf=0.0, neginf=0.0)
    return ObjectLabels(
        points=labels.points,
        friction=shareable(np.where(scores > 0, scores, 0.0).astype(np.float16)),
        widths=shareable(widths.astype(np.float16)),
        view_grasps=view_grasps(scores, mu_threshold),
    )


def derive_scene_labels(
    dataset: GraspNetDataset, scene_id: int, objects: Callable[[int], ObjectLabels]
) -> dict[int, SceneObjectLabels]:
    """Per object id of the scene, its packed collision flags and view graspness.

    ``objects``: the object labels by id (the cache's, so a scene does not re-read its objects' files).

    Raises:
        DatasetError: the scene's collision file does not hold one array per object, or an array does
            not match its object's labels.
    """
    object_ids = dataset.object_ids(scene_id)
    collisions = dataset.collision_labels(scene_id)
    if len(collisions) != len(object_ids):
        raise DatasetError(
            f"scene {scene_id}: {len(collisions)} collision arrays for {len(object_ids)} objects"
        )
    out: dict[int, SceneObjectLabels] = {}
    for obj_id, collision in zip(object_ids, collisions):
        good = objects(int(obj_id)).view_grasps
        if collision.shape != good.shape:
            raise DatasetError(
                f"scene {scene_id}, object {obj_id}: collision labels {collision.shape} do not match "
                f"the object's grasp labels {good.shape}"
            )
        out[int(obj_id)] = SceneObjectLabels(
            collision_bits=shareable(np.packbits(collision, axis=-1)),
            view_graspness=view_graspness_of(good & ~collision),
        )
    return out


class LabelCache(InstanceCaches):
    """Bounded LRU caches of :class:`ObjectLabels` and per-scene :class:`SceneObjectLabels`.

    Args:
        dataset: the dataset the labels come from.
        mu_threshold: largest μ the view graspness counts (``labels.view_mu_threshold``).
        max_objects: objects kept (``data.label_cache_objects``; None = unbounded).
        max_scenes: scenes kept (``data.label_cache_scenes``; None = unbounded).

    Each DataLoader worker holds its own copy (forked into the worker, or pickled without its cached
    values under ``spawn`` / ``forkserver``).
    """

    def __init__(
        self, dataset: GraspNetDataset, mu_threshold: float, max_objects: int | None, max_scenes: int | None
    ) -> None:
        self.dataset = dataset
        self.mu_threshold = float(mu_threshold)
        # functools' LRU: a well-kept library; one per instance so workers do not share state
        self.add_cache("object_labels", "_object_labels", max_objects)
        self.add_cache("scene_labels", "_scene_labels", max_scenes)

    def _object_labels(self, obj_id: int) -> ObjectLabels:
        return derive_object_labels(self.dataset, obj_id, self.mu_threshold)

    def _scene_labels(self, scene_id: int) -> dict[int, SceneObjectLabels]:
        return derive_scene_labels(self.dataset, scene_id, self.object_labels)
