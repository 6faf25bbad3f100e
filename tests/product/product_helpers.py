"""Helpers of the product tests (models with opened / closed seed gates, a hand-made frame, paths).

The model is the shipped checkpoint when the package has one; otherwise a ``tiny`` model from the
registry (fixed seed) whose seed gates are opened by hand (see :func:`open_seed_gates`): an untrained
network's objectness / graspness / Ĝ are arbitrary, and often select no seed at all, which would test
nothing downstream. Such a model is labelled ``untrained`` and runs without the collision filter (its
widths are arbitrary, so every grasp would collide).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.models.build import create_model
from edgegrasp.models.edgegrasp import OBJECT_CLASS, EdgeGrasp
from edgegrasp.predictor import GraspPredictor, PredictorConfig

REPO = Path(__file__).resolve().parents[2]
FALLBACK_MODEL = "edgegrasp_tiny"
MODEL_SEED = 0
GATE_LOGIT = 8.0
"""Logit bias that opens a gate: sigmoid(8) = 0.9997 > S1 = 0.98, objectness margin e^16."""
GRASPNESS_OPEN = 1.0
"""Constant graspness of an opened model (> the 0.1 seed threshold)."""


@dataclass(frozen=True)
class RealFrame:
    color: Path
    depth: Path
    meta: Path
    mask: Path


def open_seed_gates(model: EdgeGrasp) -> EdgeGrasp:
    """Make every point a seed candidate: Ĝ ≈ 1 (all interior and graspable), objectness = object,
    graspness = 1. Only the last layers of the two gating heads change; all other weights stay random."""
    with torch.no_grad():
        if model.graspable_head is not None:
            model.graspable_head.out.weight.zero_()
            model.graspable_head.out.bias.fill_(GATE_LOGIT)
        last = model.point_head.mlp[-1]
        last.weight.zero_()
        last.bias.zero_()
        last.bias[OBJECT_CLASS] = GATE_LOGIT
        last.bias[1 - OBJECT_CLASS] = -GATE_LOGIT
        last.bias[2] = GRASPNESS_OPEN
    return model


def close_seed_gates(model: EdgeGrasp) -> EdgeGrasp:
    """The opposite: every point is background, so the model finds no graspable point."""
    open_seed_gates(model)
    with torch.no_grad():
        last = model.point_head.mlp[-1]
        last.bias[OBJECT_CLASS], last.bias[1 - OBJECT_CLASS] = -GATE_LOGIT, GATE_LOGIT
    return model


def fallback_model() -> EdgeGrasp:
    torch.manual_seed(MODEL_SEED)
    return open_seed_gates(create_model(FALLBACK_MODEL, use_pretrained=False)).eval()


@dataclass(frozen=True)
class ModelUnderTest:
    checkpoint: Path
    trained: bool

    def predictor(self, **config) -> GraspPredictor:
        if not self.trained:
            config.setdefault("collision_thresh", None)
        return GraspPredictor.from_checkpoint(self.checkpoint, config=PredictorConfig(**config))

    def cli_args(self) -> list[str]:
        return ["--checkpoint", str(self.checkpoint)] + ([] if self.trained else ["--collision-thresh", "-1"])


# ---------------------------------------------------------------------------------------------- frames
SMALL_W, SMALL_H = 160, 120
TABLE_MM = 600
BOX_TOP_MM = 540
BOX_ROWS, BOX_COLS = slice(40, 80), slice(60, 110)
SMALL_K = CameraIntrinsics(fx=150.0, fy=150.0, cx=79.5, cy=59.5, width=SMALL_W, height=SMALL_H)


@dataclass(frozen=True)
class SmallFrame:
    """A hand-made frame: table at 0.60 m, a box top at 0.54 m; depth as uint16 mm."""

    rgb: np.ndarray
    depth_mm: np.ndarray
    intrinsics: CameraIntrinsics


