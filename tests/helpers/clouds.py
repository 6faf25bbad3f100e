"""A stand-in for a simulated observation in the episode's selection tests: only what ``choose_grasp`` and
``candidates`` read of one (the camera pose and the observed points)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ObservedCloud:
    """Camera-frame points (m) and the camera → world pose (identity: world = camera, table at z = 0)."""

    points: np.ndarray
    camera_pose: np.ndarray = field(default_factory=lambda: np.eye(4))

    def scene_points(self) -> np.ndarray:
        return self.points
