"""Helpers of the model tests: a hand-made box-on-a-table RGB-D frame and batched network inputs."""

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
