"""FPS, k-NN (KD-tree path vs the pure-torch reference) and pixel look-ups."""

from __future__ import annotations

import torch

from edgegrasp.models.sampling import farthest_point_sample, gather_pixels, knn, knn_torch, sample_pixels

KNN_DIST_ATOL = 1e-6
"""k-NN distances (m, in a unit cube) of the KD-tree (float64) and of the float32 ``cdist`` reference: a
float32 distance is off by up to ~1e-7; two neighbours closer than that in distance may come in either
order, so the paths are compared by the distances of the neighbours they find, not by their indices."""


def test_fps_on_a_line_takes_the_far_ends_first():
    x = torch.tensor([0.0, 0.1, 0.2, 0.5, 1.0])
    xyz = torch.stack([x, torch.zeros(5), torch.zeros(5)], dim=1)[None]
    idx, valid = farthest_point_sample(xyz, torch.ones(1, 5, dtype=torch.bool), 3)
    assert idx.tolist() == [[0, 4, 3]]  # start at the first candidate, then 1.0 away, then 0.5
    assert valid.all()


def test_fps_with_fewer_candidates_than_samples():
    xyz = torch.rand(2, 50, 3)
    cand = torch.zeros(2, 50, dtype=torch.bool)
    cand[0, [3, 7, 11]] = True  # 3 candidates for 8 samples; batch 1 has none at all
    idx, valid = farthest_point_sample(xyz, cand, 8)
    assert idx.shape == (2, 8) and valid.shape == (2, 8)
    assert valid[0].sum() == 3 and sorted(idx[0, valid[0]].tolist()) == [3, 7, 11]
    assert set(idx[0].tolist()) <= {3, 7, 11}  # padding repeats chosen candidates only
    assert not valid[1].any()


def test_fps_marks_duplicate_positions_invalid():
    xyz = torch.tensor([[[0.0, 0, 0], [0.0, 0, 0], [1.0, 0, 0]]])  # points 0 and 1 coincide
    idx, valid = farthest_point_sample(xyz, torch.ones(1, 3, dtype=torch.bool), 3)
    assert valid.sum() == 2 and idx[0, :2].tolist() == [0, 2]


def test_knn_kdtree_matches_torch_reference_within_batches():
    g = torch.Generator().manual_seed(1)
    query, ref = torch.rand(300, 3, generator=g), torch.rand(120, 3, generator=g)
    qb = torch.randint(0, 3, (300,), generator=g)
    rb = torch.randint(0, 2, (120,), generator=g)  # batch element 2 has no references
    d1, i1 = knn(query, ref, 3, qb, rb)
    d2, i2 = knn_torch(query, ref, 3, qb, rb)
    has = qb < 2
    assert torch.allclose(d1[has], d2[has], atol=KNN_DIST_ATOL)
    # the neighbours each path names lie at the distances the other measured (exact, float64)
    for idx in (i1, i2):
        true = (query[has, None].double() - ref[idx[has]].double()).norm(dim=2)
        assert torch.allclose(true, d1[has].double(), atol=KNN_DIST_ATOL)
    assert torch.isinf(d1[~has]).all() and torch.isinf(d2[~has]).all()
    assert (rb[i1[has]] == qb[has, None]).all()  # neighbours come from the same batch element
    brute = (
        torch.cdist(query[has], ref, compute_mode="donot_use_mm_for_euclid_dist")
        .masked_fill(rb[None] != qb[has, None], float("inf"))
        .min(1)
        .values
    )
    assert torch.allclose(d1[has, 0], brute, atol=1e-6)


def test_sample_pixels_hits_pixel_centres_and_interpolates():
    fmap = torch.arange(12.0).reshape(1, 1, 3, 4)  # value = 4·row + col
    pix = torch.tensor([[[0.0, 0.0], [3.0, 2.0], [1.5, 1.0], [2.0, 0.5]]])  # (u, v)
    out = sample_pixels(fmap, pix)[0, :, 0]
    assert torch.allclose(out, torch.tensor([0.0, 11.0, 5.5, 4.0]), atol=1e-5)
    coarse = torch.arange(4.0).reshape(1, 1, 2, 2)  # a stride-2 map of a 4×4 image
    centre = sample_pixels(coarse, torch.tensor([[[0.5, 0.5], [2.5, 2.5]]]), image_size=(4, 4))[0, :, 0]
    assert torch.allclose(
        centre, torch.tensor([0.0, 3.0]), atol=1e-5
    )  # network pixel 0.5 is the coarse cell 0 centre


def test_gather_pixels_rounds_and_clamps():
    fmap = torch.arange(12.0).reshape(1, 1, 3, 4)  # value = 4·row + col
    pix = torch.tensor([[[0.4, 0.0], [2.6, 1.2], [-3.0, 9.0]]])  # (u, v)
    assert gather_pixels(fmap, pix)[0, :, 0].tolist() == [0.0, 7.0, 8.0]
    win = pix.unsqueeze(2).expand(1, 3, 2, 2)
    assert gather_pixels(fmap, win).shape == (1, 3, 2, 1)
