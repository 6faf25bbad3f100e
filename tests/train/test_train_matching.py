"""Label re-indexing into the camera grid, seed matching and GSNet's score labels."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.grasp.grid import GRASPNET_GRID
from edgegrasp.train.config import LabelConfig
from edgegrasp.train.matching import labels_at_views, match_seeds, reindex_views, score_labels
from edgegrasp.train.samples import GraspLabelSet

VIEWS = grasp_views(300)
VIEW_ROT = torch.from_numpy(views_to_rotation(-VIEWS, np.zeros(300))).float()
STEP = math.pi / 12
APPROACH_TOL_DEG = 10.0
"""Largest approach error of the 1-NN view look-up (the 300-view lattice spacing is about 12°)."""
CLOSING_TOL_DEG = 10.0 + 7.5
"""Approach error plus half an angle bin (15°)."""


def _angle_deg(a: np.ndarray, b: np.ndarray, symmetric: bool = False) -> np.ndarray:
    c = np.sum(a * b, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    c = np.abs(c) if symmetric else c
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def test_identity_pose_keeps_the_grid():
    r = reindex_views(torch.eye(3)[None], VIEW_ROT, 12)
    assert torch.equal(r.view[0], torch.arange(300))
    assert torch.equal(r.angle[0], torch.arange(12).expand(300, 12))


@pytest.mark.parametrize("mirror", [False, True])
def test_reindexed_labels_describe_the_same_grasp(mirror):
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pose = q * np.sign(np.linalg.det(q))  # proper rotation
    if mirror:
        pose = np.diag([-1.0, 1.0, 1.0]) @ pose
    r = reindex_views(torch.from_numpy(pose).float()[None], VIEW_ROT, 12)
    v = np.repeat(np.arange(300), 12)
    a = np.tile(np.arange(12), 300)
    cam = views_to_rotation(-VIEWS[v], a * STEP)  # (3600, 3, 3) the camera-frame grasps
    ov = r.view[0].numpy()[v]
    oa = r.angle[0].numpy()[v, a]
    obj = pose @ views_to_rotation(-VIEWS[ov], oa * STEP)  # the object labels, posed into the camera
    assert _angle_deg(cam[:, :, 0], obj[:, :, 0]).max() < APPROACH_TOL_DEG
    assert _angle_deg(cam[:, :, 1], obj[:, :, 1], symmetric=True).max() < CLOSING_TOL_DEG


def _label_set(points, rotations, index):
    p = len(points)
    friction = np.zeros((p, 300, 12, 4), np.float16)
    widths = np.full((p, 300, 12, 4), 0.05, np.float16)
    vg = np.zeros((p, 300), np.float32)
    for i in range(p):
        friction[i, 7, 3, 1] = 0.2 + 0.2 * i  # point i: one grasp at object view 7, angle 3, depth 1
        vg[i, 7] = 1.0
    return GraspLabelSet.from_arrays(
        np.asarray(points, np.float32),
        np.asarray(index, np.int64),
        np.asarray(rotations, np.float32),
        friction,
        widths,
        vg,
        np.arange(len(rotations), dtype=np.int64),
    )


def test_match_and_gather_labels_by_hand():
    labels = _label_set([[0, 0, 0.5], [0.1, 0, 0.5]], [np.eye(3)], [0, 0]).to_torch("cpu")
    seeds = torch.tensor([[[0.09, 0.0, 0.5], [0.0, 0.01, 0.5], [0.0, 0.0, 0.9]]])
    cfg = LabelConfig(match_max_distance=0.2)
    match = match_seeds(seeds, [labels], VIEW_ROT, 12, cfg)
    assert match.label_index.tolist() == [[1, 0, 0]]
    assert match.has_label.tolist() == [[True, True, False]]  # the third seed is 0.4 m away
    assert match.view_graspness[0, 0, 7] == 1.0 and match.view_graspness[0, 2].abs().sum() == 0
    friction, widths = labels_at_views(match, [labels], torch.tensor([[7, 7, 7]]))
    assert friction.shape == (1, 3, 12, 4)
    assert (
        friction[0, 0, 3, 1].item() == pytest.approx(0.4, abs=1e-3)
        and friction[0, 0].sum() == friction[0, 0, 3, 1]
    )
    assert friction[0, 1, 3, 1].item() == pytest.approx(0.2, abs=1e-3) and friction[0, 2].sum() == 0
    other, _ = labels_at_views(match, [labels], torch.tensor([[8, 8, 8]]))
    assert other.sum() == 0


def test_score_labels_gsnet_normalisation():
    friction = torch.tensor([[[[0.1, 0.4], [1.0, 0.0]]]])  # (B=1, M=1, A=2, D=2)
    widths = torch.tensor([[[[0.05, 0.05], [0.05, 0.12]]]])
    labels, width = LabelConfig(), GRASPNET_GRID.max_width  # the cut-off is the heads' grid's max width
    s = score_labels(friction, widths, torch.ones(1, 1, dtype=torch.bool), labels, width)
    den = math.log(1.0 / 0.1) + 1e-6
    expected = [[1.0 * math.log(10) / den, math.log(1.0 / 0.4) / den], [0.0, 0.0]]
    assert torch.allclose(s[0, 0], torch.tensor(expected), atol=1e-6)
    s_wide = score_labels(
        friction, torch.full_like(widths, 0.2), torch.ones(1, 1, dtype=torch.bool), labels, width
    )
    assert s_wide.sum() == 0  # every label grasp wider than 0.1 m scores 0
    assert score_labels(friction, widths, torch.zeros(1, 1, dtype=torch.bool), labels, width).sum() == 0
