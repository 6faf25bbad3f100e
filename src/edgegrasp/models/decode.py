"""Network outputs → :class:`GraspSet` per frame (GSNet's ``pred_decode``, reference D.4).

Per valid seed: the best of the 12 × 4 (angle, depth) bins by predicted score (or, on request, the
deepest nearly-as-good depth, :func:`pick_bins`); angle = a·π/12,
depth = 0.01 + j·0.01 m; width = 1.2 · prediction / 10, clipped to [0, 0.1] m; height 0.02 m;
rotation from (approach = −view, angle); translation = the seed; object id −1. All constants come
from :class:`HeadsConfig` and its :class:`GraspGrid` (whose cached views the model's buffers are made of).
"""

from __future__ import annotations

import numpy as np
import torch

from edgegrasp.geometry.views import views_to_rotation
from edgegrasp.grasp.grasp_set import GraspSet
from edgegrasp.grasp.grid import PAPER_DEPTH_PREFERENCE
from edgegrasp.models.config import HeadsConfig
from edgegrasp.models.edgegrasp import GraspOutputs, SeedOutputs

PREDICTED_OBJECT_ID = -1
"""Object id of predicted grasps (graspnetAPI convention)."""


def angle_bins(heads: HeadsConfig) -> np.ndarray:
    """(A,) in-plane angles of the bins, radians: a·π/A."""
    return heads.grid.angles()


def depth_bins(heads: HeadsConfig) -> np.ndarray:
    """(D,) approach depths of the bins, metres: the grid's depths."""
    return heads.grid.depth_bins()


def decode_widths(width_pred: np.ndarray, heads: HeadsConfig) -> np.ndarray:
    """Head output → metres: factor · prediction / width_scale, clipped to [0, the grid's max_width]."""
    return np.clip(heads.width_decode_factor * width_pred / heads.width_scale, 0.0, heads.grid.max_width)


def pick_bins(scores: np.ndarray, depth_preference: float = PAPER_DEPTH_PREFERENCE
              ) -> tuple[np.ndarray, np.ndarray]:
    """(angle, depth) bin of each seed from its (M, A, D) predicted scores.

    ``depth_preference`` = 1: the bin of the highest score (GSNet's ``pred_decode``, the paper). Below 1:
    the deepest depth whose best angle scores at least ``depth_preference`` x the seed's highest score,
    at that angle. The score head regresses the expected label score, and shallow bins are
    collision-free more often in the labels, so the plain argmax picks the shallowest bin almost
    always even where a deeper grasp scores nearly as well (docs/training_log.md); deeper fingers hold
    better when the object is lifted.

    Returns:
        (M,) angle indices, (M,) depth indices.
    """
    m, a, d = scores.shape
    if depth_preference >= PAPER_DEPTH_PREFERENCE:
        best = scores.reshape(m, a * d).argmax(axis=1)
        return best // d, best % d
    per_depth = scores.max(axis=1)  # (M, D) best angle's score per depth
    top = per_depth.max(axis=1, keepdims=True)
    ok = per_depth >= np.where(top > 0, depth_preference * top, top)  # a non-positive best: argmax only
    di = d - 1 - np.argmax(ok[:, ::-1], axis=1)  # deepest qualifying depth (the best one always is)
    ai = scores[np.arange(m), :, di].argmax(axis=1)
    return ai, di


def decode_grasps(
    seeds: SeedOutputs, grasps: GraspOutputs, heads: HeadsConfig,
    depth_preference: float = PAPER_DEPTH_PREFERENCE,
) -> list[GraspSet]:
    """One :class:`GraspSet` (camera frame, one grasp per valid seed, unsorted) per batch element.

    ``depth_preference``: see :func:`pick_bins` (1 = the paper's argmax over angle x depth).
    """
    grid = heads.grid
    views, angles, depths = grid.views(), grid.angles(), grid.depth_bins()
    out = []
    with torch.no_grad():
        scores = grasps.scores.detach().float().cpu().numpy()  # (B, M, A, D)
        widths = grasps.widths.detach().float().cpu().numpy()
        view_idx = grasps.view_indices.cpu().numpy()
        valid = seeds.seed_valid.cpu().numpy()
        xyz = seeds.seed_xyz.detach().float().cpu().numpy()
    for i in range(scores.shape[0]):  # one GraspSet per frame
        keep = np.nonzero(valid[i])[0]
        ai, di = pick_bins(scores[i, keep], depth_preference)
        picked = scores[i, keep, ai, di]
        rotations = views_to_rotation(-views[view_idx[i, keep]], angles[ai])
        out.append(
            GraspSet(
                scores=picked.astype(np.float64),
                widths=decode_widths(widths[i, keep, ai, di], heads).astype(np.float64),
                heights=np.full(len(keep), heads.grasp_height),
                depths=depths[di],
                rotations=rotations,
                translations=xyz[i, keep].astype(np.float64),
                object_ids=np.full(len(keep), PREDICTED_OBJECT_ID),
            )
        )
    return out
