"""Typed training samples and batches (numpy per frame, torch per batch).

One :class:`TrainSample` is a frame's network inputs plus its labels: per-point objectness and
graspness, the graspable-object mask at the network image size, and the grasp labels of its objects
(posed into the camera frame) for the training-time matching of :mod:`edgegrasp.train.matching`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import torch

from edgegrasp.models.inputs import ModelInputs, PreparedFrame, collate_inputs


@dataclass(frozen=True)
class GraspLabelSet:
    """Grasp labels of one frame's objects.

    Attributes:
        points: (P, 3) float32 label grasp centres, metres, camera frame (after augmentation).
        object_index: (P,) int64 row of each point's object in ``rotations`` / ``object_ids``.
        rotations: (K, 3, 3) float32 object → camera rotations (improper after a mirror augmentation).
        friction: (P, V, A, D) float16 minimum friction μ per (view, angle, depth) in the *object's* label
            grid; 0 where there is no grasp or the gripper collides with the scene.
        widths: (P, V, A, D) float16 label widths, metres.
        view_graspness: (P, V) float32 view-wise graspness (reference C.2) in the object's views.
        object_ids: (K,) int64 dataset object ids.
    """

    points: np.ndarray
    object_index: np.ndarray
    rotations: np.ndarray
    friction: np.ndarray
    widths: np.ndarray
    view_graspness: np.ndarray
    object_ids: np.ndarray

    @classmethod
    def empty(cls, grid: tuple[int, int, int]) -> GraspLabelSet:
        """No labelled object (a frame without objects)."""
        v, a, d = grid
        return cls(
            np.zeros((0, 3), np.float32),
            np.zeros(0, np.int64),
            np.zeros((0, 3, 3), np.float32),
            np.zeros((0, v, a, d), np.float16),
            np.zeros((0, v, a, d), np.float16),
            np.zeros((0, v), np.float32),
            np.zeros(0, np.int64),
        )

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def rotated(self, rotation: np.ndarray) -> GraspLabelSet:
        """The labels after the camera-frame linear map ``rotation`` (3, 3) (rotation or mirror)."""
        r = np.asarray(rotation, dtype=np.float32)
        return replace(self, points=self.points @ r.T, rotations=np.einsum("ij,kjl->kil", r, self.rotations))

    def to_torch(self, device: torch.device | str) -> TorchGraspLabels:
        return TorchGraspLabels(
            **{
                f.name: torch.from_numpy(np.ascontiguousarray(getattr(self, f.name))).to(device)
                for f in fields(self)
            }
        )


@dataclass(frozen=True)
class TorchGraspLabels:
    """:class:`GraspLabelSet` as tensors on the training device (same fields and shapes)."""

    points: torch.Tensor
    object_index: torch.Tensor
    rotations: torch.Tensor
    friction: torch.Tensor
    widths: torch.Tensor
    view_graspness: torch.Tensor
    object_ids: torch.Tensor


@dataclass(frozen=True)
class TrainSample:
    """One training frame.

    Attributes:
        inputs: the network inputs of the frame (N points, image).
        objectness: (N,) int64 1 on object points (label image > 0), else 0.
        graspness: (N,) float32 point-wise graspness label (reference C.1).
        graspable_mask: (H, W) float32 1 on graspable objects, at the network image size.
        grasp_labels: the objects' grasp labels.
        scene_id, ann_id: the frame.
    """

    inputs: PreparedFrame
    objectness: np.ndarray
    graspness: np.ndarray
    graspable_mask: np.ndarray
    grasp_labels: GraspLabelSet
    scene_id: int
    ann_id: int


@dataclass(frozen=True)
class TrainBatch:
    """A collated batch.

    Attributes:
        inputs: batched network inputs.
        objectness: (B, N) int64.  graspness: (B, N) float32.  graspable_mask: (B, 1, H, W) float32.
        grasp_labels: per frame, the grasp labels (on the batch's device after :meth:`to`).
        frames: per frame, (scene_id, ann_id).
    """

    inputs: ModelInputs
    objectness: torch.Tensor
    graspness: torch.Tensor
    graspable_mask: torch.Tensor
    grasp_labels: tuple[GraspLabelSet | TorchGraspLabels, ...]
    frames: tuple[tuple[int, int], ...]

    @property
    def batch_size(self) -> int:
        return self.inputs.batch_size

    def to(self, device: torch.device | str) -> TrainBatch:
        labels = tuple(g.to_torch(device) if isinstance(g, GraspLabelSet) else g for g in self.grasp_labels)
        return TrainBatch(
            self.inputs.to(device),
            self.objectness.to(device),
            self.graspness.to(device),
            self.graspable_mask.to(device),
            labels,
            self.frames,
        )


def collate_samples(samples: Sequence[TrainSample]) -> TrainBatch:
    """Stack samples into a :class:`TrainBatch` (grasp labels stay per frame: their sizes differ)."""
    return TrainBatch(
        inputs=collate_inputs([s.inputs for s in samples]),
        objectness=torch.from_numpy(np.stack([s.objectness for s in samples])).long(),
        graspness=torch.from_numpy(np.stack([s.graspness for s in samples])).float(),
        graspable_mask=torch.from_numpy(np.stack([s.graspable_mask for s in samples]))[:, None].float(),
        grasp_labels=tuple(s.grasp_labels for s in samples),
        frames=tuple((s.scene_id, s.ann_id) for s in samples),
    )
