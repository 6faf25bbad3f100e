"""Cylinder grouping, the score/width head layout and decoding to a GraspSet."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edgegrasp.geometry.views import grasp_views, views_to_rotation
from edgegrasp.models.config import HeadsConfig
from edgegrasp.models.decode import angle_bins, decode_grasps, decode_widths, depth_bins, pick_bins
from edgegrasp.models.edgegrasp import GraspOutputs, SeedOutputs
from edgegrasp.models.heads import CylinderGroup, ScoreWidthHead, cylinder_query

APPROACH_Z = torch.tensor(views_to_rotation(np.array([[0.0, 0.0, 1.0]]), 0.0)[0], dtype=torch.float32)


def test_cylinder_query_by_hand():
    # seeds along the approach axis (+z) and one off to the side; all grippers approach along +z
    xyz = torch.tensor(
        [[[0, 0, 0.0], [0, 0, 0.03], [0, 0, -0.01], [0, 0, -0.03], [0.06, 0, 0], [0.01, 0.01, 0.0]]]
    )
    rot = APPROACH_Z.expand(1, 6, 3, 3)
    valid = torch.ones(1, 6, dtype=torch.bool)
    index, local = cylinder_query(xyz, rot, valid, radius=0.05, hmin=-0.02, hmax=0.04, num_samples=4)
    # members of seed 0: x (approach) in (−0.02, 0.04) and radial distance < 0.05 → 0, 1, 2, 5
    assert index[0, 0].tolist() == [0, 1, 2, 5]
    assert torch.allclose(local[0, 0, 1], torch.tensor([0.03, 0.0, 0.0]), atol=1e-6)  # along the approach
    # seed 4 sits alone (0.06 m aside): padded with its first (only) member
    assert index[0, 4].tolist() == [4, 4, 4, 4]
    valid[0, 1] = False  # an invalid seed joins no group (but keeps its own)
    index, _ = cylinder_query(xyz, rot, valid, 0.05, -0.02, 0.04, 4)
    assert index[0, 0].tolist() == [0, 2, 5, 0] and index[0, 1].tolist() == [1, 1, 1, 1]


def test_cylinder_group_and_score_width_shapes():
    b, c, m = 2, 5, 10
    crop = CylinderGroup(c, (8, 6), 0.05, -0.02, 0.04, 16)
    out = crop(
        torch.rand(b, m, 3) * 0.05,
        torch.randn(b, c, m),
        APPROACH_Z.expand(b, m, 3, 3),
        torch.ones(b, m, dtype=torch.bool),
    )
    assert out.shape == (b, 6, m)
    scores, widths = ScoreWidthHead(6, 12, 4)(out)
    assert scores.shape == widths.shape == (b, m, 12, 4)


def test_bins_and_width_decoding():
    h = HeadsConfig()
    assert np.allclose(angle_bins(h), np.arange(12) * np.pi / 12)
    assert np.allclose(depth_bins(h), [0.01, 0.02, 0.03, 0.04])
    assert np.allclose(decode_widths(np.array([0.5, 1.0, -1.0]), h), [0.06, 0.1, 0.0])  # 1.2·w/10, clipped


def test_decode_picks_the_best_bin_and_drops_invalid_seeds():
    h = HeadsConfig()
    m = 3
    scores = torch.zeros(1, m, 12, 4)
    scores[0, 0, 5, 2] = 0.9
    scores[0, 1, 11, 0] = 0.4
    widths = torch.full((1, m, 12, 4), 0.5)
    views = torch.tensor([[7, 123, 0]])
    xyz = torch.tensor([[[0.1, 0.0, 0.5], [0.0, 0.2, 0.6], [0.0, 0.0, 0.0]]])
    seeds = SeedOutputs(
        None,
        None,
        torch.zeros(1, 2, 5),
        torch.zeros(1, 5),
        torch.zeros(1, m, dtype=torch.long),
        torch.tensor([[True, True, False]]),
        xyz,
        torch.zeros(1, 4, m),
        torch.zeros(1, m, 300),
    )
    grasps = GraspOutputs(views, torch.eye(3).expand(1, m, 3, 3), scores, widths)
    (gs,) = decode_grasps(seeds, grasps, h)
    assert len(gs) == 2
    assert gs.scores.tolist() == pytest.approx([0.9, 0.4])
    assert gs.depths.tolist() == pytest.approx([0.03, 0.01])
    assert gs.widths.tolist() == pytest.approx([0.06, 0.06])
    assert gs.heights.tolist() == [0.02, 0.02] and gs.object_ids.tolist() == [-1, -1]
    expected = views_to_rotation(-grasp_views()[[7, 123]], np.array([5, 11]) * np.pi / 12)
    assert np.allclose(gs.rotations, expected, atol=1e-6)
    assert np.allclose(gs.translations, xyz[0, :2].numpy())


def test_pick_bins_depth_preference_by_hand():
    # two seeds, 2 angles x 4 depths; seed 0's best is (angle 1, 1 cm) = 1.0, its 2 cm bin scores 0.85
    # (angle 0) and 3 cm 0.5; seed 1's scores are all <= 0 (its argmax stands whatever the preference)
    scores = np.array(
        [
            [[0.2, 0.85, 0.1, 0.0], [1.0, 0.3, 0.5, 0.0]],
            [[-0.5, -0.1, -0.2, -0.9], [-0.3, -0.4, -0.05, -0.6]],
        ]
    )
    ai, di = pick_bins(scores)  # the paper: the highest bin
    assert ai.tolist() == [1, 1] and di.tolist() == [0, 2]
    ai, di = pick_bins(scores, 0.8)  # 2 cm reaches 0.85 >= 0.8 x 1.0; 3 cm (0.5) does not
    assert ai.tolist() == [0, 1] and di.tolist() == [1, 2]
    ai, di = pick_bins(scores, 0.5)  # 3 cm (0.5) now qualifies, at its best angle (1)
    assert ai.tolist() == [1, 1] and di.tolist() == [2, 2]
    ai, di = pick_bins(scores, 1e-3)  # 4 cm scores 0: never above a positive share of the best
    assert di.tolist() == [2, 2]
    empty_a, empty_d = pick_bins(np.zeros((0, 2, 4)), 0.8)
    assert empty_a.shape == empty_d.shape == (0,)


def test_depth_preference_is_checked_and_reaches_the_predictor_config():
    from edgegrasp.errors import InputError
    from edgegrasp.predict.config import DEFAULT_DEPTH_PREFERENCE, PAPER_DEPTH_PREFERENCE, PredictorConfig

    assert PredictorConfig().depth_preference is None  # the checkpoint's own, else the default
    assert DEFAULT_DEPTH_PREFERENCE == 0.5
    assert PAPER_DEPTH_PREFERENCE == 1.0  # the paper's decode, one flag away
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(InputError, match="depth_preference"):
            PredictorConfig(depth_preference=bad)
