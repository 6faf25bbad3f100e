"""Helpers of the product tests (the model under test, a hand-made frame, paths).

The model is the shipped checkpoint when the package has one; otherwise a ``tiny`` model from the
registry (fixed seed) whose seed gates are opened by hand (``helpers.models.open_seed_gates``): an untrained
network's objectness / graspness / Ĝ are arbitrary, and often select no seed at all, which would test
nothing downstream. Such a model is labelled ``untrained`` and runs without the collision filter (its
widths are arbitrary, so every grasp would collide).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edgegrasp.geometry.camera import CameraIntrinsics
from edgegrasp.predict.config import PredictorConfig
from edgegrasp.predict.predictor import GraspPredictor

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class RealFrame:
    color: Path
    depth: Path
    meta: Path
    mask: Path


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


