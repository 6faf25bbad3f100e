"""How far a per-pixel probability map can be trusted: reliability (expected calibration error) and the
precision / recall of thresholds on it (the graspable map Ĝ and its S1, S2). Arrays only, no network."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edgegrasp.errors import InputError

CALIBRATION_BINS = 15
"""Equal-width probability bins of the expected calibration error (the usual 15)."""


@dataclass(frozen=True)
class ThresholdScore:
    """``prob > threshold`` against the truth: precision, recall, and the share of pixels above it."""

    threshold: float
    precision: float
    recall: float
    coverage: float


def _check(prob: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(prob, np.float64).ravel()
    t = np.asarray(truth).ravel().astype(bool)
    if p.shape != t.shape:
        raise InputError(f"calibration: {p.size} probabilities but {t.size} truth values")
    if p.size and (not np.isfinite(p).all() or p.min() < 0 or p.max() > 1):
        raise InputError("calibration: probabilities must be finite and in [0, 1]")
    return p, t


def expected_calibration_error(prob: np.ndarray, truth: np.ndarray, bins: int = CALIBRATION_BINS) -> float:
    """Σ_b (n_b / n) · |mean truth_b − mean prob_b| over equal-width bins of prob (0 for no pixel).
    A probability of exactly 1 falls in the last bin."""
    p, t = _check(prob, truth)
    if p.size == 0:
        return 0.0
    which = np.minimum((p * bins).astype(np.int64), bins - 1)
    n = np.bincount(which, minlength=bins).astype(np.float64)
    conf = np.bincount(which, weights=p, minlength=bins)
    acc = np.bincount(which, weights=t.astype(np.float64), minlength=bins)
    used = n > 0
    return float(np.sum(np.abs(acc[used] - conf[used])) / p.size)


def threshold_scores(prob: np.ndarray, truth: np.ndarray, thresholds) -> list[ThresholdScore]:
    """Precision, recall and coverage of ``prob > s`` for every ``s`` (precision 1 when nothing is
    above; recall 1 when nothing is true)."""
    p, t = _check(prob, truth)
    out = []
    for s in thresholds:
        above = p > s
        hits = int(np.sum(above & t))
        out.append(
            ThresholdScore(
                float(s),
                hits / int(above.sum()) if above.any() else 1.0,
                hits / int(t.sum()) if t.any() else 1.0,
                float(above.mean()) if p.size else 0.0,
            )
        )
    return out


def average_precision(prob: np.ndarray, truth: np.ndarray) -> float:
    """Threshold-free ranking quality of ``prob`` for ``truth``: Σ_k (R_k − R_{k−1}) · P_k over the
    distinct probabilities from the highest down (tied pixels enter together), as scikit-learn's
    ``average_precision_score``; 1 for a perfect ranking, about the positive rate for a random one.
    NaN when nothing is true (no ranking to score)."""
    p, t = _check(prob, truth)
    positives = int(t.sum())
    if positives == 0:
        return float("nan")
    order = np.argsort(-p, kind="stable")
    p, t = p[order], t[order]
    last_of_value = np.r_[np.nonzero(np.diff(p))[0], p.size - 1]  # the last index of every distinct value
    hits = np.cumsum(t)[last_of_value].astype(np.float64)
    precision = hits / (last_of_value + 1)
    recall = hits / positives
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))
