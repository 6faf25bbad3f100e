"""Wilson score intervals against hand-computed cases."""

from __future__ import annotations

import pytest

from edgegrasp.utils.stats import wilson_interval


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # p = 0: centre = half = (z²/2n) / (1 + z²/n) = 0.19208 / 1.38415 = 0.138772 (z = 1.959964)
        (0, 10, 0.0, 0.277533),
        # p = 1/2: centre 1/2, half = z / (1 + z²/n) · sqrt(1/4n + z²/4n²) = 1.416010 · 0.186021 = 0.263407
        (5, 10, 0.236593, 0.763407),
        # p = 1: the mirror of 0 / 10
        (10, 10, 0.722467, 1.0),
        # p = 0.8, n = 100: centre (0.8 + 0.019207) / 1.038415 = 0.788902,
        # half = 1.887462 · sqrt(0.0016 + 0.0000960) = 1.887462 · 0.041183 = 0.077731
        (80, 100, 0.711171, 0.866633),
    ],
)
def test_wilson_interval_hand_computed(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=2e-6) and hi == pytest.approx(high, abs=2e-6)


def test_wilson_interval_edges_and_errors():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(37, 69)
    assert lo < 37 / 69 < hi and 0 < lo and hi < 1
    narrow = wilson_interval(370, 690)
    assert narrow[1] - narrow[0] < (hi - lo) / 3  # 10 × the trials: about 1/sqrt(10) of the width
    for bad in ((-1, 3), (4, 3), (1, -2)):
        with pytest.raises(ValueError, match="successes <= trials"):
            wilson_interval(*bad)
