"""A hand-made box-on-a-table RGB-D frame, batched network inputs and training batches of it (model and
pretraining tests)."""

from __future__ import annotations

import numpy as np

from edgegrasp.data.frame import RGBDFrame
from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.models.inputs import ModelInputs, collate_inputs, prepare_frame

FRAME_W, FRAME_H = 224, 128
TABLE_DEPTH_M = 0.60
BOX_TOP_DEPTH_M = 0.55
BOX_ROWS, BOX_COLS = (40, 88), (80, 144)
"""Pixel rectangle of the box's top face (rows, cols), half-open."""
INTRINSICS = CameraIntrinsics(fx=180.0, fy=180.0, cx=111.5, cy=63.5, width=FRAME_W, height=FRAME_H)


def box_frame(with_object: bool = True, seed: int = 0) -> RGBDFrame:
    """A table plane at 0.60 m and (optionally) a box whose top face is at 0.55 m (label 1 = object 0)."""
    rng = np.random.default_rng(seed)
    depth = np.full((FRAME_H, FRAME_W), TABLE_DEPTH_M, dtype=np.float32)
    label = np.zeros((FRAME_H, FRAME_W), dtype=np.int32)
    rgb = np.full((FRAME_H, FRAME_W, 3), 120, dtype=np.uint8)
    if with_object:
        rows, cols = slice(*BOX_ROWS), slice(*BOX_COLS)
        depth[rows, cols] = BOX_TOP_DEPTH_M
        label[rows, cols] = 1
        rgb[rows, cols] = (200, 40, 30)
    rgb = np.clip(rgb + rng.integers(-10, 10, rgb.shape), 0, 255).astype(np.uint8)
    return RGBDFrame(rgb=rgb, depth=depth, intrinsics=INTRINSICS, label=label)


def batch_inputs(cfg, frames: list[RGBDFrame], seed: int = 0) -> ModelInputs:
    rng = np.random.default_rng(seed)
    return collate_inputs([prepare_frame(f, cfg.input, rng) for f in frames])


def train_batch_from_frames(cfg, frames: list[RGBDFrame], seed: int = 0, label_points: int = 40):
    """A :class:`TrainBatch` of box frames for ``cfg`` (any image channels), with seeded synthetic grasp
    labels on the object points (as ``forward_reference.train_batch`` makes them)."""
    import torch

    from edgegrasp.train.samples import GraspLabelSet, TrainBatch

    rng = np.random.default_rng(seed)
    prepared = [prepare_frame(f, cfg.input, rng) for f in frames]
    inputs = collate_inputs(prepared)
    objectness = np.stack(
        [f.label[p.source_pixels[:, 0], p.source_pixels[:, 1]] > 0 for f, p in zip(frames, prepared)]
    )
    grid = cfg.heads.grid.shape
    labels = []
    for i in range(len(frames)):
        on_object = np.flatnonzero(objectness[i])
        pick = rng.choice(on_object, label_points, replace=False)
        labels.append(
            GraspLabelSet.from_arrays(
                points=inputs.points[i, pick].numpy().astype(np.float32),
                object_index=np.zeros(label_points, np.int64),
                rotations=np.eye(3, dtype=np.float32)[None],
                friction=rng.choice([0.0, 0.2, 0.4, 0.6, 0.8, 1.0], size=(label_points, *grid)).astype(
                    np.float16
                ),
                widths=rng.uniform(0.01, 0.11, size=(label_points, *grid)).astype(np.float16),
                view_graspness=rng.uniform(0, 1, size=(label_points, grid[0])).astype(np.float32),
                object_ids=np.zeros(1, np.int64),
            )
        )
    label = torch.from_numpy(np.stack([f.label for f in frames]) > 0)[:, None].float()
    mask = torch.nn.functional.interpolate(label, size=inputs.image_size, mode="nearest")
    return TrainBatch(
        inputs=inputs,
        objectness=torch.from_numpy(objectness).long(),
        graspness=torch.from_numpy(rng.uniform(0, 1, objectness.shape).astype(np.float32))
        * torch.from_numpy(objectness),
        graspable_mask=mask,
        grasp_labels=tuple(labels),
        frames=tuple((0, i) for i in range(len(frames))),
    )
