"""Fixture of the graspness tests: the evaluator's box + cylinder scene with hand-made grasp labels."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edgegrasp.data.graspnet_writer import GraspNetWriter
from edgegrasp.grasp.grid import GRASPNET_GRID
from helpers import eval_primitives

GRID = GRASPNET_GRID.shape
BOX_TOP = np.array([0.0, 0.0, 0.05])  # box model frame: top-face centre
BOX_BOTTOM = np.array([0.0, 0.0, -0.05])
CYL_TOP = np.array([0.0, 0.0, 0.06])
GOOD_CONFIGS = {  # label point -> configurations with 0 < μ ≤ 0.8 and no collision
    (eval_primitives.BOX, 0): 1440,  # 10 %
    (eval_primitives.BOX, 1): 0,
    (eval_primitives.CYLINDER, 0): 720,  # 5 %
}


@dataclass(frozen=True)
class LabelledScene:
    scene: object
    points: dict[int, np.ndarray]


def _labels(num_good: list[int], rng: np.random.Generator):
    """Scores/collision per point: ``num_good`` good configs, plus decoys that must not count."""
    n = len(num_good)
    scores = np.full((n, *GRID), -1.0, dtype=np.float32)
    collision = np.zeros((n, *GRID), dtype=bool)
    for i, good in enumerate(num_good):
        flat = scores[i].reshape(-1)
        order = rng.permutation(flat.size)
        flat[order[:good]] = 0.8  # boundary value counts
        flat[order[good : good + 300]] = 0.9  # too slippery
        flat[order[good + 300 : good + 400]] = 0.0  # μ must be > 0
        flat[order[good + 400 : good + 500]] = 0.3  # good but in scene collision
        collision[i].reshape(-1)[order[good + 400 : good + 500]] = True
    offsets = np.zeros((n, *GRID, 3), dtype=np.float32)
    return scores, collision, offsets


def build_labelled_scene(root: Path) -> LabelledScene:
    """The primitive scene at ``root`` plus hand-made grasp and collision labels (GOOD_CONFIGS)."""
    scene = eval_primitives.build_primitive_dataset(root)
    writer = GraspNetWriter(root)
    rng = np.random.default_rng(0)
    points = {eval_primitives.BOX: np.stack([BOX_TOP, BOX_BOTTOM]), eval_primitives.CYLINDER: CYL_TOP[None]}
    collisions = []
    for obj, pts in points.items():
        scores, collision, offsets = _labels([GOOD_CONFIGS[(obj, i)] for i in range(len(pts))], rng)
        writer.write_grasp_label(obj, pts, offsets, scores, np.ones_like(collision))  # object-only: unused
        collisions.append(collision)  # the scene collision is what graspness uses
    writer.write_collision_label(eval_primitives.SCENE, collisions)
    return LabelledScene(scene=scene, points=points)
