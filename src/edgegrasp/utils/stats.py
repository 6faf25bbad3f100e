"""Small statistics helpers shared by the reports."""

from __future__ import annotations

import math

Z_95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: two-sided 95 % intervals."""


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / trials`` (default 95 %).

    Unlike the normal ("Wald") interval it stays inside [0, 1] and keeps its coverage near 0 and 1 and
    for a few dozen trials, the regime of a simulated grasping benchmark (Brown, Cai & DasGupta 2001).
    Returns (low, high); (0, 1) when there is no trial.

    Raises:
        ValueError: counts that are negative or ``successes > trials``.
    """
    if trials < 0 or successes < 0 or successes > trials:
        raise ValueError(f"wilson_interval: need 0 <= successes <= trials, got {successes} / {trials}")
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    z2 = z * z
    denom = 1.0 + z2 / trials
    centre = (p + z2 / (2 * trials)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)
