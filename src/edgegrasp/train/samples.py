"""Typed training samples and batches (numpy per frame, torch per batch).

One :class:`TrainSample` is a frame's network inputs plus its labels: per-point objectness and
graspness, the graspable-object mask at the network image size, and the grasp labels of its objects
(posed into the camera frame) for the training-time matching of :mod:`edgegrasp.train.matching`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from edgegrasp.models.inputs import ModelInputs, PreparedFrame, collate_inputs


@dataclass(frozen=True)
class ObjectGraspArrays:
    """The per-configuration labels of one object's label points in one frame (CPU or device tensors).

    Attributes:
        friction: (Pk, V, A, D) float16 minimum friction μ per (view, angle, depth) in the *object's*
            label grid; 0 where there is no grasp.
        widths: (Pk, V, A, D) float16 label widths, metres.
        collision_bits: (Pk, V, A, ceil(D / 8)) uint8 scene-collision flags packed along the depth axis
            (``np.packbits(collision, axis=-1)``), or None when ``friction`` has them at 0 already. The
            friction label of a configuration is ``friction`` where its flag is clear, else 0; training
            applies the flags at the entries it gathers (cheaper than rewriting the arrays every frame).

    They are tensors so that a DataLoader worker hands the arrays of its label cache to the training
    process through shared memory instead of pickling ~20 MB per object and step.
    """

    friction: torch.Tensor
    widths: torch.Tensor
    collision_bits: torch.Tensor | None = None

    def __len__(self) -> int:
        return int(self.friction.shape[0])

    def scene_friction(self) -> torch.Tensor:
        """(Pk, V, A, D) float16 μ with the scene collisions at 0."""
        if self.collision_bits is None:
            return self.friction
        collided = unpack_depth_bits(self.collision_bits, self.friction.shape[-1])
        return self.friction.masked_fill(collided, 0)

    def to(self, device: torch.device | str) -> ObjectGraspArrays:
        bits = None if self.collision_bits is None else self.collision_bits.to(device)
        return ObjectGraspArrays(self.friction.to(device), self.widths.to(device), bits)


BIT_SHIFTS = torch.arange(7, -1, -1, dtype=torch.uint8)
"""Shifts that bring bits 0..7 of a byte packed by ``np.packbits`` (big-endian bit order) to bit 0."""


def unpack_depth_bits(packed: torch.Tensor, depths: int) -> torch.Tensor:
    """(..., ceil(D / 8)) uint8 flags packed by ``np.packbits(axis=-1)`` → (..., D) bool."""
    bits = (packed.unsqueeze(-1) >> BIT_SHIFTS.to(packed.device)) & 1  # (..., bytes, 8)
    return bits.flatten(-2)[..., :depths].bool()


@dataclass(frozen=True)
class GraspLabelSet:
    """Grasp labels of one frame's objects.

    Attributes:
        points: (P, 3) float32 label grasp centres, metres, camera frame (after augmentation); the
            points of each object are consecutive, in ``objects`` order.
        object_index: (P,) int64 row of each point's object in ``rotations`` / ``object_ids`` /
            ``objects`` (non-decreasing).
        rotations: (K, 3, 3) float32 object → camera rotations (improper after a mirror augmentation).
        view_graspness: (P, V) float32 view-wise graspness (reference C.2) in the object's views.
        object_ids: (K,) int64 dataset object ids.
        objects: per object, its per-configuration labels (:class:`ObjectGraspArrays`).
    """

    points: np.ndarray
    object_index: np.ndarray
    rotations: np.ndarray
    view_graspness: np.ndarray
    object_ids: np.ndarray
    objects: tuple[ObjectGraspArrays, ...]

    @classmethod
    def from_arrays(
        cls,
        points: np.ndarray,
        object_index: np.ndarray,
        rotations: np.ndarray,
        friction: np.ndarray,
        widths: np.ndarray,
        view_graspness: np.ndarray,
        object_ids: np.ndarray,
        collision_bits: np.ndarray | None = None,
    ) -> GraspLabelSet:
        """The label set of arrays over all P points (``friction``, ``widths``: (P, V, A, D) float16)."""
        index = np.asarray(object_index, dtype=np.int64)
        if len(index) and (np.diff(index) < 0).any():
            raise ValueError("GraspLabelSet: object_index must be non-decreasing (points grouped by object)")
        bounds = np.searchsorted(index, np.arange(len(rotations) + 1))

        def part(array: np.ndarray | None, k: int) -> torch.Tensor | None:
            if array is None:
                return None
            return torch.from_numpy(np.ascontiguousarray(array[bounds[k] : bounds[k + 1]]))

        objects = tuple(
            ObjectGraspArrays(part(friction, k), part(widths, k), part(collision_bits, k))
            for k in range(len(rotations))
        )
        return cls(points, index, rotations, view_graspness, object_ids, objects)

    @classmethod
    def empty(cls, grid: tuple[int, int, int]) -> GraspLabelSet:
        """No labelled object (a frame without objects)."""
        v, _, _ = grid
        return cls(
            np.zeros((0, 3), np.float32),
            np.zeros(0, np.int64),
            np.zeros((0, 3, 3), np.float32),
            np.zeros((0, v), np.float32),
            np.zeros(0, np.int64),
            (),
        )

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def scene_friction(self) -> np.ndarray:
        """(P, V, A, D) float16 μ of all points with the scene collisions at 0 (for inspection)."""
        return torch.cat([o.scene_friction() for o in self.objects]).numpy()

    def widths(self) -> np.ndarray:
        """(P, V, A, D) float16 widths of all points, metres (for inspection)."""
        return torch.cat([o.widths for o in self.objects]).numpy()

    def rotated(self, rotation: np.ndarray) -> GraspLabelSet:
        """The labels after the camera-frame linear map ``rotation`` (3, 3) (rotation or mirror)."""
        r = np.asarray(rotation, dtype=np.float32)
        return replace(self, points=self.points @ r.T, rotations=np.einsum("ij,kjl->kil", r, self.rotations))

    def to_torch(self, device: torch.device | str) -> TorchGraspLabels:
        def tensor(value: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(value)).to(device)

        return TorchGraspLabels(
            points=tensor(self.points),
            object_index=tensor(self.object_index),
            rotations=tensor(self.rotations),
            view_graspness=tensor(self.view_graspness),
            object_ids=tensor(self.object_ids),
            first_point=tensor(np.searchsorted(self.object_index, np.arange(len(self.objects)))),
            objects=tuple(o.to(device) for o in self.objects),
        )


@dataclass(frozen=True)
class TorchGraspLabels:
    """:class:`GraspLabelSet` as tensors on the training device (same fields and shapes), plus
    ``first_point``: (K,) int64 index of each object's first point."""

    points: torch.Tensor
    object_index: torch.Tensor
    rotations: torch.Tensor
    view_graspness: torch.Tensor
    object_ids: torch.Tensor
    first_point: torch.Tensor
    objects: tuple[ObjectGraspArrays, ...]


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
