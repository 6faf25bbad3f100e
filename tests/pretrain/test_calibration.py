"""Expected calibration error and threshold scores on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from edgegrasp.errors import InputError
from edgegrasp.eval.calibration import average_precision, expected_calibration_error, threshold_scores


def test_ece_by_hand():
    # two bins used (of 10): p = 0.05 ×2 (truth 0, 1) → |0.5 − 0.05|; p = 0.95 ×2 (truth 1, 1) → |1 − 0.95|
    p = np.array([0.05, 0.05, 0.95, 0.95])
    t = np.array([0, 1, 1, 1])
    assert expected_calibration_error(p, t, bins=10) == pytest.approx(0.5 * 0.45 + 0.5 * 0.05)
    assert expected_calibration_error(np.array([1.0, 0.0]), np.array([1, 0])) == 0.0  # 1.0 in the last bin
    assert expected_calibration_error(np.array([]), np.array([])) == 0.0


def test_average_precision_by_hand():
    # ranks 1..4 hold truth 1, 0, 1, 0: recall steps of 0.5 at precision 1 and 2/3
    assert average_precision(np.array([0.9, 0.8, 0.7, 0.6]), np.array([1, 0, 1, 0])) == pytest.approx(
        0.5 * 1 + 0.5 * 2 / 3)
    # a tie enters together: {0.9: one hit of two} then {0.1: the second hit}
    assert average_precision(np.array([0.9, 0.9, 0.1]), np.array([1, 0, 1])) == pytest.approx(
        0.5 * 0.5 + 0.5 * 2 / 3)
    assert average_precision(np.array([0.2, 0.9, 0.1]), np.array([0, 1, 0])) == 1.0  # perfect ranking
    assert average_precision(np.full(4, 0.5), np.array([1, 0, 0, 0])) == pytest.approx(0.25)  # no ranking
    assert np.isnan(average_precision(np.array([0.3, 0.4]), np.array([0, 0])))
    with pytest.raises(InputError, match="finite"):
        average_precision(np.array([np.nan, 0.5]), np.array([1, 0]))


def test_threshold_scores_by_hand():
    p = np.array([0.99, 0.99, 0.5, 0.05])
    t = np.array([1, 0, 1, 1])
    s1, s2 = threshold_scores(p, t, (0.98, 0.1))
    assert (s1.precision, s1.recall, s1.coverage) == (0.5, pytest.approx(1 / 3), 0.5)
    assert (s2.precision, s2.recall, s2.coverage) == (pytest.approx(2 / 3), pytest.approx(2 / 3), 0.75)
    (none,) = threshold_scores(p, t, (1.0,))
    assert none.precision == 1.0 and none.recall == 0.0


def test_bad_inputs_are_named():
    with pytest.raises(InputError, match="truth"):
        expected_calibration_error(np.zeros(3), np.zeros(2))
    with pytest.raises(InputError, match="in \\[0, 1\\]"):
        threshold_scores(np.array([1.5]), np.array([1]), (0.5,))
