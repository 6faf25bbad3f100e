"""The fast farthest point sampling picks exactly what the reference (every point, every pick) picks."""

from __future__ import annotations

import pytest
import torch

from edgegrasp.errors import InputError
from edgegrasp.models.sampling import farthest_point_sample, farthest_point_sample_reference

RANDOM_CASES = {1: 16, 2: 6}
"""Random (B, N, share of candidates, M) problems per thread count (two threads on a busy 2-core
machine are slow: fewer there)."""
MM = 1e-3
"""Coordinate quantum of the depth-like cases, metres: many exactly equal distances (ties)."""
SCENE_M = 0.6
"""Extent of the random scenes, metres."""
MAX_CANDIDATE_SHARE = 0.5
"""Largest share of candidates among the points in the random cases (the real frame has 0.2)."""


def _assert_same(xyz: torch.Tensor, candidates: torch.Tensor, m: int) -> None:
    idx, valid = farthest_point_sample(xyz, candidates, m)
    ref_idx, ref_valid = farthest_point_sample_reference(xyz, candidates, m)
    assert idx.dtype == ref_idx.dtype and valid.dtype == ref_valid.dtype
    assert torch.equal(idx, ref_idx), "indices differ from the reference"
    assert torch.equal(valid, ref_valid), "valid flags differ from the reference"


def _random_case(g: torch.Generator, case: int) -> tuple[torch.Tensor, torch.Tensor, int]:
    b = 1 + case % 3
    n = int(torch.randint(40, 3000, (1,), generator=g))
    xyz = torch.rand(b, n, 3, generator=g) * SCENE_M
    if case % 2:
        xyz = torch.round(xyz / MM) * MM  # depth-like quantisation: ties
    if case % 5 == 0:
        half = n // 2
        xyz[:, half : 2 * half] = xyz[:, :half].clone()  # every point twice
    share = float(torch.rand(1, generator=g)) ** 2 * MAX_CANDIDATE_SHARE
    candidates = torch.rand(b, n, generator=g) < share
    if case % 7 == 0:
        candidates[-1] = False  # a batch element without candidates beside others with some
    m = int(torch.randint(1, 300, (1,), generator=g))
    return xyz, candidates, m


@pytest.mark.parametrize("threads", [1, 2])
def test_fast_fps_equals_reference_on_random_problems(threads):
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        g = torch.Generator().manual_seed(14 + threads)
        for case in range(RANDOM_CASES[threads]):
            _assert_same(*_random_case(g, case))
    finally:
        torch.set_num_threads(before)


def test_fewer_candidates_than_samples():
    g = torch.Generator().manual_seed(1)
    xyz = torch.rand(2, 500, 3, generator=g)
    candidates = torch.zeros(2, 500, dtype=torch.bool)
    candidates[0, [3, 70, 111, 499]] = True
    candidates[1, 5:25] = True
    _assert_same(xyz, candidates, 64)
    _, valid = farthest_point_sample(xyz, candidates, 64)
    assert valid.sum(dim=1).tolist() == [4, 20]


def test_no_candidates_at_all():
    xyz = torch.rand(3, 300, 3, generator=torch.Generator().manual_seed(2))
    candidates = torch.zeros(3, 300, dtype=torch.bool)
    _assert_same(xyz, candidates, 16)
    idx, valid = farthest_point_sample(xyz, candidates, 16)
    assert not valid.any() and (idx == 0).all()


def test_duplicate_points_and_exhausted_candidates():
    g = torch.Generator().manual_seed(3)
    base = torch.round(torch.rand(1, 50, 3, generator=g) / MM) * MM
    xyz = base.repeat(1, 8, 1)  # 400 points, each position 8 times
    candidates = torch.rand(1, 400, generator=g) < 0.4
    _assert_same(xyz, candidates, 120)  # more picks than distinct candidate positions


def test_batch_elements_with_very_different_candidate_counts():
    g = torch.Generator().manual_seed(4)
    xyz = torch.rand(4, 2000, 3, generator=g)
    candidates = torch.zeros(4, 2000, dtype=torch.bool)
    candidates[0, :900] = True
    candidates[1, ::97] = True
    candidates[2, 1999] = True  # only the last point
    _assert_same(xyz, candidates, 256)


def test_many_candidates_and_zero_samples_take_the_reference_path():
    g = torch.Generator().manual_seed(5)
    xyz = torch.rand(2, 300, 3, generator=g)
    _assert_same(xyz, torch.ones(2, 300, dtype=torch.bool), 50)
    idx, valid = farthest_point_sample(xyz, torch.rand(2, 300, generator=g) < 0.1, 0)
    assert idx.shape == (2, 0) and valid.shape == (2, 0)


def test_float64_input_and_gradient_carrying_input():
    g = torch.Generator().manual_seed(6)
    xyz = torch.rand(1, 1000, 3, generator=g, dtype=torch.float64).requires_grad_()
    candidates = torch.rand(1, 1000, generator=g) < 0.2
    _assert_same(xyz, candidates, 100)


def test_ties_go_to_the_lowest_index():
    """A square's corners: after corner 0 both neighbours are 1 away, corner 2 is √2: then 1 and 3 tie
    (both at 1 from the chosen set) and the lower index wins, whatever the CPU."""
    xyz = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [1.0, 1, 0], [0.0, 1, 0]]])
    idx, valid = farthest_point_sample(xyz, torch.ones(1, 4, dtype=torch.bool), 4)
    assert idx.tolist() == [[0, 2, 1, 3]] and valid.all()
    cand = torch.tensor([[False, True, True, True]])
    assert farthest_point_sample(xyz, cand, 3)[0].tolist() == [[1, 3, 2]]  # 3 is √2 from 1; then 2


def test_distances_are_the_exact_float64_ones():
    """The picked distances equal numpy's float64 (dx² + dy²) + dz², elementwise: nothing a BLAS or a
    SIMD reduction could round differently on another CPU (hand-checkable on a 3-4-12 box)."""
    import numpy as np

    from edgegrasp.models.sampling import _squared_distances

    pts = torch.tensor([[[0.0, 0.0, 0.0], [3.0, 4.0, 12.0], [0.1, 0.2, 0.3]]], dtype=torch.float64)
    d = _squared_distances(pts, pts[:, :1])
    assert d.tolist() == [[0.0, 169.0, (0.1**2 + 0.2**2) + 0.3**2]]
    g = torch.Generator().manual_seed(8)
    x = torch.rand(1, 2000, 3, generator=g).double()
    got = _squared_distances(x, x[:, 5:6])[0].numpy()
    diff = x[0].numpy() - x[0, 5].numpy()
    sq = diff * diff
    assert np.array_equal(got, (sq[:, 0] + sq[:, 1]) + sq[:, 2])


@pytest.mark.parametrize(
    ("xyz", "candidates", "m", "match"),
    [
        (torch.zeros(10, 3), torch.ones(1, 10, dtype=torch.bool), 4, "xyz must be"),
        (torch.zeros(1, 10, 3), torch.ones(1, 9, dtype=torch.bool), 4, "candidates must be"),
        (torch.zeros(1, 10, 3), torch.ones(1, 10), 4, "candidates must be"),
        (torch.zeros(1, 10, 3), torch.ones(1, 10, dtype=torch.bool), -1, "num_samples"),
    ],
)
def test_bad_inputs_are_named(xyz, candidates, m, match):
    with pytest.raises(InputError, match=match):
        farthest_point_sample(xyz, candidates, m)


def test_the_accelerator_path_picks_what_the_cpu_path_picks():
    """The torch-op loop (used for tensors on a GPU) and the numpy loop (the CPU) pick the same points."""
    from edgegrasp.models.sampling import _farthest_point_sample_numpy, _farthest_point_sample_torch

    g = torch.Generator().manual_seed(21)
    for case in range(8):
        xyz, candidates, m = _random_case(g, case)
        a_idx, a_valid = _farthest_point_sample_numpy(xyz, candidates, m)
        b_idx, b_valid = _farthest_point_sample_torch(xyz, candidates, m)
        assert torch.equal(a_idx, b_idx) and torch.equal(a_valid, b_valid)
